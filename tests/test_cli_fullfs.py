"""A write the operating system refuses (a full disk, a quota, a file size limit): exit 7 and
`cannot write OUT: <the system's reason>`, whichever layer met it (docs/cli.md#exit-codes)."""

from __future__ import annotations

import os
import resource
import subprocess
import sys
from dataclasses import replace

import pytest
from synthetic import synthetic_demonstration

from gesturecli import fileio, storage
from gesturecli.errors import EXIT_OUTPUT, OutputError

# What h5py raises when HDF5 cannot flush a file it closes on a full disk (RuntimeError) and when a
# write fails (OSError, no errno of its own): the system's errno is only inside the text.
_HDF5_CLOSE = ("Disable slist on flush dest failure failed (file write failed: time = Thu Dec 24 16:34:10 2026\n"
               ", filename = '/t/.models.d.tmp/g/.m.h5.tmp', file descriptor = 3, errno = 28, error message = "
               "'No space left on device', buf = 0x55, total write size = 2048, bytes this sub-write = 2048)")


@pytest.mark.parametrize("exc", [RuntimeError(_HDF5_CLOSE), OSError(_HDF5_CLOSE.replace("Disable slist on "
                                 "flush dest failure failed", "Can't synchronously write data"))])
def test_an_hdf5_write_failure_is_the_systems_error_named_by_the_output(tmp_path, exc):
    """It was 'internal error: RuntimeError: Disable slist ...' (exit 1) for evaluate protocol
    --save-models on a full disk, and a 300-character message with HDF5's buffer address otherwise."""
    with pytest.raises(OutputError) as info, fileio.transaction():
        fileio.make_output_folder(tmp_path / "models")
        with fileio.atomic_path(tmp_path / "models" / "m.h5"):
            raise exc
    assert str(info.value) == f"cannot write {tmp_path / 'models' / 'm.h5'}: No space left on device"
    assert os.listdir(tmp_path) == []


def test_a_runtime_error_that_is_not_the_systems_stays_a_bug(tmp_path):
    with pytest.raises(RuntimeError, match="a bug"), fileio.atomic_path(tmp_path / "m.h5"):
        raise RuntimeError("a bug")
    assert os.listdir(tmp_path) == []


def _limit_file_size() -> None:  # writes beyond 20 kB fail with EFBIG (Python ignores SIGXFSZ)
    resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))


@pytest.mark.parametrize("kind", ["model", "trajectory"])
def test_a_file_size_limit_is_exit_7_with_the_reason(tmp_path, kind):
    """A model (HDF5) or a CSV beyond RLIMIT_FSIZE: the one-line reason, no output, no temporary."""
    from gesturecli.model import fit_model

    demo = replace(synthetic_demonstration(1, seed=0, n_samples=2000), gesture="wave")
    storage.write_demonstration(demo, tmp_path / "d.h5")
    model = tmp_path / "m.h5"
    if kind == "model":
        args = ["fit", str(tmp_path / "d.h5"), "-o", str(model), "--steps", "2000", "-k", "2"]
    else:
        storage.write_model(fit_model([demo], seed=0), model)
        args = ["reproduce", str(model), "-o", str(tmp_path / "t.csv"), "--steps", "5000"]
    before = sorted(os.listdir(tmp_path))
    proc = subprocess.run([sys.executable, "-m", "gesturecli", *args], capture_output=True, text=True,
                          preexec_fn=_limit_file_size, timeout=300)
    assert proc.returncode == EXIT_OUTPUT, proc.stderr
    assert proc.stderr.strip().splitlines()[-1] == f"error: cannot write {args[3]}: File too large", proc.stderr
    assert sorted(os.listdir(tmp_path)) == before


@pytest.mark.parametrize("limit", [1000, 3000, 6000])
@pytest.mark.parametrize("command", ["fit", "protocol", "reproduce"])
def test_hdf5_does_not_crash_when_a_write_fails(tmp_path, command, limit):
    """HDF5 crashed (SIGSEGV, exit -11, HDF5's traceback on stderr, a hidden temporary left) when a
    write of its own failed early in the file: all nine cases here did before. Models,
    demonstrations and trajectories are now built in memory and written by Python's I/O."""
    from gesturecli.errors import EXIT_OUTPUT

    demos = tmp_path / "wave"
    demos.mkdir()
    for s in range(2):
        storage.write_demonstration(replace(synthetic_demonstration(1, seed=s, n_samples=200), gesture="wave"),
                                    demos / f"{s}.h5")
    out = tmp_path / "out"
    out.mkdir()
    args = {"fit": ["fit", str(demos / "0.h5"), "-o", "m.h5", "-k", "2"],
            "protocol": ["evaluate", "protocol", str(demos), "--save-models", "models", "-q", "--jobs", "1", "-k", "2"],
            "reproduce": ["reproduce", str(tmp_path / "m.h5"), "-o", "t.h5"]}[command]
    if command == "reproduce":
        assert subprocess.run([sys.executable, "-m", "gesturecli", "fit", str(demos / "0.h5"), "-o",
                               str(tmp_path / "m.h5"), "-k", "2", "-q"]).returncode == 0

    def limited() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    proc = subprocess.run([sys.executable, "-m", "gesturecli", *args], capture_output=True, text=True,
                          preexec_fn=limited, cwd=out, timeout=300)
    assert proc.returncode == EXIT_OUTPUT, proc.stderr[-2000:]
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: cannot write ") and \
        lines[0].endswith(": File too large"), proc.stderr[-2000:]
    assert os.listdir(out) == []


def test_the_memory_estimate_of_an_h5_reproduction_counts_its_image(tmp_path):
    """reproduce -o T.h5 builds a small file in memory: its image and the image's copy, twice one
    set of covariances more than -o T.csv (16 joints, 1000 points: 6.2 MB for the CSV, 10.3 MB
    for the .h5, from ready.reproduction_bytes and storage.image_bytes)."""
    from gesturecli.errors import EXIT_USAGE
    from gesturecli.model import fit_model
    from gesturecli.robot import ready

    from conftest import run_cli

    demo = replace(synthetic_demonstration(1, seed=0, n_samples=200), gesture="wave")
    model = fit_model([demo], seed=0, n_components=2)
    storage.write_model(model, tmp_path / "m.h5")
    csv_bytes = ready.reproduction_bytes(model, 1000, False)
    h5_bytes = csv_bytes + 2 * (csv_bytes // 3)
    assert storage.image_bytes(csv_bytes // 3) == h5_bytes - csv_bytes
    budget = {"GESTURECLI_MAX_MEMORY": str((csv_bytes + h5_bytes) // 2)}
    ok = run_cli("reproduce", tmp_path / "m.h5", "-o", tmp_path / "t.csv", "--steps", "1000", "-q", env=budget)
    assert ok.returncode == 0, ok.stderr
    refused = run_cli("reproduce", tmp_path / "m.h5", "-o", tmp_path / "t.h5", "--steps", "1000", env=budget)
    assert refused.returncode == EXIT_USAGE and "--steps 1000" in refused.stderr, refused.stderr
    assert not (tmp_path / "t.h5").exists()


def test_an_output_above_the_image_limit_is_written_by_hdf5_the_same(tmp_path, monkeypatch):
    """Above storage.IMAGE_LIMIT HDF5 writes the file itself: the same demonstration and
    trajectory come back as through the in-memory image."""
    from gesturecli.model import fit_model, reproduce

    demo = replace(synthetic_demonstration(1, seed=0, n_samples=300), gesture="wave")
    traj = reproduce(fit_model([demo], seed=0, n_components=2), steps=50)
    storage.write_demonstration(demo, tmp_path / "image.h5")
    storage.write_trajectory(traj, tmp_path / "image-t.h5")
    monkeypatch.setattr(storage, "IMAGE_LIMIT", 0)
    storage.write_demonstration(demo, tmp_path / "direct.h5")
    storage.write_trajectory(traj, tmp_path / "direct-t.h5")
    a, b = storage.read_demonstration(tmp_path / "image.h5"), storage.read_demonstration(tmp_path / "direct.h5")
    assert (a.time == b.time).all() and (a.angles == b.angles).all() and a.joint_names == b.joint_names
    import h5py

    with h5py.File(tmp_path / "image-t.h5", "r") as fa, h5py.File(tmp_path / "direct-t.h5", "r") as fb:
        assert sorted(fa) == sorted(fb) and "angle_covariances" in fa
        assert all((fa[k][()] == fb[k][()]).all() for k in fa)
        assert dict(fa.attrs) == dict(fb.attrs)
    assert sorted(os.listdir(tmp_path)) == ["direct-t.h5", "direct.h5", "image-t.h5", "image.h5"]


class _Disk:
    """What os.statvfs says of a file system with ``free`` bytes left."""

    def __init__(self, free: int) -> None:
        self.f_frsize, self.f_bavail, self.f_bfree = 4096, free // 4096, free // 4096


@pytest.mark.parametrize(("limit", "free", "reason"), [(1_000_000, 10**12, "File too large"),
                                                       (resource.RLIM_INFINITY, 1_000_000, "No space left on device")])
def test_a_large_hdf5_output_is_refused_before_hdf5_writes_it(tmp_path, monkeypatch, limit, free, reason):
    """A demonstration of 20 MB (an hour's take is 50) past ulimit -f or the free space: refused
    before HDF5 writes a byte (it would crash midway), the system's reason, nothing left."""
    demo = replace(synthetic_demonstration(1, seed=0, n_samples=150_000), gesture="wave")
    assert demo.time.nbytes + demo.angles.nbytes > storage.IMAGE_LIMIT
    monkeypatch.setattr(resource, "getrlimit", lambda _which: (limit, limit))
    monkeypatch.setattr(os, "statvfs", lambda _path: _Disk(free))
    with pytest.raises(OutputError) as info:
        storage.write_demonstration(demo, tmp_path / "d.h5")
    assert str(info.value) == f"cannot write {tmp_path / 'd.h5'}: {reason}"
    assert os.listdir(tmp_path) == []


_PEAK = r"""
import sys
from dataclasses import replace
sys.path.insert(0, sys.argv[1])
from synthetic import synthetic_demonstration
from gesturecli import storage

def status(key):
    with open("/proc/self/status") as fh:
        return next(int(line.split()[1]) for line in fh if line.startswith(key + ":")) * 1024

demo = replace(synthetic_demonstration(1, seed=0, n_samples=int(sys.argv[3])), gesture="wave")
storage.write_demonstration(demo, sys.argv[2] + "-warm.h5")
with open("/proc/self/clear_refs", "w") as fh:
    fh.write("5")
before = status("VmRSS")
storage.write_demonstration(demo, sys.argv[2])
print(status("VmHWM") - before, demo.time.nbytes + demo.angles.nbytes)
"""


@pytest.mark.skipif(not os.access("/proc/self/clear_refs", os.W_OK), reason="needs Linux's /proc/self/clear_refs")
def test_a_large_demonstration_is_written_without_a_copy_in_memory(tmp_path):
    """Writing a demonstration of 20 MB of arrays takes little memory beyond them: 2.3 times
    their size when every HDF5 output was built in memory, under 1 % here (57 kB)."""
    from pathlib import Path

    tests = str(Path(__file__).resolve().parent)
    done = subprocess.run([sys.executable, "-c", _PEAK, tests, str(tmp_path / "d.h5"), "150000"],
                          capture_output=True, text=True, check=True, timeout=300)
    peak, payload = map(int, done.stdout.split())
    assert payload > storage.IMAGE_LIMIT
    assert peak < 0.5 * payload, (peak, payload)
