"""`classify --batch` and `spot --batch`: many recordings, --jobs, --shard I/N, --executor dask:// (issue 30).

Each recording of a batch must get what the one-recording command gives it (the same JSON
document, on one line), whatever runs it: one process, a pool of --jobs, or a Dask cluster. The
N shards of a job array, put one after the other in shard order, must be the whole run: every
recording in exactly one shard, the recordings sorted by path. The Dask tests need the extra
(``pip install 'gesturecli[dask]'``) and are skipped without it; the others are not.
"""

from __future__ import annotations

import json
import warnings
from itertools import chain
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from spotting_helpers import as_demonstration, gesture_models, long_recording, motion

from gesturecli import batch, recognition, spotting, storage
from gesturecli.errors import EXIT_INPUT, EXIT_NOT_RECOGNISED, EXIT_USAGE, DataError, UsageError
from gesturecli.sampledata.gestures import GESTURES

from conftest import assert_clean_error, run_cli

KNOWN = GESTURES[:3]  # the gestures with a model


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """Models of three gestures; demonstrations of four (the fourth has no model); three long recordings."""
    root = tmp_path_factory.mktemp("batch")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        models = gesture_models(KNOWN)
    (root / "models").mkdir()
    for name, m in models:
        storage.write_model(recognition.calibrated(m), root / "models" / f"{name}.h5")
    (root / "demos").mkdir()
    for g in GESTURES[:4]:
        storage.write_demonstration(as_demonstration(motion(g, 7), g.name), root / "demos" / f"{g.name}.h5")
    (root / "takes").mkdir()
    for i, gestures in enumerate((KNOWN, KNOWN[::-1], KNOWN[1:])):
        rec, _, _ = long_recording(gestures=gestures, seed=i)
        storage.write_demonstration(rec, root / "takes" / f"take-{i}.h5")
    storage.write_demonstration(as_demonstration(np.zeros((600, 16)) + 1e-3), root / "still.h5")
    return root


def _models(root: Path):
    return [(str(p), storage.read_model(p)) for p in storage.find_models([root / "models"])]


# ----------------------------------------------------------------------------- recordings and shards


def test_recordings_are_the_folders_files_sorted_by_path_each_once(data):
    takes = sorted((data / "takes").iterdir(), key=str)
    assert batch.recordings([data / "takes"]) == takes
    assert batch.recordings([data / "still.h5", data / "takes"]) == sorted([data / "still.h5", *takes], key=str)
    with pytest.raises(UsageError, match="given twice"):
        batch.recordings([data / "takes", takes[1]])
    with pytest.raises(UsageError, match="at least one recording"):
        batch.recordings([])


@given(st.sets(st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\0"), min_size=1,
                       max_size=8), min_size=1, max_size=40), st.integers(1, 12))
def test_shards_partition_the_sorted_recordings(names, count):
    paths = [Path(n) for n in names]
    count = min(count, len(set(map(str, paths))))
    shards = [batch.shard(paths, i, count) for i in range(1, count + 1)]
    whole = sorted({str(p) for p in paths})
    assert [str(p) for p in chain(*shards)] == whole  # every recording once, in sorted order: disjoint, complete
    assert batch.shard(paths[::-1], 1, count) == shards[0]  # stable: the order given does not matter
    assert max(map(len, shards)) - min(map(len, shards)) <= 1


def test_an_empty_shard_is_refused():
    with pytest.raises(UsageError, match="--shard 1/4: 3 recording"):
        batch.shard([Path("a"), Path("b"), Path("c")], 1, 4)


# ----------------------------------------------------------------------------- the library: --jobs gives --jobs 1


def test_classify_recordings_are_each_classify_whatever_the_jobs(data):
    models = _models(data)
    paths = batch.recordings([data / "demos"])
    one = batch.classify_recordings(paths, models, jobs=1)
    assert batch.classify_recordings(paths, models, jobs=2) == one  # dataclasses of floats: exactly equal
    for p, scores in zip(paths, one):
        assert scores == recognition.classify(storage.read_demonstration(p), models)
    known = {g.name for g in KNOWN}  # the fourth gesture has no model: recognised by none
    assert {p.stem: s[0].recognised for p, s in zip(paths, one)} == {g.name: g.name in known for g in GESTURES[:4]}
    assert all(s[0].name == str(data / "models" / f"{p.stem}.h5") for p, s in zip(paths, one) if p.stem in known)


def test_spot_recordings_are_each_spot_whatever_the_jobs(data):
    models = _models(data)
    paths = batch.recordings([data / "takes", data / "still.h5"])
    one = batch.spot_recordings(paths, models, jobs=1)
    assert batch.spot_recordings(paths, models, jobs=2) == one
    for p, got in zip(paths, one):
        demo = storage.read_demonstration(p)
        assert (got.detections, got.windows) == spotting.spot(demo, models)
        assert got.recording == str(p) and got.duration == demo.duration
    assert [len(r.detections) for r in one] == [0, 3, 3, 2]  # still.h5 sorts first


def test_a_failing_recording_is_named_and_is_the_first_in_order(data, tmp_path):
    models = _models(data)
    bad = tmp_path / "z-arms.h5"  # none of the models' joints
    d = as_demonstration(np.zeros((300, 16)))
    storage.write_demonstration(type(d)(d.time, d.angles[:, :2], ("tail", "fin"), np.ones(2, bool)), bad)
    with pytest.raises(DataError, match=f"^{bad}: no model has the recording's joints"):
        batch.spot_recordings([data / "still.h5", bad], models, jobs=2)


# ----------------------------------------------------------------------------- the command line


def test_classify_batch_json_lines_are_the_single_commands_documents(data):
    whole = run_cli("classify", "--batch", data / "demos", data / "models", "--json", "-j", "2")
    assert whole.returncode == EXIT_NOT_RECOGNISED, whole.stderr  # one demonstration has no model
    lines = whole.stdout.splitlines()
    demos = batch.recordings([data / "demos"])
    assert len(lines) == len(demos)
    for line, p in zip(lines, demos):
        single = run_cli("classify", p, data / "models", "--json")
        assert json.loads(line) == json.loads(single.stdout)
    table = run_cli("classify", "--batch", data / "demos", data / "models")
    assert "4 demonstration(s), 3 recognised" in table.stdout and table.stdout.count(" no\n") == 1
    names = {g.name for g in KNOWN}
    known = run_cli("classify", *(a for p in demos if p.stem in names for a in ("--batch", p)), data / "models")
    assert known.returncode == 0, known.stderr


def test_spot_batch_json_lines_are_the_single_commands_documents(data, tmp_path):
    out = tmp_path / "found.jsonl"
    whole = run_cli("spot", "--batch", data / "takes", data / "models", "--json", "-o", out)
    assert whole.returncode == 0, whole.stderr
    assert f"wrote {out}" in whole.stderr and "3 recording(s)" in whole.stderr and whole.stdout == ""
    for line, p in zip(out.read_text().splitlines(), batch.recordings([data / "takes"]), strict=True):
        single = run_cli("spot", p, data / "models", "--json")
        assert json.loads(line) == json.loads(single.stdout)
    table = run_cli("spot", "--batch", data / "takes", "--batch", data / "still.h5", data / "models")
    assert table.returncode == EXIT_NOT_RECOGNISED  # no gesture in still.h5
    assert "8 gesture(s) found in 3 of 4 recording(s)" in table.stdout


@pytest.mark.parametrize("command", ["classify", "spot"])
def test_merged_shards_are_the_whole_run(data, command):
    inputs = [data / "takes", data / "still.h5"] if command == "spot" else [data / "demos", data / "still.h5"]
    whole = run_cli(command, *(a for p in inputs for a in ("--batch", p)), data / "models", "--json", "-j", "1")
    parts = [run_cli(command, *(a for p in inputs for a in ("--batch", p)), data / "models", "--json",
                     "--shard", f"{i}/3") for i in (1, 2, 3)]
    assert all(p.returncode in (0, EXIT_NOT_RECOGNISED) for p in parts), [p.stderr for p in parts]
    n = len(whole.stdout.splitlines())
    assert n == len(batch.recordings(inputs))
    assert [len(p.stdout.splitlines()) for p in parts] == [i * n // 3 - (i - 1) * n // 3 for i in (1, 2, 3)]
    assert "".join(p.stdout for p in parts) == whole.stdout


def test_batch_options_are_checked_before_any_work(data, tmp_path):
    out = tmp_path / "o.jsonl"
    demo = data / "demos" / f"{KNOWN[0].name}.h5"
    for args, text in ((("classify", demo, data / "models", "-j", "2"), "--jobs 2: only with --batch"),
                       (("spot", demo, data / "models", "--shard", "1/2"), "--shard 1/2: only with --batch"),
                       (("classify", demo, data / "models", "-o", out), "only with --batch"),
                       (("classify", demo), "give the DEMO then at least one MODEL"),
                       (("classify", "--batch", data / "demos", data / "models", "--shard", "5/4"), "--shard '5/4'"),
                       (("classify", "--batch", data / "demos", data / "models", "--shard", "1/5"), "leave this shard"),
                       (("spot", "--batch", data / "takes", data / "models", "--executor", "dask://nowhere"),
                        "--executor 'dask://nowhere'"),
                       (("spot", "--batch", data / "takes", data / "models", "--executor", "dask://h:8786",
                         "-j", "2"), "leave --jobs out"),
                       (("spot", "--batch", data / "takes", data / "models", "-o", data / "takes" / "take-1.h5"),
                        "refusing to replace an input")):
        proc = run_cli(*args)
        assert_clean_error(proc, EXIT_USAGE)
        assert text in proc.stderr, (args, proc.stderr)
    assert not out.exists()


def test_a_failed_batch_writes_nothing(data, tmp_path):
    out = tmp_path / "o.jsonl"
    missing = tmp_path / "missing.h5"
    proc = run_cli("classify", "--batch", data / "demos", "--batch", missing, data / "models", "-o", out)
    assert_clean_error(proc, EXIT_INPUT)
    assert "missing.h5" in proc.stderr and not out.exists()


# ----------------------------------------------------------------------------- on a Dask cluster


def test_dask_gives_the_jobs_1_results(dask_cluster, data):
    from gesturecli import cluster

    models = _models(data)
    takes, demos = batch.recordings([data / "takes"]), batch.recordings([data / "demos"])
    with cluster.dask_executor(dask_cluster) as pool:
        spotted = batch.spot_recordings(takes, models, executor=pool)
        scored = batch.classify_recordings(demos, models, executor=pool)
    assert spotted == batch.spot_recordings(takes, models, jobs=1)
    assert scored == batch.classify_recordings(demos, models, jobs=1)


@pytest.mark.parametrize("command", ["classify", "spot"])
def test_cli_on_dask_prints_the_jobs_1_output(dask_cluster, data, command):
    folder = data / ("takes" if command == "spot" else "demos")
    remote = run_cli(command, "--batch", folder, data / "models", "--json", "--executor", dask_cluster)
    local = run_cli(command, "--batch", folder, data / "models", "--json", "-j", "1")
    assert remote.returncode == local.returncode and remote.stdout == local.stdout
