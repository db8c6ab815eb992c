"""``ingest --jobs``: files read in a process pool give what reading them one by one gives.

The pool is used only for inputs of :data:`~gesturecli.ingest.parallel.MIN_POOL_BYTES` or
more; the tests lower it to 0 so that their small files go through the pool.
"""

from __future__ import annotations

import warnings

import ingest_helpers as H
import numpy as np
import pytest

from gesturecli.errors import InputError
from gesturecli.ingest import parallel
from gesturecli.ingest.pipeline import ingest, read_inputs


@pytest.fixture
def pooled(monkeypatch):
    monkeypatch.setattr(parallel, "MIN_POOL_BYTES", 0)
    calls = []
    real = parallel.map_in_order

    def spy(fn, items, jobs, **kw):
        calls.append(jobs)
        return real(fn, items, jobs, **kw)

    monkeypatch.setattr(parallel, "map_in_order", spy)
    return calls


@pytest.fixture(scope="module")
def mt_folder(tmp_path_factory):
    """Eight MT Manager exports without an update rate (one warning per file)."""
    folder = tmp_path_factory.mktemp("mt")
    H.write_mtmanager_set(folder / "take", H.gesture_angles(400, still=30, seed=5), seed=5, rate=None)
    return folder


def _run(paths, **kw):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = ingest(paths, skeleton=H.mapping_toml(paths[0].parent / "lab.toml"), **kw)
    return result, [str(w.message) for w in caught]


def test_pool_gives_the_serial_demonstration_and_warnings(mt_folder, pooled):
    serial, said = _run([mt_folder / "take"], jobs=1)
    pool, said_pool = _run([mt_folder / "take"], jobs=2)
    assert pooled == [1, 2]
    assert len([w for w in said if "no update rate" in w]) == 8  # one per file, naming it
    assert said_pool == said
    a, b = serial.demonstration, pool.demonstration
    np.testing.assert_array_equal(a.angles, b.angles)
    np.testing.assert_array_equal(a.time, b.time)
    assert a.metadata == b.metadata and a.joint_names == b.joint_names


def test_pool_raises_the_first_error_in_input_order(mt_folder, tmp_path, pooled):
    files = sorted((mt_folder / "take").glob("*.txt"))
    bad = tmp_path / "bad"
    bad.mkdir()
    for k, f in enumerate(files):
        text = f.read_text()
        if k == 2:  # the Quat_q0 cell of the last row
            lines = text.splitlines()
            cells = lines[-1].split("\t")
            lines[-1] = "\t".join([*cells[:3], "nine", *cells[4:]])
            text = "\n".join(lines) + "\n"
        if k == 5:
            text = text.replace("PacketCounter", "Nothing")
        (bad / f.name).write_text(text)
    outcomes = []
    for jobs in (1, 2):
        with warnings.catch_warnings(record=True) as caught, pytest.raises(InputError) as info:
            warnings.simplefilter("always")
            read_inputs([(p, "xsens") for p in sorted(bad.iterdir())], jobs=jobs)
        outcomes.append((str(info.value), [str(w.message) for w in caught]))
    assert pooled == [1, 2]
    assert outcomes[0] == outcomes[1]
    message, said = outcomes[0]
    assert files[2].name in message and "'nine' is not a number" in message
    assert len(said) == 2 and files[0].name in said[0] and files[1].name in said[1]  # files 1-2 only


_POOLED_CLI = ("import sys; import gesturecli.ingest.parallel as p; p.MIN_POOL_BYTES = 0; "
               "from gesturecli.cli import main; sys.argv[0] = 'gesturecli'; main()")


def test_cli_jobs_output_is_byte_identical(tmp_path):
    """Real processes (pool forced on these small files): same output bytes, messages and exit code."""
    import subprocess
    import sys

    H.write_mtmanager_set(tmp_path / "take", H.gesture_angles(300, still=30, seed=6), seed=6, rate=None)
    skel = H.mapping_toml(tmp_path / "lab.toml")
    bad = tmp_path / "take" / "zz-broken.txt"
    runs = []
    for jobs in ("1", "2", "1", "2"):
        out = tmp_path / f"demo-{jobs}.csv"
        if len(runs) == 2:  # then with an unreadable last file: the same error and exit code
            bad.write_text("// DeviceId: 00B4FFFF\nPacketCounter\tQuat_q0\tQuat_q1\tQuat_q2\tQuat_q3\n1\tx\t0\t0\t0\n")
        proc = subprocess.run([sys.executable, "-c", _POOLED_CLI, "ingest", str(tmp_path / "take"), "--skeleton",
                               str(skel), "-o", str(out), "--jobs", jobs], capture_output=True, text=True,
                              timeout=300)
        runs.append((proc.returncode, out.read_bytes() if out.exists() else None,
                     proc.stderr.replace(str(out), "OUT"), proc.stdout))
        out.unlink(missing_ok=True)
    assert runs[0][0] == 0 and runs[0] == runs[1], runs[0][2]
    assert runs[0][2].count("warning: ") == 8
    assert runs[2][0] == 3 and runs[2][1] is None and runs[2] == runs[3]
    assert "zz-broken.txt, line 3" in runs[2][2] and runs[2][2].count("warning: ") == 8


def test_small_inputs_are_read_in_this_process(mt_folder, monkeypatch):
    """Below MIN_POOL_BYTES (a few small exports) no pool is started whatever --jobs says."""
    calls = []
    real = parallel.map_in_order
    monkeypatch.setattr(parallel, "map_in_order", lambda fn, items, jobs, **kw: calls.append(jobs)
                        or real(fn, items, jobs, **kw))
    assert parallel.input_bytes([mt_folder / "take"]) < parallel.MIN_POOL_BYTES
    _run([mt_folder / "take"], jobs=4)
    assert calls == [1]
