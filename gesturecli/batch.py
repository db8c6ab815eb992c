"""``classify --batch`` and ``spot --batch``: many recordings scored against many models.

One job per recording: the job reads its recording (:func:`gesturecli.storage.read_demonstration`)
and scores it against every model (:func:`gesturecli.recognition.classify`,
:func:`gesturecli.spotting.spot`), so a worker holds one recording at a time and the models are
read once, by the caller, and sent with each job. The jobs run through
:func:`gesturecli.parallel.ordered_map`, in ``--jobs`` local processes or on a Dask cluster's
executor (``--executor dask://HOST:PORT``, :mod:`gesturecli.cluster`), exactly as
``evaluate protocol`` runs its gestures: the results, warnings and the first failing recording's
error come back in the recordings' order, those of ``--jobs 1``.

The recordings are always taken in the order of their paths sorted as text, and ``--shard I/N``
keeps the I-th of N contiguous blocks of that order (:func:`gesturecli.cluster.shard_names`), so
the outputs of shards 1..N put one after the other are the output of the whole run.
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path

from gesturecli import fileio, storage
from gesturecli.cluster import shard_names
from gesturecli.errors import DataError, NumericalError, UsageError
from gesturecli.model import GestureModel
from gesturecli.parallel import ordered_map
from gesturecli.recognition import Score, classify
from gesturecli.spotting import Detection, spot


@dataclass(frozen=True)
class Spotted:
    """What ``spot`` found in one recording of a batch.

    Attributes
    ----------
    recording : str
        Its path, as given (or as found in a folder).
    duration : float
        Its duration, seconds.
    detections : list of Detection
        In time order (:func:`gesturecli.spotting.spot`).
    windows : int
        Windows scored, over every model.
    """

    recording: str
    duration: float
    detections: list[Detection]
    windows: int


def recordings(paths: Sequence[Path], option: str = "--batch") -> list[Path]:
    """The recordings of ``paths`` (files, and the demonstration files of folders), sorted by path.

    Parameters
    ----------
    paths : sequence of Path
        Files and folders (a folder: its ``.h5``/``.csv`` files, :func:`gesturecli.storage.find_demonstrations`).
    option : str
        The option the paths come from, named in the errors.

    Returns
    -------
    list of Path
        Sorted by their text (``str``), the order of every output and of ``--shard``.

    Raises
    ------
    UsageError
        When no path is given, or a recording is given twice (two paths of one file).
    InputError
        A path that is missing or unreadable (a link loop, a name too long), a folder without
        demonstration files.
    """
    if not paths:
        raise UsageError(f"{option}: give at least one recording (a file or a folder of them)")
    found: list[Path] = []
    for p in paths:
        fileio.check_input(p, "demonstration", folder_ok=True)  # a link loop or a name too long: exit 3
        found.extend(storage.find_demonstrations(p) if p.is_dir() else [p])
    seen: dict[Path, Path] = {}
    for p in found:
        key = p.resolve()
        if key in seen:
            raise UsageError(f"{option}: {p} is given twice (also as {seen[key]}); give each recording once")
        seen[key] = p
    return sorted(found, key=str)


def shard(paths: Sequence[Path], index: int, count: int) -> list[Path]:
    """The recordings of shard ``index`` of ``count`` (:func:`gesturecli.cluster.shard_names` of their paths).

    Raises
    ------
    UsageError
        When the shard is empty (more shards than recordings).
    """
    by_name = {str(p): p for p in paths}
    kept = shard_names(by_name, index, count)
    if not kept:
        raise UsageError(f"--shard {index}/{count}: {len(by_name)} recording(s) leave this shard empty; "
                         f"use at most {len(by_name)} shards")
    return [by_name[name] for name in kept]


def _named(path: Path, exc: DataError | NumericalError) -> DataError | NumericalError:
    """The error with the recording's path in front (the batch's output names no recording otherwise)."""
    return type(exc)(f"{path}: {exc}")


def _classify_job(item) -> list[Score]:
    """One recording of ``classify --batch``: read, scored under every model, best first."""
    path, models, min_log_likelihood, alignment = item
    demo = storage.read_demonstration(path, fingerprint=False)
    try:
        return classify(demo, models, min_log_likelihood=min_log_likelihood, alignment=alignment)
    except (DataError, NumericalError) as exc:
        raise _named(path, exc) from None


def _spot_job(item) -> Spotted:
    """One recording of ``spot --batch``: read, every model slid over it."""
    path, models, min_log_likelihood = item
    demo = storage.read_demonstration(path, fingerprint=False)
    try:
        found, windows = spot(demo, models, min_log_likelihood=min_log_likelihood)
    except (DataError, NumericalError) as exc:
        raise _named(path, exc) from None
    return Spotted(str(path), demo.duration, found, windows)


def classify_recordings(paths: Sequence[Path], models: list[tuple[str, GestureModel]],
                        min_log_likelihood: float | None = None, alignment: str | None = None,
                        jobs: int = 1, executor: Executor | None = None) -> list[list[Score]]:
    """:func:`gesturecli.recognition.classify` of every recording, one job each, in the order of ``paths``.

    Parameters
    ----------
    paths : sequence of Path
        The recordings (:func:`recordings`, :func:`shard`).
    models : list of (name, GestureModel)
    min_log_likelihood, alignment
        As :func:`gesturecli.recognition.classify`.
    jobs : int
        Local worker processes (1: a loop here).
    executor : concurrent.futures.Executor, optional
        A cluster's executor instead (:func:`gesturecli.cluster.dask_executor`).

    Returns
    -------
    list of list of Score
        One list per recording, best first.
    """
    out: list[list[Score]] = [[] for _ in paths]
    ordered_map(_classify_job, [(p, models, min_log_likelihood, alignment) for p in paths], jobs,
                out.__setitem__, executor=executor)
    return out


def spot_recordings(paths: Sequence[Path], models: list[tuple[str, GestureModel]],
                    min_log_likelihood: float | None = None, jobs: int = 1,
                    executor: Executor | None = None) -> list[Spotted]:
    """:func:`gesturecli.spotting.spot` of every recording, one job each, in the order of ``paths``.

    Parameters as :func:`classify_recordings` (``min_log_likelihood`` as :func:`gesturecli.spotting.spot`).

    Returns
    -------
    list of Spotted
    """
    out: list[Spotted | None] = [None for _ in paths]
    ordered_map(_spot_job, [(p, models, min_log_likelihood) for p in paths], jobs, out.__setitem__,
                executor=executor)
    return [s for s in out if s is not None]
