"""`evaluate protocol --executor dask://HOST:PORT` and `--shard I/N` (issue 30, section 1).

On a Dask cluster the protocol must give what `--jobs 1` gives: the same numbers (exactly, the
JSON without its wall times), progress and warnings in gesture order, the first failing
gesture's error. The N shards of a job array, merged in shard order, must give the run over all
the gestures sorted by name. The Dask tests need the extra (``pip install 'gesturecli[dask]'``)
and are skipped without it; the shard and option tests are not.
"""

from __future__ import annotations

import _thread
import json
import threading
import time
import warnings
from itertools import chain

import numpy as np
import pytest
import test_evaluate_parallel
from hypothesis import given
from hypothesis import strategies as st
from test_evaluate_parallel import FAST, FAST_OPTIONS, GESTURES, _groups, _run, without_times

from gesturecli import cluster
from gesturecli import evaluate as ev
from gesturecli.demonstration import Demonstration
from gesturecli.errors import EXIT_USAGE, DataError, UsageError

from conftest import assert_clean_error, run_cli

#: The demonstration folders (wave, stop, bow) and their `--jobs 1` results, shared with the `--jobs` tests.
data = test_evaluate_parallel.data
all_json = test_evaluate_parallel.all_json

# ----------------------------------------------------------------------------- options


def test_executor_values():
    assert cluster.scheduler_address("local") is None
    assert cluster.scheduler_address("dask://head-node:8786") == "tcp://head-node:8786"
    assert cluster.scheduler_address("dask://10.0.0.7:08786/") == "tcp://10.0.0.7:8786"
    assert cluster.scheduler_address("dask://[::1]:8786") == "tcp://[::1]:8786"
    for bad in ("", "dask", "dask://host", "dask://:8786", "dask://host:0", "dask://host:65536",
                "tcp://host:8786", "dask://host:port", "Local"):
        with pytest.raises(UsageError, match="--executor"):
            cluster.scheduler_address(bad)


def test_shard_values():
    assert cluster.parse_shard("3/10") == (3, 10)
    assert cluster.parse_shard(" 1 / 1 ") == (1, 1)
    for bad in ("0/3", "4/3", "1/0", "3", "1/2/3", "a/b", "-1/2", "1.5/2", ""):
        with pytest.raises(UsageError, match="--shard"):
            cluster.parse_shard(bad)


@given(st.sets(st.text(min_size=1, max_size=6), max_size=40), st.integers(1, 12))
def test_shards_split_the_sorted_names_into_contiguous_near_equal_blocks(names, count):
    shards = [cluster.shard_names(names, i, count) for i in range(1, count + 1)]
    assert list(chain(*shards)) == sorted(names)  # each name once, in sorted order
    sizes = [len(s) for s in shards]
    assert max(sizes) - min(sizes) <= 1
    assert cluster.shard_names(list(names)[::-1], 1, count) == shards[0]  # the input order does not matter


def test_shard_names_by_hand():
    names = ["wave", "stop", "bow", "point", "come"]  # sorted: bow come point stop wave
    assert [cluster.shard_names(names, i, 2) for i in (1, 2)] == [["bow", "come"], ["point", "stop", "wave"]]
    assert [cluster.shard_names(names, i, 5) for i in range(1, 6)] == [[n] for n in sorted(names)]
    assert cluster.shard_names(names, 6, 7) == ["stop"] and cluster.shard_names(names, 1, 7) == []


# ----------------------------------------------------------------------------- --shard on the command line


def test_merged_shards_are_the_sorted_whole_run(data, tmp_path):
    ordered = sorted(GESTURES)  # bow, stop, wave: the whole run in that order
    whole = run_cli("evaluate", "protocol", *ordered, *FAST_OPTIONS, "-f", "json", "-q", "-j", "1", cwd=data)
    assert whole.returncode == 0, whole.stderr
    parts = []
    for i in (1, 2):  # shard 1 of 2: bow; 2 of 2: stop, wave (the folders given in any order)
        out = tmp_path / f"shard-{i}.json"
        proc = run_cli("evaluate", "protocol", *GESTURES, *FAST_OPTIONS, "--shard", f"{i}/2", "-f", "json",
                       "-o", out, "-q", "-j", "1", cwd=data)
        assert proc.returncode == 0, proc.stderr
        parts.append(out)
    assert list(json.loads(parts[0].read_text())["gestures"]) == ["bow"]
    assert list(json.loads(parts[1].read_text())["gestures"]) == ["stop", "wave"]
    merged = run_cli("evaluate", "merge", *parts)
    assert merged.returncode == 0, merged.stderr
    assert without_times(json.loads(merged.stdout)) == without_times(json.loads(whole.stdout))


def test_shard_reads_only_its_gestures_and_refuses_an_empty_one(data, tmp_path):
    broken = tmp_path / "zzz"  # sorted last: shard 1 of 2 never reads it
    broken.mkdir()
    for s in (1, 2, 3):
        (broken / f"zzz-{s}.csv").write_text("not a demonstration\n")
    folders = [data / g for g in GESTURES]
    proc = run_cli("evaluate", "protocol", *folders, broken, *FAST_OPTIONS, "--shard", "1/2", "-f", "json", "-q",
                   "-j", "1")
    assert proc.returncode == 0, proc.stderr
    assert list(json.loads(proc.stdout)["gestures"]) == ["bow", "stop"]
    out = tmp_path / "empty.json"
    proc = run_cli("evaluate", "protocol", *folders, *FAST_OPTIONS, "--shard", "1/4", "-o", out, "-q")
    assert_clean_error(proc, EXIT_USAGE)
    assert "--shard 1/4" in proc.stderr and "3 gesture(s)" in proc.stderr and not out.exists()
    assert_clean_error(run_cli("evaluate", "protocol", *folders, "--shard", "0/4", "-q"), EXIT_USAGE)


def test_bad_executor_is_refused_before_any_work(data, tmp_path):
    out = tmp_path / "p.json"
    proc = run_cli("evaluate", "protocol", *GESTURES, "--executor", "dask://nowhere", "-o", out, "-q", cwd=data)
    assert_clean_error(proc, EXIT_USAGE)
    assert "--executor 'dask://nowhere'" in proc.stderr and not out.exists()


def test_missing_extra_is_a_clean_usage_error(data, tmp_path):
    hidden = tmp_path / "site" / "distributed"
    hidden.mkdir(parents=True)
    (hidden / "__init__.py").write_text(  # what Python raises when the extra is not installed
        "raise ModuleNotFoundError(\"No module named 'distributed'\", name='distributed')\n")
    out = tmp_path / "p.json"
    proc = run_cli("evaluate", "protocol", *GESTURES, "--executor", "dask://127.0.0.1:8786", "-o", out, "-q",
                   cwd=data, env={"PYTHONPATH": str(tmp_path / "site")})
    assert_clean_error(proc, EXIT_USAGE)
    assert "gesturecli[dask]" in proc.stderr and not out.exists()


# ----------------------------------------------------------------------------- on a Dask cluster


def test_dask_gives_the_serial_results_and_progress(dask_cluster):
    """On worker threads in this process: the results and progress of --jobs 1 (for the warnings see
    :func:`test_dask_worker_processes_give_the_same_results_progress_and_warnings`)."""
    summary, steps, _ = _run(_groups(), jobs=1)
    with cluster.dask_executor(dask_cluster) as pool:
        got, got_steps, _ = _run(_groups(), jobs=1, executor=pool)
        one, _, _ = _run(dict(list(_groups().items())[:1]), jobs=1, executor=pool)  # one gesture goes there too
    assert without_times(got.to_dict()) == without_times(summary.to_dict())
    assert list(got.results) == list(GESTURES)
    assert got_steps == steps
    assert list(one.results) == ["wave"]
    assert without_times(one.to_dict())["gestures"]["wave"] == without_times(summary.to_dict())["gestures"]["wave"]


def test_dask_reports_the_first_failing_gesture(dask_cluster):
    groups = _groups()
    for g in ("stop", "bow"):  # a demonstration with none of model 1's joints
        d = groups[g][1]
        groups[g][1] = Demonstration(d.time, d.angles[:, :3], ("tail", "fin", "wing"), np.ones(3, bool),
                                     gesture=g)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(DataError) as serial:
            ev.run_protocols(groups, settings=FAST, jobs=1)
        with cluster.dask_executor(dask_cluster) as pool, pytest.raises(DataError) as remote:
            ev.run_protocols(groups, settings=FAST, executor=pool)
    assert str(remote.value) == str(serial.value) and "gesture 'stop'" in str(serial.value)


def test_cli_on_dask_writes_the_jobs_1_results(dask_cluster, data, all_json):
    proc = run_cli("evaluate", "protocol", *GESTURES, *FAST_OPTIONS, "-f", "json", "-q",
                   "--executor", dask_cluster, cwd=data)
    assert proc.returncode == 0, proc.stderr
    assert without_times(json.loads(proc.stdout)) == without_times(all_json)
    one = run_cli("evaluate", "protocol", *GESTURES, *FAST_OPTIONS, "-f", "json", "-q", "-j", "1", cwd=data)
    assert proc.stderr == one.stderr and proc.stderr.startswith("warning: ")


def test_unreachable_scheduler_is_a_clean_usage_error(data, tmp_path):
    pytest.importorskip("distributed")
    out = tmp_path / "p.json"
    proc = run_cli("evaluate", "protocol", *GESTURES, *FAST_OPTIONS, "--executor", "dask://127.0.0.1:9",
                   "-o", out, "-q", cwd=data, env={"DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "1s"})
    assert_clean_error(proc, EXIT_USAGE)
    assert "no Dask scheduler answered at tcp://127.0.0.1:9 within 1 s" in proc.stderr and not out.exists()


def _slow(x: int) -> int:
    time.sleep(0.2)
    return x


def test_ctrl_c_on_dask_cancels_the_jobs_not_done(dask_cluster):
    from gesturecli import parallel

    distributed = pytest.importorskip("distributed")
    got: list[int] = []
    timer = threading.Timer(0.7, _thread.interrupt_main)
    with cluster.dask_executor(dask_cluster) as pool, \
            distributed.Client(dask_cluster.replace("dask://", "tcp://"), set_as_default=False) as watcher:
        with pytest.raises(KeyboardInterrupt):
            timer.start()
            parallel.ordered_map(_slow, list(range(40)), 1, lambda _i, v: got.append(v), executor=pool)
        # the 30-odd jobs left would keep the one worker busy for 6 s more: they must go at once
        deadline = time.monotonic() + 3
        while watcher.run_on_scheduler(_task_count) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert watcher.run_on_scheduler(_task_count) == 0
    assert 0 < len(got) < 40 and got == list(range(len(got)))  # in order, up to the interrupt


def _task_count(dask_scheduler) -> int:
    return len(dask_scheduler.tasks)


def test_workers_on_other_versions_are_refused(dask_cluster, monkeypatch):
    real = cluster._version
    monkeypatch.setattr(cluster, "_version", lambda package: "0.0.1" if package == "numpy" else real(package))
    with pytest.raises(UsageError, match=r"workers run other versions .*numpy 2\.\S+ \(here 0\.0\.1\)"):
        with cluster.dask_executor(dask_cluster):
            pass  # pragma: no cover - never entered


def test_a_scheduler_without_workers_warns():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=0, processes=False, protocol="tcp", dashboard_address=":0") as lc:
        with pytest.warns(RuntimeWarning, match="has no worker yet"):
            with cluster.dask_executor(lc.scheduler_address.replace("tcp://", "dask://")):
                pass


def test_jobs_with_a_dask_executor_is_refused(data):
    proc = run_cli("evaluate", "protocol", *GESTURES, "--executor", "dask://head-node:8786", "-j", "4", "-q", cwd=data)
    assert_clean_error(proc, EXIT_USAGE)
    assert "--jobs 4" in proc.stderr and "leave --jobs out" in proc.stderr


def test_dask_worker_processes_give_the_same_results_progress_and_warnings():
    """Workers in processes of their own, the jobs pickled there and back, as on a real cluster.

    The warnings are compared here, not on worker threads: a worker thread records a job's
    warnings in the process-wide state of :mod:`warnings` while this thread replays those of the
    job before, so on threads a warning can land in the next job's list (out of order; a real
    cluster's workers are processes, as are those of --jobs).
    """
    distributed = pytest.importorskip("distributed")
    summary, steps, caught = _run(_groups(), jobs=1)
    assert caught, "the small data should warn (BIC at the largest K): nothing compared otherwise"
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as lc:
        with cluster.dask_executor(lc.scheduler_address.replace("tcp://", "dask://")) as pool:
            got, got_steps, got_caught = _run(_groups(), jobs=1, executor=pool)
    assert without_times(got.to_dict()) == without_times(summary.to_dict())
    assert got_steps == steps and got_caught == caught


# ----------------------------------------------------------------------------- model updates on cluster filesystems


def test_a_filesystem_without_flock_is_a_clean_error(tmp_path, monkeypatch):
    """Lustre mounted without ``-o flock`` answers flock with ENOSYS: an OutputError naming the lock, not a crash."""
    import errno
    import fcntl

    from gesturecli import fileio
    from gesturecli.errors import OutputError

    def no_flock(*_args):
        raise OSError(errno.ENOSYS, "Function not implemented")

    monkeypatch.setattr(fcntl, "flock", no_flock)
    with pytest.raises(OutputError, match=r"cannot lock .*model\.h5\.lock: Function not implemented \(its filesystem"):
        with fileio.locked(tmp_path / "model.h5"):
            pass  # pragma: no cover - never entered
