"""The readers' registry: the command line's ``--format`` choices, detection, reading and ``inspect``
all come from it (a reader registered here shows up in each), and a reader module is imported only
when its format is sniffed or read."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from gesturecli.errors import InputError
from gesturecli.ingest import registry
from gesturecli.ingest.inspect import inspect_file
from gesturecli.ingest.pipeline import detect_format, ingest

#: A joint log in a lab's own dialect: a marker line, then a joint CSV (degrees, 100 Hz).
FAKE_TEXT = "#FAKELAB v1\n# units: deg\ntime,l_elbow_flexion,r_elbow_flexion\n" + "".join(
    f"{i / 100:.2f},{10 + i},{40 - i / 2}\n" for i in range(30))

#: The plugin module a lab would write: its reader, registered before the ``csv`` readers (whose
#: sniffers would take the file: ``#`` lines are comments to them).
PLUGIN = '''
from gesturecli.ingest import registry


def sniff(probe):
    return probe.text is not None and probe.text.startswith("#FAKELAB")


def read(path, request):
    from gesturecli.ingest.csvfmt import read_joint_csv

    return read_joint_csv(path)


def describe(path):
    return {"columns": ["fake-columns-of", path.name]}


READER = registry.Reader("fakelab", "FakeLab log", sniff, read, describe)
registry.register(READER, before="csv")
'''


@pytest.fixture
def fakelab(tmp_path, monkeypatch):
    """The plugin imported in this process (its reader registered, removed after the test), and a file of its format."""
    (tmp_path / "fakelab_plugin.py").write_text(PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    sys.modules.pop("fakelab_plugin", None)
    import fakelab_plugin  # noqa: F401  (registers the reader)

    path = tmp_path / "take.fake"
    path.write_text(FAKE_TEXT)
    yield path
    registry.unregister("fakelab")
    sys.modules.pop("fakelab_plugin", None)


def _plugin_cli(tmp_path, *args) -> subprocess.CompletedProcess:
    """``gesturecli ARGS`` in a new process that imports the plugin before the command line."""
    code = "import sys, fakelab_plugin; from gesturecli.cli import main; main(sys.argv[1:])"
    return subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True, text=True,
                          env={**_env(), "PYTHONPATH": str(tmp_path)}, cwd=tmp_path)


def _env() -> dict:
    import os

    return {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}


def test_a_registered_reader_is_detected_read_and_inspected(fakelab):
    assert "fakelab" in registry.names()
    assert registry.names().index("fakelab") == registry.names().index("csv") - 1
    assert detect_format(fakelab) == "fakelab"
    report = inspect_file(fakelab)
    assert report["format"] == "fakelab"
    assert report["columns"] == ["fake-columns-of", "take.fake"]  # its describe
    assert [s["name"] for s in report["streams"]] == ["l_elbow_flexion", "r_elbow_flexion"]
    assert report["streams"][0]["samples"] == 30
    assert report["streams"][0]["rate_hz"] == pytest.approx(100.0, rel=1e-9)
    assert report["calibration"] == "none (encoder angles)"


def test_a_registered_reader_ingests_as_the_reader_it_delegates_to(fakelab):
    """The fake reader reads with the joint-CSV reader: the same angles as the file read as
    ``joint-csv``, which are the file's degrees in radians (hand-computed)."""
    mine = ingest([fakelab]).demonstration
    assert mine.metadata["reader"] == "fakelab"
    same = ingest([fakelab], fmt="joint-csv").demonstration
    np.testing.assert_array_equal(mine.angles, same.angles)
    np.testing.assert_array_equal(mine.time, same.time)
    col = list(mine.joint_names).index("l_elbow_flexion")
    np.testing.assert_allclose(mine.angles[[0, -1], col], np.radians([10, 39]), rtol=0, atol=1e-12)


def test_the_command_line_takes_its_choices_from_the_registry(tmp_path):
    """In a process where the plugin is imported first: ``--format`` lists it, detection picks it,
    ``inspect`` shows its description, and ``ingest --format fakelab`` is accepted."""
    (tmp_path / "fakelab_plugin.py").write_text(PLUGIN)
    path = tmp_path / "take.fake"
    path.write_text(FAKE_TEXT)
    helped = _plugin_cli(tmp_path, "ingest", "--help")
    assert helped.returncode == 0, helped.stderr
    choices = " ".join(helped.stdout.split())
    assert "fakelab" in choices and "<auto|rosbag|mvnx|bvh|xsensdot|motive|apdm|xsens|fakelab|csv|joint-csv>" \
        in choices.replace(" ", ""), helped.stdout
    shown = _plugin_cli(tmp_path, "inspect", path, "--json")
    assert shown.returncode == 0, shown.stderr
    (report,) = json.loads(shown.stdout)
    assert report["format"] == "fakelab" and report["columns"] == ["fake-columns-of", "take.fake"]
    made = _plugin_cli(tmp_path, "ingest", path, "-o", tmp_path / "d.csv", "--format", "fakelab", "--quiet")
    assert made.returncode == 0, made.stderr
    assert (tmp_path / "d.csv").exists()
    refused = subprocess.run([sys.executable, "-m", "gesturecli", "ingest", path, "-o", tmp_path / "e.csv",
                              "--format", "fakelab"], capture_output=True, text=True, env=_env())
    assert refused.returncode == 2 and "'fakelab' is not one of" in refused.stderr  # not registered there
    assert not (tmp_path / "e.csv").exists()


def test_the_command_line_choices_are_the_registry_names():
    from gesturecli.cli import IngestFormat

    assert tuple(m.value for m in IngestFormat) == ("auto", *registry.names())
    assert set(registry.names()) == {"rosbag", "mvnx", "bvh", "xsensdot", "motive", "apdm", "xsens", "csv",
                                     "joint-csv"}


def _modules_after(code: str) -> set[str]:
    """The ``gesturecli.ingest`` modules a new process has imported after running ``code``."""
    script = code + "\nimport sys; print(','.join(sorted(m for m in sys.modules if m.startswith('gesturecli.ingest'))))"
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True, env=_env())
    return set(out.stdout.strip().split(","))


def test_start_up_imports_no_reader():
    assert _modules_after("import gesturecli.cli") == {""}  # no command module (cli.common.LazyGroup)
    assert _modules_after("import gesturecli.cli.cmd_ingest") == {"gesturecli.ingest", "gesturecli.ingest.registry",
                                                                  "gesturecli.ingest.sniff"}


@pytest.mark.parametrize(("name", "text", "expected"), [
    ("t.bvh", "HIERARCHY\nROOT Hips\n", "bvh"),
    ("MT_0001.txt", "// General information:\nPacketCounter\tQuat_q0\tQuat_q1\tQuat_q2\tQuat_q3\n", "xsens"),
    ("dot.csv", "DeviceTag: 1\nPacketCounter,SampleTimeFine,Quat_W\n", "xsensdot"),
    ("apdm.csv", "Format=7\n", "apdm"),
    ("motive.csv", "Format Version,1.23,Take Name,t\n", "motive"),
])
def test_detection_imports_no_reader(tmp_path, name, text, expected):
    """Recognising a file takes the sniffers of ingest/sniff.py: no reader module is imported, even
    for a format whose sniffer is asked last among the text readers."""
    path = tmp_path / name
    path.write_text(text)
    imported = _modules_after(f"from pathlib import Path\nfrom gesturecli.ingest import registry\n"
                              f"assert registry.detect(Path({str(path)!r})) == {expected!r}")
    readers = {m.rsplit(".", 1)[1] for m in imported} & {"rosbag", "mvnx", "bvh", "xsens", "xsensdot", "apdm",
                                                            "motive", "csvfmt"}
    assert readers == set()
    assert "gesturecli.ingest.sniff" in imported


def test_register_refuses_a_clash_and_an_unknown_neighbour():
    reader = registry.get("csv")
    with pytest.raises(ValueError, match="already registered"):
        registry.register(reader)
    with pytest.raises(ValueError, match="already registered"):
        registry.register(registry.Reader("auto", "x", reader.sniff, reader.read, reader.describe))
    with pytest.raises(ValueError, match="no reader named 'nope'"):
        registry.register(registry.Reader("other", "x", reader.sniff, reader.read, reader.describe), before="nope")
    with pytest.raises(ValueError, match="looks_at"):
        registry.Reader("other", "x", reader.sniff, reader.read, reader.describe, looks_at="name")
    assert "other" not in registry.names()
    with pytest.raises(InputError, match="unknown format nope"):
        registry.get("nope")


def test_unknown_files_name_every_reader(tmp_path):
    path = tmp_path / "notes.txt"
    path.write_text("nothing a reader knows\n")
    with pytest.raises(InputError) as err:
        registry.detect(path)
    for reader in registry.readers():
        assert reader.summary in str(err.value)
    binary = tmp_path / "blob.dat"
    binary.write_bytes(b"\x00\x01HIERARCHY")
    assert registry.Probe(binary, binary.read_bytes()).text is None
    with pytest.raises(InputError, match="binary file of unknown format"):
        registry.detect(binary)


def test_a_csv_without_a_time_column_says_why(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("a,b\n1,2\n")
    with pytest.raises(InputError, match="no header line starting with a time column"):
        registry.detect(path)


def test_an_hdf5_file_given_to_ingest_is_named_as_already_ingested(tmp_path):
    """A demonstration or model (HDF5) given to ingest: said to be one, not 'binary file of unknown format'."""
    from dataclasses import replace

    from synthetic import synthetic_demonstration

    from gesturecli import storage

    demo = tmp_path / "d.h5"
    storage.write_demonstration(replace(synthetic_demonstration(1, seed=0, n_samples=50), gesture="g"), demo)
    with pytest.raises(InputError, match=r"d\.h5: an HDF5 file, not a recording: a gesturecli demonstration or "
                                         r"model is already ingested \(give it to fit, update, classify or info\)"):
        registry.detect(demo)


def _joint_log(path):
    """A joint log of 2 s at 100 Hz whose elbow moves 10 degrees a second."""
    t = np.arange(201) / 100.0
    path.write_text("# units: deg\ntime_ms,l_elbow_flexion\n"
                    + "\n".join(f"{1000 * ti:.3f},{10 * ti:.6f}" for ti in t) + "\n")
    return path


@pytest.mark.parametrize("given", [{"calibration_mode": "first-frames"}, {"calibration_frames": 20},
                                   {"calibration": ["rest.csv"]}])
def test_calibration_options_given_for_joint_logs_are_said_to_be_ignored(tmp_path, given):
    """--calibration / --calibration-frames re-zero orientation recordings; on a joint log they
    changed nothing, silently. Now a warning says so; the angles are those without them."""
    log = _joint_log(tmp_path / "take.csv")
    plain = ingest([log], steps=0)
    with pytest.warns(UserWarning, match=r"--calibration and --calibration-frames apply to orientation "
                                         r"recordings; the inputs are joint logs .*ignored"):
        calibrated = ingest([log], steps=0, **given)
    assert np.array_equal(plain.demonstration.angles, calibrated.demonstration.angles, equal_nan=True)
