"""Shared test fixtures: the real-data folder, a CLI runner, synthetic demonstrations."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
#: Real recordings by other people (../shared/realdata beside the project root); never copied here.
REALDATA = Path(os.environ.get("GESTURECLI_REALDATA", ROOT.parent / "shared" / "realdata"))


@pytest.fixture
def realdata() -> Path:
    """Path of the real-data folder; skips the test when it is absent."""
    if not REALDATA.is_dir():
        pytest.skip(f"real-data folder {REALDATA} is absent")
    return REALDATA


@pytest.fixture(scope="module")
def dask_cluster():
    """A Dask cluster (skipped without the extra ``gesturecli[dask]``): one worker thread in this
    process, reached over TCP (the CLI's processes connect to it)."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp",
                                  dashboard_address=":0") as lc:
        yield lc.scheduler_address.replace("tcp://", "dask://")


def run_cli(*args: str, cwd: Path | None = None, env: dict | None = None,
            timeout: float = 300) -> subprocess.CompletedProcess:
    """Run ``python -m gesturecli ARGS`` as a real process; returns the completed process."""
    full_env = dict(os.environ)
    full_env.pop("GESTURECLI_DEBUG", None)
    if env:
        full_env.update(env)
    return subprocess.run(
        [sys.executable, "-m", "gesturecli", *map(str, args)],
        capture_output=True, text=True, cwd=cwd, env=full_env, timeout=timeout,
    )


@pytest.fixture
def cli():
    """The :func:`run_cli` helper as a fixture."""
    return run_cli


def assert_clean_error(proc: subprocess.CompletedProcess, code: int) -> None:
    """A one-line error message on stderr, the expected exit code, no traceback."""
    assert proc.returncode == code, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert lines and lines[-1].startswith("error:"), proc.stderr
