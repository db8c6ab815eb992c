"""Independent jobs in a process pool, reported in the order of the jobs.

``evaluate protocol --jobs N`` runs one job per gesture. Whatever the pool's
size, the caller sees what a loop over the jobs would show: results, the
warnings each job raised and the first failing job's error come back in the
jobs' order, not in the order the workers finish. The workers ignore Ctrl-C;
the caller's process gets it, stops the workers and raises
:class:`KeyboardInterrupt`, so nothing half-done comes back (the command's
:func:`gesturecli.fileio.transaction` writes no output). The same jobs run
on any other ``concurrent.futures`` executor (``--executor dask://...``, see
:mod:`gesturecli.cluster`) through the same ordering.
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
import signal
import sys
import warnings
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any

#: A recorded warning: its text, category, file and line.
Caught = tuple[str, type[Warning], str, int]


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity; the machine's count where there is none)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


def _ignore_interrupts() -> None:
    """Worker initializer: Ctrl-C is the parent's to handle; SIGTERM ends a worker at once.

    A forked worker inherits the command line's SIGTERM handler, which would raise in the worker's
    own loop; the parent, which gets the same SIGTERM from a queue or ``kill`` of the process
    group, stops the pool and writes nothing.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _recorded(fn: Callable[[Any], Any], item: Any) -> tuple[Any, BaseException | None, list[Caught]]:
    """``fn(item)`` in a worker: its value or error, and every warning it raised."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")  # the parent's filters decide what is shown
        try:
            value, error = fn(item), None
        except Exception as exc:  # noqa: BLE001 - raised in the parent, in the jobs' order
            value, error = None, exc
    try:
        pickle.dumps(error)
    except Exception:  # noqa: BLE001 - an error that does not pickle: keep its kind and text
        error = RuntimeError(f"{type(error).__name__}: {error}")
    return value, error, [(str(w.message), w.category, w.filename, w.lineno) for w in caught]


def _replay(caught: list[Caught], registry: dict) -> None:
    """Warn again in this process, through its filters; ``registry`` shows each text once, as one loop would."""
    for text, category, filename, lineno in caught:
        warnings.warn_explicit(text, category, filename, lineno, registry=registry)


def _context():
    """Fork where it is safe and cheap (Linux); spawn elsewhere."""
    method = "fork" if sys.platform.startswith("linux") else "spawn"
    return multiprocessing.get_context(method)


def _stop(pool: ProcessPoolExecutor, how: str) -> None:
    """Shut the pool down after its jobs are ``"done"``, one ``"failed"``, or on Ctrl-C (``"interrupted"``).

    After a failure the waiting jobs are cancelled and the running ones end by themselves: a
    worker terminated while it writes its result leaves a partial message in the pool's pipe,
    which the pool's reader thread then waits for forever (the process hung at exit). On
    Ctrl-C the running jobs are ended at once.
    """
    if how == "interrupted":
        workers = list((getattr(pool, "_processes", None) or {}).values())
        results = getattr(pool, "_result_queue", None)  # shutdown forgets both
        manager = getattr(pool, "_executor_manager_thread", None)
        pool.shutdown(wait=False, cancel_futures=True)
        for p in workers:
            p.terminate()
        for p in workers:
            p.join()
        _end_partial_result(results, manager)
    pool.shutdown(wait=True, cancel_futures=how != "done")


#: Seconds :func:`_end_partial_result` waits for the pool's thread: it ends in milliseconds.
_MANAGER_WAIT = 30.0


def _end_partial_result(results: Any, manager: Any) -> None:
    """Let the pool's thread ``manager`` see the end of its result pipe once the workers are gone.

    A worker terminated while it wrote a result (a long one is written in two parts) leaves part
    of a message in the pipe, and the pool's thread waits for the rest, which only an end of file
    would cut short; but this process holds the pipe's writing end too, so none comes. Closing it
    (``results`` is the pool's result queue), the thread reads the end, marks the pool broken and
    closes its pipes; it is waited for, so that it is done before Python's exit wakes it (its
    wake-up pipe closed under that call gave "Bad file descriptor" at exit).
    """
    writer = getattr(results, "_writer", None)
    if writer is not None:
        writer.close()
    if manager is not None:
        manager.join(_MANAGER_WAIT)


def ordered_map(
    fn: Callable[[Any], Any],
    items: Sequence[Any],
    jobs: int,
    on_result: Callable[[int, Any], None],
    executor: Executor | None = None,
) -> None:
    """Call ``fn`` on every item in ``jobs`` worker processes; hand the results over in item order.

    Parameters
    ----------
    fn : callable
        A module-level function (it is pickled to the workers); items and
        results must pickle too.
    items : sequence
    jobs : int
        Worker processes, at most ``len(items)``; 1 calls ``fn`` here, in a loop.
        Ignored with ``executor``.
    on_result : callable
        ``on_result(i, fn(items[i]))`` for i = 0, 1, ... in order, as soon as
        item i and those before it are done; the warnings item i raised are
        re-issued just before.
    executor : concurrent.futures.Executor, optional
        Run the items there instead (a Dask cluster's, :mod:`gesturecli.cluster`),
        whatever their number, with the same ordering of results, warnings and
        errors; the caller owns it. On a failure or Ctrl-C the items not yet
        done are cancelled. Its workers should be processes (``dask worker``'s
        are): a worker thread of this process records an item's warnings in the
        process-wide state of :mod:`warnings` while this thread replays those of
        the item before, so a warning can come with the next item instead.

    Raises
    ------
    Exception
        The error of the first item (in order) that failed; the later ones
        are cancelled. With ``executor``, its own errors too (a worker lost).
    KeyboardInterrupt
        On Ctrl-C, after the workers are stopped.
    RuntimeError
        When a worker process of the local pool died (killed by a signal, out of memory).
    """
    if executor is not None:
        futures = [executor.submit(_recorded, fn, item) for item in items]
        try:
            _in_order(futures, on_result)
        finally:
            for future in futures:  # nothing is left running after a failure or Ctrl-C
                future.cancel()
        return
    if jobs <= 1 or len(items) <= 1:
        for i, item in enumerate(items):
            on_result(i, fn(item))
        return
    pool = ProcessPoolExecutor(max_workers=min(jobs, len(items)), mp_context=_context(),
                               initializer=_ignore_interrupts)
    how = "failed"
    try:
        futures = [pool.submit(_recorded, fn, item) for item in items]
        try:
            _in_order(futures, on_result)
        except BrokenProcessPool:
            raise RuntimeError("a worker process died (killed, or out of memory); run with "
                               "--jobs 1 to see where") from None
        how = "done"
    except KeyboardInterrupt:
        how = "interrupted"
        raise
    finally:
        _stop(pool, how)


def _in_order(futures: Sequence[Future], on_result: Callable[[int, Any], None]) -> None:
    """Wait for the futures of :func:`_recorded` calls in order: replay each one's warnings, raise its
    error or hand its value to ``on_result``."""
    registry: dict = {}
    for i, future in enumerate(futures):
        value, error, caught = future.result()
        _replay(caught, registry)
        if error is not None:
            raise error
        on_result(i, value)
