"""Lock files of models (docs/cli.md#update): an update that writes nothing leaves none behind."""

from __future__ import annotations

import subprocess
import sys
import time
from dataclasses import replace

import pytest
from synthetic import synthetic_demonstration

from gesturecli import fileio, storage
from gesturecli.errors import EXIT_INPUT, EXIT_NOT_RECOGNISED, EXIT_USAGE

from conftest import assert_clean_error, run_cli


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("locks")
    demos = []
    for s in range(2):
        demo = replace(synthetic_demonstration(1, seed=s, n_samples=120), gesture="wave")
        storage.write_demonstration(demo, d / f"wave-{s}.h5")
        demos.append(d / f"wave-{s}.h5")
    proc = run_cli("fit", demos[0], "-o", d / "wave.h5", "--seed", "1")
    assert proc.returncode == 0, proc.stderr
    return {"demo": demos[1], "first": demos[0], "model": d / "wave.h5"}


def _locks(folder):
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".lock"))


@pytest.mark.parametrize("case", ["missing", "demonstration", "other tool", "not HDF5", "folder"])
def test_an_update_of_an_unusable_model_leaves_no_lock_file(files, tmp_path, case):
    """A mistyped or unusable MODEL is an input error (exit 3) and leaves no MODEL.lock beside it
    (a folder as MODEL was exit 7, 'cannot write', before its input check)."""
    import h5py

    model = tmp_path / "m.h5"
    if case == "demonstration":
        model.write_bytes(files["first"].read_bytes())
    elif case == "other tool":
        with h5py.File(model, "w") as f:
            f["x"] = [1.0, 2.0]
    elif case == "not HDF5":
        model.write_text("time,a\n0,1\n")
    elif case == "folder":
        model.mkdir()
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()}
    proc = run_cli("update", model, files["demo"])
    assert_clean_error(proc, EXIT_INPUT)
    assert str(model.name) in proc.stderr
    assert _locks(tmp_path) == []
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()} == before


def test_a_refused_update_removes_only_the_lock_file_it_made(files, tmp_path):
    model = tmp_path / "m.h5"
    model.write_bytes(files["model"].read_bytes())
    refused = ("update", model, files["demo"], "--min-loglik", "1e9")
    proc = run_cli(*refused)
    assert_clean_error(proc, EXIT_NOT_RECOGNISED)
    assert _locks(tmp_path) == [], "the refused update made the lock file and must remove it"
    proc = run_cli(*refused, "-o", tmp_path / "new.h5")
    assert_clean_error(proc, EXIT_NOT_RECOGNISED)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.h5"]
    proc = run_cli("update", model, files["demo"], "--force", "-q")
    assert proc.returncode == 0, proc.stderr
    assert _locks(tmp_path) == ["m.h5.lock"], "a model once updated keeps its lock file"
    proc = run_cli(*refused)
    assert_clean_error(proc, EXIT_NOT_RECOGNISED)
    assert _locks(tmp_path) == ["m.h5.lock"], "a lock file that was there stays"
    assert storage.read_model(model).n_demonstrations == 2


def test_model_and_demo_the_same_file_names_the_argument(files, tmp_path):
    demo = tmp_path / "d.h5"
    demo.write_bytes(files["first"].read_bytes())
    proc = run_cli("update", demo, demo)
    assert_clean_error(proc, EXIT_USAGE)
    assert "error: MODEL " in proc.stderr and " -o " not in proc.stderr


_HOLDER = """
import sys, time
from gesturecli import fileio
with fileio.locked(sys.argv[1]):
    t0 = time.time()
    time.sleep(float(sys.argv[2]))
    t1 = time.time()
print(t0, t1)
"""


def test_a_lock_file_removed_under_a_waiter_still_excludes(tmp_path):
    """A process waiting on a lock file that its creator removes (it wrote nothing) takes the lock
    of the file now at the path, so it never holds the lock at the same time as a newcomer."""
    target = tmp_path / "m.h5"
    with fileio.locked(target):  # creates m.h5.lock; writes nothing, so releasing removes it
        waiter = subprocess.Popen([sys.executable, "-c", _HOLDER, str(target), "1.0"],
                                  stdout=subprocess.PIPE, text=True)
        time.sleep(1.5)  # the waiter has opened the lock file and is blocked on it
        assert fileio.lock_path(target).exists()
    newcomer = subprocess.Popen([sys.executable, "-c", _HOLDER, str(target), "1.0"],
                                stdout=subprocess.PIPE, text=True)
    spans = []
    for p in (waiter, newcomer):
        out, _ = p.communicate(timeout=60)
        assert p.returncode == 0
        spans.append(tuple(map(float, out.split())))
    (a0, a1), (b0, b1) = sorted(spans)
    assert a1 <= b0, f"both held the lock at once: {spans}"
