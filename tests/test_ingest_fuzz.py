"""Fuzzing the readers: random bytes, truncated files, corrupted bytes, shuffled columns, NaNs.

Each mutated file either ingests or is refused with a gesturecli error: exit code 3 (input) or 4
(data) and a one-line message that names the file, never another exception. What an accepted
file gives is checked against the unmutated file, which ingests to the angles it was made from
(the controls):

* a truncated file gives the clean file's first rows; its last row may be cut short, and then a
  warning says the file may be truncated;
* a harmless mutation (bytes changed in a comment line or in a bag's header padding, trailing
  whitespace, CRLF line ends, an XML comment) gives exactly the clean result;
* a corrupted file gives the same joints, all finite, or is refused.
"""

from __future__ import annotations

import functools
import os
import struct
import tempfile
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import ingest_helpers as H
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gesturecli.errors import EXIT_DATA, EXIT_INPUT, GestureError
from gesturecli.ingest import xsens, xsensdot
from gesturecli.ingest.pipeline import ingest
from gesturecli.ingest.streams import clean_orientation_stream

from conftest import assert_clean_error, run_cli

#: FUZZ_EXAMPLES=400 for a longer run.
FUZZ = settings(max_examples=int(os.environ.get("FUZZ_EXAMPLES", 25)), deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture])

N_FRAMES = 60
#: The joint angles the sample recordings are made from, shape (60, 16).
THETA = H.gesture_angles(N_FRAMES, still=12, seed=3)


@functools.lru_cache(maxsize=1)
def _samples() -> dict[str, bytes]:
    """Valid recordings of the 8 segments, as bytes, one per format."""
    with tempfile.TemporaryDirectory() as folder:
        d = Path(folder)
        sensors = H.sensor_recording(THETA)
        t = np.arange(N_FRAMES) / 100.0
        out = {
            "rec.csv": H.write_orientation_csv(d / "rec.csv", t, sensors).read_bytes(),
            "take.mvnx": H.write_mvnx_recording(d / "take.mvnx", THETA).read_bytes(),
            "rec.bag": H.write_segment_bag(d / "rec.bag", THETA, ros2=False).read_bytes(),
            "one.txt": H.write_mtmanager(d / "one.txt", sensors["torso"], 100 + np.arange(N_FRAMES),
                                         fmt="%.6f").read_bytes(),
            "motive.csv": H.motive_export(d / "motive.csv", t, sensors, fmt="{:.17g}").read_bytes(),
            "dot.csv": H.padded_dot_export(d / "dot.csv", sensors["torso"], rate=100, status=False).read_bytes(),
        }
        H.write_segment_bag(d / "mc", THETA, storage="mcap")
        out["rec.mcap"] = (d / "mc" / "mc.mcap").read_bytes()
    return out


@pytest.fixture
def samples():
    """The sample recordings (not a hypothesis argument, so failures print short)."""
    return _samples()


@dataclass
class Outcome:
    """What ingesting a file gave: a result (Demonstration, or a stream for ``.txt``) or an error."""

    result: object | None
    error: GestureError | None
    warnings: list[str] = field(default_factory=list)

    @property
    def values(self) -> np.ndarray:
        """The demonstration's angles (T, 16), or the stream's quaternions (T, 4)."""
        return self.result.quat if hasattr(self.result, "quat") else self.result.angles

    def warned(self, word: str) -> bool:
        return any(word in w for w in self.warnings)


def run_ingest(name: str, data: bytes) -> Outcome:
    """Ingest ``data`` saved as ``name`` (MT Manager ``.txt``: the reader alone, native rate; ``dot.csv``,
    a Movella DOT app export padded with commas and ending without a line end: the reader and the
    stream's cleaning)."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / name
        path.write_bytes(data)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                if name.endswith(".txt"):
                    result = xsens.read_mtmanager(path)
                elif name == "dot.csv":  # one DOT sensor: the reader and the cleaning (times, NaN rows)
                    result = clean_orientation_stream(xsensdot.read_xsensdot(path))
                else:
                    result = ingest([path], steps=0).demonstration
            except GestureError as exc:
                return Outcome(None, exc, [str(w.message) for w in caught])
        return Outcome(result, None, [str(w.message) for w in caught])


@functools.cache
def clean(name: str) -> Outcome:
    """The unmutated sample's outcome."""
    return run_ingest(name, _samples()[name])


def assert_refused(out: Outcome, name: str, codes=(EXIT_INPUT, EXIT_DATA)) -> None:
    """A gesturecli error with a documented exit code and a one-line message naming the file."""
    assert out.error is not None, f"{name}: accepted, expected a refusal"
    msg = str(out.error)
    assert out.error.exit_code in codes, (out.error.exit_code, msg)
    assert msg.strip() and "\n" not in msg, repr(msg)
    assert name in msg, f"the message does not name the file: {msg}"


def assert_same_result(out: Outcome, ref: Outcome) -> None:
    assert out.error is None, f"refused: {out.error}"
    np.testing.assert_array_equal(out.result.time, ref.result.time)
    np.testing.assert_array_equal(out.values, ref.values)
    if hasattr(ref.result, "joint_names"):
        assert out.result.joint_names == ref.result.joint_names


NAMES = ["rec.csv", "take.mvnx", "rec.bag", "one.txt", "rec.mcap", "motive.csv", "dot.csv"]
#: Samples read as one sensor's stream (not a demonstration).
STREAM_NAMES = ("one.txt", "dot.csv")
TEXT_NAMES = ["rec.csv", "one.txt", "take.mvnx"]


# ----------------------------------------------------------------------------- controls


@pytest.mark.parametrize("name", [n for n in NAMES if n not in STREAM_NAMES])
def test_clean_samples_ingest_to_their_angles(name):
    """The unmutated recordings ingest to the 16 joint angles they were made from."""
    out = clean(name)
    assert out.error is None, out.error
    assert out.result.angles.shape == (N_FRAMES, 16)
    np.testing.assert_allclose(out.result.angles, THETA, atol=1e-9)
    assert np.all(np.diff(out.result.time) > 0)


def test_clean_mtmanager_sample_reads_its_quaternions():
    out = clean("one.txt")
    assert out.error is None, out.error
    q = H.sensor_recording(THETA)["torso"].as_quat()  # scalar last, as the stream holds them
    assert out.values.shape == (N_FRAMES, 4)
    np.testing.assert_allclose(np.abs(np.sum(out.values * q, axis=1)), 1.0, atol=1e-5)  # written to 6 decimals
    # PacketCounter 100, 101, ... at the stated 100 Hz
    np.testing.assert_allclose(out.result.time, (100 + np.arange(N_FRAMES)) / 100.0, atol=1e-12)


# ----------------------------------------------------------------------------- refused files


@FUZZ
@given(name=st.sampled_from(NAMES + ["x.dat", "folder.db3"]), data=st.binary(max_size=3000))
def test_random_bytes(name, data):
    """Random bytes are refused, naming the file; unknown formats with exit code 3."""
    codes = (EXIT_INPUT,) if name in ("x.dat", "folder.db3") else (EXIT_INPUT, EXIT_DATA)
    assert_refused(run_ingest(name, data), name, codes)


@pytest.mark.parametrize(("name", "share"), [(n, 0.0) for n in NAMES]
                         + [(n, 0.5) for n in ("take.mvnx", "rec.bag", "rec.mcap")])
def test_empty_and_half_files_are_refused_by_the_cli(tmp_path, samples, name, share):
    """Through the command line: exit code 3 (a truncated or corrupt file), one line naming the file, no output."""
    data = samples[name]
    path = tmp_path / name
    path.write_bytes(data[: int(len(data) * share)])
    assert_refused(run_ingest(name, path.read_bytes()), name, codes=(EXIT_INPUT,))
    proc = run_cli("ingest", path, "-o", tmp_path / "out.h5")
    assert_clean_error(proc, EXIT_INPUT)
    assert str(path) in proc.stderr.splitlines()[-1]
    assert not (tmp_path / "out.h5").exists()


# ----------------------------------------------------------------------------- truncated files


@FUZZ
@given(name=st.sampled_from(NAMES), frac=st.floats(0.0, 1.0))
def test_truncated_files(name, frac):
    """A cut file is refused, or gives the clean file's first rows (the last one, if cut, with a warning)."""
    data = _samples()[name]
    out = run_ingest(name, data[: int(len(data) * frac)])
    if out.error is not None:
        assert_refused(out, name)
        return
    ref = clean(name)
    n = out.values.shape[0]
    assert 1 <= n <= N_FRAMES
    np.testing.assert_allclose(out.result.time, ref.result.time[:n], rtol=0, atol=1e-12)
    np.testing.assert_allclose(out.values[:-1], ref.values[: n - 1], rtol=0, atol=1e-9)
    if not out.warned("truncated"):
        np.testing.assert_allclose(out.values[-1], ref.values[n - 1], rtol=0, atol=1e-9)


def test_whole_file_is_the_clean_file(samples):
    """frac = 1 of the test above: no truncation, no warning, the clean result."""
    for name in NAMES:
        out = run_ingest(name, samples[name])
        assert_same_result(out, clean(name))
        assert not out.warned("truncated"), out.warnings


def test_last_value_cut_short_is_warned(samples):
    """A file cut inside its last number reads a shorter number: the warning says so."""
    data = samples["one.txt"].rstrip(b"\n")
    out = run_ingest("one.txt", data[:-3])  # 0.123456 -> 0.123
    assert out.error is None
    last_line = data.count(b"\n") + 1
    assert out.warned("truncated") and out.warned(f"line {last_line}:"), out.warnings
    np.testing.assert_array_equal(out.values[:-1], clean("one.txt").values[:-1])


# ----------------------------------------------------------------------------- corrupted bytes


@FUZZ
@given(name=st.sampled_from(NAMES), seed=st.integers(0, 2**32 - 1), flips=st.integers(1, 20))
def test_corrupted_bytes(name, seed, flips):
    """Random bytes changed anywhere: refused, naming the file, or the same joints, all finite."""
    data = bytearray(_samples()[name])
    rng = np.random.default_rng(seed)
    for pos in rng.integers(0, len(data), flips):
        data[pos] = int(rng.integers(0, 256))
    out = run_ingest(name, bytes(data))
    if out.error is not None:
        assert_refused(out, name)
        return
    ref = clean(name)
    assert out.values.shape[1] == ref.values.shape[1] and out.values.shape[0] >= 2
    assert np.all(np.isfinite(out.values)) and np.all(np.diff(out.result.time) > 0)
    if hasattr(ref.result, "joint_names"):
        assert out.result.joint_names == ref.result.joint_names


# ----------------------------------------------------------------------------- harmless mutations

#: Bytes a mutation of a comment may write: anything but line ends and NUL (a NUL byte marks a
#: binary file).
COMMENT_BYTES = st.integers(1, 255).filter(lambda b: b not in (0x0A, 0x0D))


def _mutate(data: bytes, start: int, stop: int, positions, values) -> bytes:
    out = bytearray(data)
    for p, v in zip(positions, values):
        out[start + p % (stop - start)] = v
    return bytes(out)


@FUZZ
@given(positions=st.lists(st.integers(0, 10**6), min_size=1, max_size=20),
       values=st.lists(COMMENT_BYTES, min_size=20, max_size=20))
def test_bytes_changed_in_mtmanager_comments_are_harmless(positions, values):
    """The free-text header lines (``// General information:``...) are not data."""
    data = _samples()["one.txt"]
    lines = data.split(b"\n")
    assert lines[0].startswith(b"// General") and lines[2].startswith(b"// Device information")
    free, start = [], 0
    for line in lines[:3]:  # free text after each line's "//"
        free += range(start + 2, start + len(line))
        start += len(line) + 1
    mutated = bytearray(data)
    for p, v in zip(positions, values):
        mutated[free[p % len(free)]] = v
    assert_same_result(run_ingest("one.txt", bytes(mutated)), clean("one.txt"))


@FUZZ
@given(positions=st.lists(st.integers(0, 10**6), min_size=1, max_size=20),
       values=st.lists(COMMENT_BYTES.filter(lambda b: b != ord(":")), min_size=20, max_size=20))
def test_bytes_changed_in_a_csv_comment_are_harmless(positions, values):
    """A ``#`` line without ``key:`` is a comment, whatever it says."""
    comment = b"# recorded in the lab, trial 3, subject 12, default skeleton\n"
    data = comment + _samples()["rec.csv"]
    out = run_ingest("rec.csv", _mutate(data, 1, len(comment) - 1, positions, values))
    assert_same_result(out, clean("rec.csv"))


@FUZZ
@given(text=st.text(st.characters(exclude_categories=("Cs", "Cc", "Cn")), max_size=200).filter(
    lambda s: "--" not in s and not s.endswith("-")))
def test_an_xml_comment_in_mvnx_is_harmless(text):
    data = _samples()["take.mvnx"]
    cut = data.index(b"\n") + 1  # after the XML declaration
    mutated = data[:cut] + f"<!--{text}-->\n".encode() + data[cut:]
    assert_same_result(run_ingest("take.mvnx", mutated), clean("take.mvnx"))


def _bag_header_padding(bag: bytes) -> tuple[int, int]:
    """Start and end of the padding of a ROS 1 bag's header record (bytes the format ignores)."""
    start = len(b"#ROSBAG V2.0\n")
    header_len = struct.unpack_from("<I", bag, start)[0]
    data_pos = start + 4 + header_len
    data_len = struct.unpack_from("<I", bag, data_pos)[0]
    return data_pos + 4, data_pos + 4 + data_len


@FUZZ
@given(positions=st.lists(st.integers(0, 10**6), min_size=1, max_size=20),
       values=st.lists(st.integers(0, 255), min_size=20, max_size=20))
def test_bytes_changed_in_a_bag_header_padding_are_harmless(positions, values):
    data = _samples()["rec.bag"]
    start, stop = _bag_header_padding(data)
    assert stop - start > 1000 and set(data[start:stop]) == {ord(" ")}
    assert_same_result(run_ingest("rec.bag", _mutate(data, start, stop, positions, values)), clean("rec.bag"))


def test_mcap_library_name_is_harmless(samples):
    """The MCAP header's library string (``rosbags-x.y.z``) is informative only."""
    data = samples["rec.mcap"]
    at = data.index(b"rosbags-")
    mutated = data[:at] + b"ROSBAGS~" + data[at + 8:]
    assert_same_result(run_ingest("rec.mcap", mutated), clean("rec.mcap"))


@pytest.mark.parametrize("name", ["rec.csv", "one.txt", "take.mvnx"])
@pytest.mark.parametrize("how", ["trailing spaces", "CRLF", "blank lines at the end"])
def test_whitespace_is_harmless(samples, name, how):
    lines = samples[name].split(b"\n")[:-1]
    if how == "trailing spaces":
        lines = [ln + b"  " for ln in lines]
    joined = b"\r\n".join(lines) + b"\r\n" if how == "CRLF" else b"\n".join(lines) + b"\n"
    if how == "blank lines at the end":
        joined += b"\n\n"
    out = run_ingest(name, joined)
    assert_same_result(out, clean(name))
    assert not out.warned("truncated")


# ----------------------------------------------------------------------------- columns and NaNs


@FUZZ
@given(perm=st.permutations(list(range(7))))
def test_shuffled_columns_give_the_same_orientations(perm):
    samples = _samples()
    lines = samples["one.txt"].decode().splitlines()
    head = [ln for ln in lines if ln.startswith("//")]
    rows = [ln.split("\t") for ln in lines if not ln.startswith("//")]
    shuffled = ["\t".join(r[i] for i in perm) for r in rows]
    result = run_ingest("one.txt", ("\n".join(head + shuffled) + "\n").encode())
    assert_same_result(result, clean("one.txt"))


@FUZZ
@given(name=st.sampled_from(["rec.csv", "one.txt"]), seed=st.integers(0, 2**32 - 1),
       share=st.floats(0.0, 0.5))
def test_random_nans(name, seed, share):
    """NaN cells are refused (naming the file) or bridged: finite, same shape as the clean result."""
    lines = _samples()[name].decode().splitlines()
    sep = "," if name.endswith(".csv") else "\t"
    rng = np.random.default_rng(seed)
    out = []
    blanked = 0
    for ln in lines:
        if ln.startswith("//") or ln.startswith("time") or ln.startswith("PacketCounter"):
            out.append(ln)
            continue
        cells = ln.split(sep)
        for k in range(1, len(cells)):
            if rng.random() < share:
                cells[k] = rng.choice(["NaN", "", "nan"])
                blanked += 1
        out.append(sep.join(cells))
    result = run_ingest(name, ("\n".join(out) + "\n").encode())
    if result.error is not None:
        assert_refused(result, name)
        return
    if blanked == 0:
        assert_same_result(result, clean(name))
    assert 2 <= result.values.shape[0] <= N_FRAMES
    assert result.values.shape[1] == clean(name).values.shape[1]
    if name.endswith(".csv"):  # a demonstration: gaps bridged or refused
        assert np.all(np.isfinite(result.values))


def test_nan_rows_of_one_sensor_are_bridged(samples):
    """A few NaN orientations of one segment become a short gap, bridged, close to the truth."""
    lines = samples["rec.csv"].decode().splitlines()
    for k in (30, 31, 32):
        cells = lines[k].split(",")
        cells[5:9] = ["NaN"] * 4  # the second segment's quaternion
        lines[k] = ",".join(cells)
    result = run_ingest("rec.csv", ("\n".join(lines) + "\n").encode())
    reference = clean("rec.csv")
    assert result.error is None and result.result.metadata["gaps_bridged"] == 1
    assert np.max(np.abs(result.values - reference.values)) < 0.05


def test_clean_dot_sample_reads_its_quaternions():
    out = clean("dot.csv")
    assert out.error is None and out.warnings == [], (out.error, out.warnings)
    q = H.sensor_recording(THETA)["torso"].as_quat()
    np.testing.assert_allclose(np.abs(np.sum(out.values * q, axis=1)), 1.0, atol=1e-5)  # 6 decimals
    np.testing.assert_allclose(np.diff(out.result.time), 0.01, atol=1e-9)
