"""Test helpers shared by several test files: the in-process command line and a jittered recording.

:func:`run_cli` of ``conftest`` runs the command line as a real process; :func:`gcli` and
:func:`run_in_process` run :func:`gesturecli.cli.main` in the test's own process (argument
parsing, error mapping and exit codes are the real ones, without a second of start-up per call).
"""

from __future__ import annotations

import contextlib
import io
import warnings

import numpy as np
import pytest


def run_in_process(*args) -> tuple[int, str, str]:
    """``gesturecli ARGS`` through :func:`gesturecli.cli.main` in this process.

    Returns
    -------
    (int, str, str)
        The exit code, what it wrote on stdout and on stderr (its warnings included, each shown
        once as the program shows them).
    """
    from gesturecli.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out), warnings.catch_warnings():
        warnings.simplefilter("default")
        with pytest.raises(SystemExit) as done:
            main([str(a) for a in args])
    return int(done.value.code or 0), out.getvalue(), err.getvalue()


def gcli(*args) -> int:
    """``gesturecli ARGS`` in this process, its output left on the test's stdout and stderr; the exit code."""
    from gesturecli.cli import main

    with pytest.raises(SystemExit) as done:
        main([str(a) for a in args])
    return int(done.value.code or 0)


def jittered_recording(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``n`` quaternion samples at 100 Hz, stamped in integer nanoseconds: jitter of 0.2 ms, gaps of
    0.05 s (among the first samples) and 0.2 s (half-way), a repeated stamp, a NaN and a zero row.

    Returns
    -------
    ns : ndarray, shape (n,), int64
        Stamps from 1e18 ns (seconds: ``ns / 1e9``, or ``(ns - ns[0]) / 1e9`` from 0).
    quat : ndarray, shape (n, 4)
        Random (not normalised) quaternions, row ``n // 3`` NaN, row ``n // 3 + 5`` zero.
    """
    rng = np.random.default_rng(seed)
    ns = 10**18 + np.arange(n) * 10_000_000 + rng.integers(-200_000, 200_000, n)
    ns[n // 2:] += 200_000_000
    ns[n // 100:] += 50_000_000
    ns[3 * n // 4] = ns[3 * n // 4 - 1]
    quat = rng.normal(size=(n, 4))
    quat[n // 3] = np.nan
    quat[n // 3 + 5] = 0.0
    return ns, quat
