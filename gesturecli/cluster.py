"""Work beyond this machine: ``--executor dask://HOST:PORT`` and ``--shard I/N``.

``--executor`` hands the per-gesture jobs of :func:`gesturecli.evaluate.run_protocols` (and the
per-recording jobs of ``classify --batch`` and ``spot --batch``, :mod:`gesturecli.batch`) to a
running Dask cluster through ``dask.distributed``'s ``concurrent.futures`` executor
(:meth:`distributed.Client.get_executor`); :func:`gesturecli.parallel.ordered_map` runs them
there as it runs them in its local pool, so the results, warnings and errors are those of
``--jobs 1``. ``distributed`` is the optional extra ``gesturecli[dask]``, imported only here and
only for ``--executor dask://``.

``--shard I/N`` keeps the I-th of N contiguous blocks of the gestures sorted by name (of the
recordings sorted by path for a batch), so the tasks of a job array split them between them and
``evaluate merge`` of the N results in shard order gives the whole run (for a batch, the N
outputs one after the other; see docs/scaling.md).
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Iterator
from concurrent.futures import CancelledError, Executor
from contextlib import AbstractContextManager, contextmanager, nullcontext
from importlib import metadata

from gesturecli.errors import UsageError

#: How to install what ``--executor dask://`` needs.
EXTRA = "pip install 'gesturecli[dask]'"

#: Dask's own setting of how long a connection may take (its default: 30 s), which bounds the wait
#: for the scheduler; the environment variable sets it.
TIMEOUT_SETTING = ("distributed.comm.timeouts.connect", "DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT")

#: The packages whose versions must match between this process and the workers.
MATCHED_PACKAGES = ("gesturecli", "numpy", "scipy")

_DASK = re.compile(r"dask://(?P<host>[^:/\s]+|\[[0-9A-Fa-f:.]+\]):(?P<port>[0-9]{1,5})/?")
_SHARD = re.compile(r"\s*(?P<index>[0-9]+)\s*/\s*(?P<count>[0-9]+)\s*")


def scheduler_address(executor: str) -> str | None:
    """The Dask scheduler's address of an ``--executor`` value; None for ``local``.

    Parameters
    ----------
    executor : str
        ``local`` (the process pool of ``--jobs``) or ``dask://HOST:PORT``.

    Returns
    -------
    str or None
        ``tcp://HOST:PORT``, the address ``distributed.Client`` takes.

    Raises
    ------
    UsageError
        For any other value, or a port outside 1..65535.
    """
    if executor == "local":
        return None
    m = _DASK.fullmatch(executor)
    if m is None or not 1 <= int(m["port"]) <= 65535:
        raise UsageError(f"--executor {executor!r}: expected 'local' or dask://HOST:PORT "
                         "(the scheduler's host and port, e.g. dask://head-node:8786)")
    return f"tcp://{m['host']}:{int(m['port'])}"


def check_executor(executor: str, jobs: int | None) -> None:
    """Refuse, before any work, an ``--executor`` that is neither local nor dask://HOST:PORT, or one with ``--jobs``.

    Raises
    ------
    UsageError
        Naming the option (:func:`scheduler_address`), or ``--jobs`` beside a Dask executor.
    """
    if scheduler_address(executor) is not None and jobs is not None:
        raise UsageError(f"--jobs {jobs} sets the local processes; with --executor {executor} the "
                         "cluster's workers run the work: leave --jobs out")


def executor_context(executor: str) -> AbstractContextManager[Executor | None]:
    """The context of ``--executor``: None (the local pool of ``--jobs``), or a Dask cluster's executor
    (:func:`dask_executor`)."""
    return nullcontext(None) if scheduler_address(executor) is None else dask_executor(executor)


@contextmanager
def dask_executor(executor: str, timeout: float | None = None) -> Iterator[Executor]:
    """A ``concurrent.futures`` executor on the Dask cluster of ``--executor dask://HOST:PORT``.

    The client is closed on leaving (the cluster keeps running). The workers must run the same
    gesturecli, numpy and scipy as this process (checked, :data:`MATCHED_PACKAGES`): they
    unpickle its jobs and their numbers must be those of ``--jobs 1``.

    Parameters
    ----------
    executor : str
        The option's value, ``dask://HOST:PORT`` (named in the errors).
    timeout : float, optional
        Seconds to wait for the scheduler; default Dask's connection timeout
        (:data:`TIMEOUT_SETTING`, 30 s unless configured).

    Yields
    ------
    concurrent.futures.Executor
        ``Client.get_executor(pure=False)``: every job runs, none is taken from a cache.

    Raises
    ------
    UsageError
        When the extra is not installed, the scheduler does not answer, a worker runs other
        versions, or the cluster loses the work (a worker killed, the scheduler gone).
    """
    address = scheduler_address(executor)
    try:
        import distributed
    except ImportError:
        raise UsageError(f"--executor {executor}: dask.distributed is not installed; {EXTRA}") from None
    if timeout is None:
        import dask
        from dask.utils import parse_timedelta

        timeout = parse_timedelta(dask.config.get(TIMEOUT_SETTING[0]), default="seconds")
    try:
        client = distributed.Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise UsageError(f"--executor {executor}: no Dask scheduler answered at {address} within "
                         f"{timeout:g} s ({type(exc).__name__}: {exc}; {TIMEOUT_SETTING[1]} sets the "
                         "wait)") from None
    try:
        _check_workers(client, executor)
        yield client.get_executor(pure=False)
    except (distributed.comm.CommClosedError, CancelledError, TimeoutError) as exc:
        raise UsageError(f"--executor {executor}: the Dask cluster lost the work "
                         f"({type(exc).__name__}: {exc}); nothing was written") from None
    except distributed.KilledWorker as exc:
        raise UsageError(f"--executor {executor}: a Dask worker died on a job ({exc}); "
                         "run it with --jobs 1 to see why; nothing was written") from None
    finally:
        client.close()


def _check_workers(client, executor: str) -> None:
    """Refuse workers whose gesturecli, numpy or scipy differ from this process's; warn when there is none."""
    import warnings

    info = client.get_versions(check=False, packages=list(MATCHED_PACKAGES))
    here = {p: _version(p) for p in MATCHED_PACKAGES}
    workers = info.get("workers", {})
    if not workers:
        warnings.warn(f"--executor {executor}: the scheduler has no worker yet; the gestures wait "
                      "until one joins", RuntimeWarning, stacklevel=3)
    odd = [f"{w}: {p} {v.get('packages', {}).get(p)} (here {here[p]})"
           for w, v in sorted(workers.items()) for p in MATCHED_PACKAGES
           if v.get("packages", {}).get(p) != here[p]]
    if odd:
        raise UsageError(f"--executor {executor}: workers run other versions than this process "
                         f"({'; '.join(odd[:4])}{'; ...' if len(odd) > 4 else ''}); install the same "
                         "gesturecli, numpy and scipy on every worker (None: not installed)")


def _version(package: str) -> str | None:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:  # pragma: no cover - run from a source tree
        return None


def parse_shard(text: str) -> tuple[int, int]:
    """``--shard I/N`` as ``(I, N)``, with 1 <= I <= N.

    Raises
    ------
    UsageError
        For any other form, N = 0, or I outside 1..N.
    """
    m = _SHARD.fullmatch(text)
    if m is None or not 1 <= int(m["index"]) <= int(m["count"]):
        raise UsageError(f"--shard {text!r}: expected I/N with 1 <= I <= N, e.g. 3/10 "
                         "(the third of ten shards)")
    return int(m["index"]), int(m["count"])


def shard_names(names: Iterable[str], index: int, count: int) -> list[str]:
    """The names of shard ``index`` of ``count``: a contiguous block of the sorted names.

    Shard i (1-based) of N over G sorted names holds those at positions
    ``(i - 1) * G // N`` to ``i * G // N - 1``: every name is in exactly one shard, the shards'
    sizes differ by at most one, and shards 1..N in order are the sorted names (so merging
    their results in that order gives the run over the sorted gestures).

    Parameters
    ----------
    names : iterable of str
        Distinct names, in any order.
    index, count : int
        1 <= index <= count.

    Returns
    -------
    list of str
        Sorted (by code point, as Python sorts); empty when ``count`` > G and the block is empty.
    """
    ordered = sorted(names)
    return ordered[(index - 1) * len(ordered) // count: index * len(ordered) // count]
