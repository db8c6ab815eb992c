"""Reading several input files in a process pool, with the messages of a serial run.

``ingest`` of many files (MT Manager exports are one file per sensor,
folders of recordings) reads each file in its own process. Each worker
records its warnings and catches its error (:func:`gesturecli.parallel.ordered_map`); the parent goes through the
files in input order, re-emits each file's warnings and raises the first
error, so what is printed, and the exit code, are those of reading the files
one after the other (files after a failing one are read but say nothing).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path

#: Inputs smaller than this in all (bytes) are read in this process: starting workers and
#: sending the streams back costs more (about 0.2 s on 2 cores) than reading them takes.
MIN_POOL_BYTES = 4 * 2**20


def input_bytes(paths: Sequence[Path]) -> int:
    """Total size of files and of the files in folders (ROS 2 bags), bytes."""
    total = 0
    for path in map(Path, paths):
        try:
            files = [path] if not path.is_dir() else [f for f in path.rglob("*") if f.is_file()]
            total += sum(f.stat().st_size for f in files)
        except OSError:
            continue
    return total


def _apply(fn: Callable, kwargs: dict, args: tuple):
    """``fn(*args, **kwargs)``: one item's call, a module-level function so that it pickles."""
    return fn(*args, **kwargs)


def map_in_order(fn: Callable, items: Sequence[tuple], jobs: int, settle: Callable | None = None, **kwargs) -> list:
    """``[fn(*args, **kwargs) for args in items]`` computed by up to ``jobs`` processes.

    The pool is :func:`gesturecli.parallel.ordered_map`'s: warnings and the
    first error come back in the order of ``items``, Ctrl-C stops the workers.

    Parameters
    ----------
    fn : callable
        A module-level function (it is pickled).
    items : sequence of tuple
        Positional arguments of each call.
    jobs : int
        Most processes; 1 (or a single item) calls ``fn`` in this process.
    settle : callable, optional
        Applied here to each result as soon as it comes (``ingest``: the long streams of a file
        spilled to a temporary file before the next file is read, :mod:`~.spill`).
    **kwargs
        Keyword arguments of every call.

    Returns
    -------
    list
        The results in the order of ``items``.

    Raises
    ------
    Exception
        The error of the first failing item, after the warnings of the items before it and its own.
    """
    from gesturecli.parallel import ordered_map

    out: list = [None] * len(items)
    def keep(i: int, result) -> None:
        out[i] = result if settle is None else settle(result)

    ordered_map(partial(_apply, fn, kwargs), [tuple(args) for args in items], jobs, keep)
    return out
