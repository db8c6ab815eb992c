"""`evaluate protocol --jobs N` (gestures in worker processes) and `evaluate merge` (issue 14).

Both must give what one process running every gesture gives: the same numbers (exactly), the
same progress and warnings in gesture order, the same error, and nothing written on Ctrl-C.
Only wall times differ (``seconds``, ``timings``), so the comparisons leave those out.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from synthetic import synthetic_demonstration

from gesturecli import evaluate as ev
from gesturecli import parallel, storage
from gesturecli.demonstration import Demonstration
from gesturecli.errors import EXIT_DATA, EXIT_INPUT, EXIT_INTERRUPTED, DataError

from conftest import assert_clean_error, run_cli

FAST = ev.ProtocolSettings(n_init=2, kmax=4, seed=1)
FAST_OPTIONS = ("--n-init", "2", "--kmax", "4", "--seed", "1")
GESTURES = {"wave": 0, "stop": 3, "bow": 2}


def _groups(n: int = 3) -> dict[str, list[Demonstration]]:
    return {name: [synthetic_demonstration(g, seed=20 + s, n_samples=100) for s in range(n)]
            for name, g in GESTURES.items()}


def without_times(results: dict) -> dict:
    """The JSON results without the wall times, the one thing two runs may not share."""
    out = json.loads(json.dumps(results))
    out.pop("timings")
    for r in out["gestures"].values():
        r.pop("seconds")
    return out


def _run(groups, jobs: int, **kwargs):
    steps: list[tuple[int, int, str]] = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        summary = ev.run_protocols(groups, settings=FAST, jobs=jobs,
                                   progress=lambda done, total, what: steps.append((done, total, what)), **kwargs)
    return summary, steps, [str(w.message) for w in caught]


@pytest.fixture(scope="module")
def serial():
    return _run(_groups(), jobs=1)


def test_jobs_give_the_serial_results_progress_and_warnings(serial):
    summary, steps, caught = serial
    assert caught, "the small data should warn (BIC at the largest K): nothing compared otherwise"
    for jobs in (2, 3, 8):
        got, got_steps, got_caught = _run(_groups(), jobs=jobs)
        assert without_times(got.to_dict()) == without_times(summary.to_dict())
        assert list(got.results) == list(GESTURES)
        assert got_steps == steps  # in gesture order, every model
        # progress(done, total, what): counted over every gesture, the total known from the start
        total = sum(ev.protocol_steps(len(d), ev.METHODS) for d in _groups().values())
        assert [(d, t) for d, t, _ in got_steps] == [(i, total) for i in range(1, total + 1)]
        assert got_caught == caught
        for g, r in got.results.items():  # the models come back too (for --save-models, figures)
            ref = summary.results[g]
            for m in ev.METHODS:
                assert len(r.models[m]) == 3
                np.testing.assert_array_equal(r.models[m][-1].gmm.means, ref.models[m][-1].gmm.means)
            np.testing.assert_array_equal(r.data[1], ref.data[1])


def test_the_first_failing_gesture_is_reported_as_in_one_process():
    groups = _groups()
    for g in ("stop", "bow"):  # a demonstration with none of model 1's joints
        d = groups[g][1]
        groups[g][1] = Demonstration(d.time, d.angles[:, :3], ("tail", "fin", "wing"), np.ones(3, bool),
                                     gesture=g)
    with pytest.raises(DataError) as one:
        ev.run_protocols(groups, settings=FAST, jobs=1)
    with pytest.raises(DataError) as two:
        ev.run_protocols(groups, settings=FAST, jobs=2)
    assert str(two.value) == str(one.value)
    assert "gesture 'stop'" in str(one.value)


def _square(x: int) -> int:
    warnings.warn(f"item {x}", stacklevel=2)
    if x == 3:
        raise ValueError("three")
    return x * x


def test_ordered_map_keeps_the_order_of_results_warnings_and_errors():
    got = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parallel.ordered_map(_square, [5, 1, 4, 2], 3, lambda i, v: got.append((i, v)))
    assert got == [(0, 25), (1, 1), (2, 16), (3, 4)]
    assert [str(w.message) for w in caught] == ["item 5", "item 1", "item 4", "item 2"]
    got.clear()
    with warnings.catch_warnings(record=True) as caught, pytest.raises(ValueError, match="three"):
        warnings.simplefilter("always")
        parallel.ordered_map(_square, [2, 3, 1, 3], 2, lambda _, v: got.append(v))
    assert got == [4]  # the items before the failing one, then its error
    assert [str(w.message) for w in caught] == ["item 2", "item 3"]


def test_available_cores_is_the_affinity():
    assert parallel.available_cores() == len(os.sched_getaffinity(0))


# ----------------------------------------------------------------------------- command line


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("parallel")
    for name, demos in _groups().items():
        (root / name).mkdir()
        for s, d in enumerate(demos):
            storage.write_demonstration(d, root / name / f"{name}-{s + 1}.csv")
    return root


@pytest.fixture(scope="module")
def all_json(data):
    proc = run_cli("evaluate", "protocol", *GESTURES, *FAST_OPTIONS, "-f", "json", "-o", "all.json",
                   "--jobs", "1", cwd=data)
    assert proc.returncode == 0, proc.stderr
    return json.loads((data / "all.json").read_text())


def test_cli_jobs_write_the_same_results(data, all_json):
    proc = run_cli("evaluate", "protocol", *GESTURES, *FAST_OPTIONS, "-f", "json", "-j", "3", cwd=data)
    assert proc.returncode == 0, proc.stderr
    assert without_times(json.loads(proc.stdout)) == without_times(all_json)
    # the default (every core) too, and the warnings come once per gesture, in gesture order
    proc = run_cli("evaluate", "protocol", *GESTURES, *FAST_OPTIONS, "-f", "json", "-q", cwd=data)
    assert proc.returncode == 0, proc.stderr
    assert without_times(json.loads(proc.stdout)) == without_times(all_json)
    one = run_cli("evaluate", "protocol", *GESTURES, *FAST_OPTIONS, "-f", "json", "-q", "-j", "1", cwd=data)
    assert proc.stderr == one.stderr and proc.stderr.startswith("warning: ")


def test_merge_of_per_gesture_runs_is_the_all_gestures_run(data, all_json, tmp_path):
    parts = []
    for g in GESTURES:
        out = tmp_path / f"{g}.json"
        proc = run_cli("evaluate", "protocol", g, *FAST_OPTIONS, "-f", "json", "-o", out, "-q", cwd=data)
        assert proc.returncode == 0, proc.stderr
        parts.append(out)
    merged = tmp_path / "all.json"
    proc = run_cli("evaluate", "merge", *parts, "-o", merged, "--plot", tmp_path / "figs")
    assert proc.returncode == 0, proc.stderr
    got = json.loads(merged.read_text())
    assert without_times(got) == without_times(all_json)
    # the timings are those the runs measured, summed as one run sums them
    per_run = [json.loads(p.read_text()) for p in parts]
    assert got["timings"]["batch"]["update_seconds"] == pytest.approx(
        sum(r["timings"]["batch"]["update_seconds"] for r in per_run), rel=1e-12)
    assert sorted(os.listdir(tmp_path / "figs")) == ["fig4.png", "fig5.png"]
    # a merge of merges, and the human tables
    proc = run_cli("evaluate", "merge", merged, "-f", "markdown")
    assert proc.returncode == 0, proc.stderr
    assert "mean -L over 3 gestures (Fig. 4): batch (B)" in proc.stdout


@pytest.mark.usefixtures("all_json")  # writes data/all.json, which holds 'wave' too
def test_merge_refuses_what_one_run_would_not_give(data, tmp_path):
    wave = tmp_path / "wave.json"
    assert run_cli("evaluate", "protocol", "wave", *FAST_OPTIONS, "-f", "json", "-o", wave, "-q",
                   cwd=data).returncode == 0
    other_seed = tmp_path / "stop-seed2.json"
    proc = run_cli("evaluate", "protocol", "stop", "--n-init", "2", "--kmax", "4", "--seed", "2",
                   "-f", "json", "-o", other_seed, "-q", cwd=data)
    assert proc.returncode == 0, proc.stderr
    proc = run_cli("evaluate", "merge", wave, other_seed)
    assert_clean_error(proc, EXIT_DATA)
    assert "other settings" in proc.stderr and "seed 2 vs 1" in proc.stderr
    proc = run_cli("evaluate", "merge", wave, data / "all.json")
    assert_clean_error(proc, EXIT_DATA)
    assert "gesture 'wave' is in" in proc.stderr
    direct = tmp_path / "stop-direct.json"
    assert run_cli("evaluate", "protocol", "stop", *FAST_OPTIONS, "--methods", "direct", "-f", "json",
                   "-o", direct, "-q", cwd=data).returncode == 0
    assert_clean_error(run_cli("evaluate", "merge", wave, direct), EXIT_DATA)
    not_results = tmp_path / "x.json"
    not_results.write_text('{"gestures": {}}')
    proc = run_cli("evaluate", "merge", wave, not_results)
    assert_clean_error(proc, EXIT_INPUT)
    assert "x.json" in proc.stderr
    assert_clean_error(run_cli("evaluate", "merge", data / "wave" / "wave-1.csv"), EXIT_INPUT)
    assert not (tmp_path / "out.json").exists()


def _children(pid: int) -> list[int]:
    path = Path(f"/proc/{pid}/task/{pid}/children")
    return [int(c) for c in path.read_text().split()] if path.exists() else []


@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="needs Linux /proc")
def test_ctrl_c_during_parallel_protocol_writes_nothing(data, tmp_path):
    env = dict(os.environ)
    env.pop("GESTURECLI_DEBUG", None)
    out = tmp_path / "p.json"
    proc = subprocess.Popen(
        [sys.executable, "-m", "gesturecli", "evaluate", "protocol", *GESTURES, "-f", "json", "-o", out,
         "--save-models", tmp_path / "models", "-j", "2", "-q"],
        cwd=data, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not _children(proc.pid) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    workers = _children(proc.pid)
    assert workers, "the workers never started"
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == EXIT_INTERRUPTED, err
    assert err.strip().splitlines()[-1] == "interrupted: no output was written", err
    assert "Traceback" not in err
    assert not out.exists() and not (tmp_path / "models").exists()
    assert [p for p in workers if Path(f"/proc/{p}").exists()] == []


_INTERRUPTED_WHILE_WRITING = """
import sys, threading, _thread
from gesturecli import parallel

def big(i):
    return bytes(16 << 20)  # written in two parts, and long enough to be cut in the middle

threading.Timer(0.5, _thread.interrupt_main).start()
try:
    parallel.ordered_map(big, list(range(200)), 2, lambda i, v: None)
except KeyboardInterrupt:
    print("interrupted", flush=True)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the workers are forked on Linux")
def test_ctrl_c_while_a_worker_writes_its_result_does_not_hang_at_exit():
    """Ctrl-C terminates workers in the middle of sending their (16 MB) results: the process
    still ends (before the fix, 4 runs in 4 hung in the pool's reader thread at exit)."""
    proc = subprocess.run([sys.executable, "-c", _INTERRUPTED_WHILE_WRITING], capture_output=True,
                          text=True, timeout=60)
    assert (proc.returncode, proc.stdout) == (0, "interrupted\n"), proc.stderr
    assert "Traceback" not in proc.stderr


def _die(x: int) -> int:
    if x == 1:
        os.kill(os.getpid(), signal.SIGKILL)
    return x


def test_a_worker_that_dies_is_an_error_not_a_hang():
    got = []
    with pytest.raises(RuntimeError, match="worker process died"):
        parallel.ordered_map(_die, [0, 1, 2], 2, lambda _, v: got.append(v))
    assert got in ([], [0])
