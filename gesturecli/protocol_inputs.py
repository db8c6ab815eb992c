"""The evaluation protocol's inputs: demonstration files, folders and named groups into gestures.

What ``evaluate protocol`` is given (``docs/evaluation.md``) becomes the protocol's groups here:
a folder is one gesture named after itself; a named group (``NAME`` and its files, folders
expanded) is one gesture; loose files are one gesture with a given label, or are grouped by the
gesture label each demonstration holds (:func:`gesturecli.evaluate.group_by_gesture`). Reads the
demonstrations through :mod:`gesturecli.storage`, so it sits above the numerical core.

Errors name the parameters (:class:`~gesturecli.errors.ParameterError`): ``gestures`` (the named
groups), ``gesture`` (the label of the loose files) and ``shard``; the command line says which of
its options each is.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from gesturecli import evaluate, storage
from gesturecli.cluster import shard_names
from gesturecli.demonstration import Demonstration
from gesturecli.errors import DataError, ParameterError

#: A gesture's demonstrations: (label for the tables, the demonstration), in order.
Group = list[tuple[str, Demonstration]]


def protocol_groups(paths: Sequence[Path], gestures: Sequence[tuple[str, Sequence[Path]]] = (), *,
                    gesture: str | None = None, shard: tuple[int, int] | None = None) -> dict[str, Group]:
    """Gesture name -> its (label, demonstration) pairs, from files, folders and named groups.

    Parameters
    ----------
    paths : sequence of Path
        Demonstration files and folders (each folder one gesture, named after it).
    gestures : sequence of (str, sequence of Path)
        Named groups: a gesture's name and its files or folders (expanded), in the order given.
    gesture : str, optional
        The name of the one gesture the files of ``paths`` make; default: grouped by the gesture
        label each demonstration holds.
    shard : (int, int), optional
        ``(I, N)``: only the gestures of shard I of N (:func:`gesturecli.cluster.shard_names`,
        sorted) are read, but for loose files grouped by label, which are all read to know it.

    Returns
    -------
    dict
        Gesture name -> list of (file name, Demonstration), folders' files sorted by name.

    Raises
    ------
    ParameterError
        A gesture named twice (``gestures``; folders count by their name), ``gesture`` without
        a file in ``paths``, a ``shard`` left empty.
    DataError
        Nothing given.
    InputError
        A file that cannot be read (:func:`gesturecli.storage.read_demonstration`).
    """
    groups: dict[str, Callable[[], Group]] = {}  # name -> reads its (label, demonstration) pairs

    def add(name: str, pairs: Callable[[], Group]) -> None:
        if name in groups:
            raise ParameterError("gestures", f"{name!r} is given twice; give each gesture once")
        groups[name] = pairs

    for name, items in gestures:
        add(name, lambda items=items: _load(_expand(items)))
    files = [p for p in paths if not p.is_dir()]
    for folder in (p for p in paths if p.is_dir()):
        add(folder.resolve().name, lambda folder=folder: _load(storage.find_demonstrations(folder)))
    if files:
        pairs = _load(files)
        if gesture is not None:
            add(gesture, lambda: pairs)
        else:
            for name, grouped in evaluate.group_by_gesture(pairs).items():
                add(name, lambda grouped=grouped: grouped)
    elif gesture is not None:
        raise ParameterError("gesture", f"{gesture} names DEMO files, but none was given "
                                        "(folders are named after themselves)")
    if not groups:
        raise DataError("no demonstration given: pass demonstration files, folders or named groups")
    return {g: groups[g]() for g in (groups if shard is None else _shard_gestures(list(groups), shard))}


def _expand(items: Sequence[Path]) -> list[Path]:
    """Files as they are, folders as their demonstration files (sorted by name)."""
    out: list[Path] = []
    for p in items:
        out.extend(storage.find_demonstrations(p) if p.is_dir() else [p])
    return out


def _load(items: Sequence[Path]) -> Group:
    """Each file read, with its name as the label (the file is hashed: the models' history)."""
    return [(str(p), storage.read_demonstration(p)) for p in items]


def _shard_gestures(names: list[str], shard: tuple[int, int]) -> list[str]:
    """The gestures of shard ``(I, N)``; refused when the shard is empty."""
    kept = shard_names(names, *shard)
    if not kept:
        raise ParameterError("shard", f"{shard[0]}/{shard[1]}: {len(names)} gesture(s) leave this shard empty; "
                                      f"use at most {len(names)} shards")
    return kept
