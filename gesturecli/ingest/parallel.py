"""Reading several input files in a process pool, with the messages of a serial run.

``ingest`` of many files (MT Manager exports are one file per sensor,
folders of recordings) reads each file in its own process. Each worker
records its warnings and catches its error; the parent goes through the
files in input order, re-emits each file's warnings and raises the first
error, so what is printed, and the exit code, are those of reading the files
one after the other (files after a failing one are read but say nothing).
"""

from __future__ import annotations

import os
import pickle
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

#: Inputs smaller than this in all (bytes) are read in this process: starting workers and
#: sending the streams back costs more (about 0.2 s on 2 cores) than reading them takes.
MIN_POOL_BYTES = 4 * 2**20


def default_jobs() -> int:
    """Number of cores this process may run on (``os.process_cpu_count`` where Python has it)."""
    count = getattr(os, "process_cpu_count", None)
    if count is not None:
        return max(1, count() or 1)
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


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


def _call(fn: Callable, args: tuple, kwargs: dict) -> tuple:
    """``fn(*args, **kwargs)`` in a worker: (result, error, warnings as (text, category))."""
    with warnings.catch_warnings(record=True) as caught:
        try:
            result, error = fn(*args, **kwargs), None
        except Exception as exc:  # noqa: BLE001 - handed to the parent, raised there in input order
            result, error = None, exc
    try:
        pickle.dumps(error)
    except Exception:  # noqa: BLE001 - an exception that does not pickle: keep its text
        error = RuntimeError(f"{type(error).__name__}: {error}")
    return result, error, [(str(w.message), w.category) for w in caught]


def map_in_order(fn: Callable, items: Sequence[tuple], jobs: int, **kwargs) -> list:
    """``[fn(*args, **kwargs) for args in items]`` computed by up to ``jobs`` processes.

    Parameters
    ----------
    fn : callable
        A module-level function (it is pickled).
    items : sequence of tuple
        Positional arguments of each call.
    jobs : int
        Most processes; 1 (or a single item) calls ``fn`` in this process.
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
    if jobs <= 1 or len(items) < 2:
        return [fn(*args, **kwargs) for args in items]
    from concurrent.futures import ProcessPoolExecutor

    out = []
    with ProcessPoolExecutor(max_workers=min(jobs, len(items))) as pool:
        futures = [pool.submit(_call, fn, tuple(args), kwargs) for args in items]
        try:
            for future in futures:
                result, error, caught = future.result()
                for text, category in caught:
                    warnings.warn(text, category, stacklevel=3)
                if error is not None:
                    raise error
                out.append(result)
        except BaseException:
            for future in futures:
                future.cancel()
            raise
    return out
