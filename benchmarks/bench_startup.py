"""Start-up of the short commands (issue 14, target 4; issue 30, 3): ``info``, ``classify``, ``update``.

Their output goes to a pipe, as in a Makefile or a CI job, so the tables are plain text; one more
row runs ``info`` with its output on a pseudo-terminal, where rich draws them.

Each command's wall time (a fresh interpreter, ``python -m gesturecli ...``) is compared with the
interpreter importing only what any of them needs, ``python -c "import numpy, h5py"``. The runs
alternate (baseline, command, baseline, command, ...) so that the machine's load hits both alike;
each figure is the median of ``repeat`` runs after one warm-up run of each. Both run with
their compiled bytecode cached (``PYTHONPYCACHEPREFIX`` in a temporary folder, filled by the
warm-up runs), as an installed gesturecli does, even where ``PYTHONDONTWRITEBYTECODE`` is set.
gesturecli starts numpy's BLAS with one thread (docs/cli.md); the baseline starts OpenBLAS's
default pool of one thread per core, part of what importing numpy costs (about 50 ms on the
shared 2-core machine): neither sets ``OPENBLAS_NUM_THREADS`` unless the caller's environment does.
Both end with Python's normal finalisation (the program has no start-up or exit tricks).
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from synthetic import synthetic_demonstration

from gesturecli import storage
from gesturecli.errors import EXIT_NOT_RECOGNISED
from gesturecli.model import fit_model
from gesturecli.recognition import calibrated

BASELINE = [sys.executable, "-c", "import numpy, h5py"]
ALTERNATIVE = 'python -c "import numpy, h5py"'
_ENV = dict(os.environ)


def _once(cmd: list[str], terminal: bool = False) -> float:
    """Wall time of ``cmd``, its output captured (a pipe) or, with ``terminal``, written to a pty."""
    if terminal:
        return _once_at_terminal(cmd)
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, check=False, env=_ENV)
    elapsed = time.perf_counter() - t0
    _check(cmd, done)
    return elapsed


def _check(cmd: list[str], done: subprocess.CompletedProcess) -> None:
    if done.returncode not in (0, EXIT_NOT_RECOGNISED):
        raise RuntimeError(f"{' '.join(cmd)} failed ({done.returncode}): {done.stderr.decode()[-500:]}")


def _once_at_terminal(cmd: list[str]) -> float:
    """Wall time of ``cmd`` with its standard output a pseudo-terminal (read by a thread)."""
    import pty
    import threading

    master, slave = pty.openpty()
    drained = threading.Thread(target=_drain, args=(master,))
    drained.start()
    t0 = time.perf_counter()
    done = subprocess.run(cmd, stdout=slave, stderr=subprocess.PIPE, check=False, env=_ENV)
    elapsed = time.perf_counter() - t0
    os.close(slave)
    drained.join()
    os.close(master)
    _check(cmd, done)
    return elapsed


def _drain(fd: int) -> None:
    try:
        while os.read(fd, 65536):
            pass
    except OSError:  # EIO: the pty's other side is closed
        pass


def paired_medians(cmd: list[str], repeat: int, terminal: bool = False,
                   baseline: list[str] = BASELINE) -> tuple[float, float]:
    """Median wall times of ``cmd`` and of ``baseline``, run alternately ``repeat`` times each."""
    _once(baseline)
    _once(cmd, terminal)
    ours, base = [], []
    for _ in range(repeat):
        base.append(_once(baseline))
        ours.append(_once(cmd, terminal))
    return statistics.median(ours), statistics.median(base)


def _files(tmp: Path) -> tuple[list[str], list[str]]:
    """Three demonstrations and two models (of two gestures) in ``tmp``."""
    demos, models = [], []
    for s in range(3):
        p = tmp / f"d{s}.h5"
        storage.write_demonstration(replace(synthetic_demonstration(2, seed=s, n_samples=100),
                                            gesture="g"), p)
        demos.append(str(p))
    for name, picked in (("a", [0, 1]), ("b", [2])):
        loaded = [storage.read_demonstration(demos[i]) for i in picked]
        path = tmp / f"{name}.h5"
        storage.write_model(calibrated(fit_model(loaded, gesture=name, seed=0)), path)
        models.append(str(path))
    return demos, models


def run(quick: bool = False) -> list[dict]:
    repeat = 10 if quick else 15
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        _ENV.pop("PYTHONDONTWRITEBYTECODE", None)
        _ENV["PYTHONPYCACHEPREFIX"] = str(Path(tmp) / "pycache")
        demos, models = _files(Path(tmp))
        exe = [sys.executable, "-m", "gesturecli"]
        commands = {
            "CLI start-up: info MODEL": exe + ["info", models[0]],
            "CLI start-up: classify DEMO MODEL MODEL": exe + ["classify", demos[2], *models],
            "CLI start-up: update MODEL DEMO --method direct": exe + [
                "update", models[0], demos[2], "--force", "-q", "-o", str(Path(tmp) / "u.h5")],
        }
        for name, cmd in commands.items():
            ours, base = paired_medians(cmd, repeat)
            rows.append({"benchmark": name, "ours": ours, "alternative": ALTERNATIVE, "theirs": base,
                         "unit": "s", "note": f"median of {repeat} alternating runs, output to a pipe; "
                                             "target ratio >= 0.625 (at most 1.6x the baseline); "
                                             "gesturecli runs BLAS on one thread"})
        ours, base = paired_medians(commands["CLI start-up: info MODEL"], repeat, terminal=True)
        rows.append({"benchmark": "CLI start-up: info MODEL at a terminal", "ours": ours,
                     "alternative": ALTERNATIVE, "theirs": base, "unit": "s",
                     "note": f"median of {repeat} alternating runs, output to a pseudo-terminal: rich "
                             "draws the tables (docs/cli.md#output); no target"})
    return rows


if __name__ == "__main__":
    for row in run(quick="--quick" in sys.argv):
        print(f"{row['benchmark']}: {row['ours']:.3f} s vs {row['theirs']:.3f} s "
              f"-> {row['ours'] / row['theirs']:.2f}x the baseline")
