"""Fuzzing the readers: random bytes, truncated files, shuffled columns, random NaNs.

Each case must end in a valid result or a clean gesturecli error (InputError,
DataError, ...), never another exception.
"""

from __future__ import annotations

import functools
import os
import tempfile
import warnings
from pathlib import Path

import ingest_helpers as H
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gesturecli.errors import GestureError
from gesturecli.ingest import xsens
from gesturecli.ingest.pipeline import ingest

#: FUZZ_EXAMPLES=400 for a longer run.
FUZZ = settings(max_examples=int(os.environ.get("FUZZ_EXAMPLES", 25)), deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture])


@functools.lru_cache(maxsize=1)
def _samples() -> dict[str, bytes]:
    """Valid recordings of the 8 segments, as bytes, one per format."""
    with tempfile.TemporaryDirectory() as folder:
        d = Path(folder)
        theta = H.gesture_angles(60, still=12, seed=3)
        sensors = H.sensor_recording(theta)
        t = np.arange(60) / 100.0
        out = {
            "rec.csv": H.write_orientation_csv(d / "rec.csv", t, sensors).read_bytes(),
            "take.mvnx": H.write_mvnx_recording(d / "take.mvnx", theta).read_bytes(),
            "rec.bag": H.write_segment_bag(d / "rec.bag", theta, ros2=False).read_bytes(),
            "one.txt": H.write_mtmanager(d / "one.txt", sensors["torso"], 100 + np.arange(60),
                                         fmt="%.6f").read_bytes(),
        }
        H.write_segment_bag(d / "mc", theta, storage="mcap")
        out["rec.mcap"] = (d / "mc" / "mc.mcap").read_bytes()
    return out


@pytest.fixture
def samples():
    """The sample recordings (not a hypothesis argument, so failures print short)."""
    return _samples()


def run_ingest(name: str, data: bytes):
    """Ingest ``data`` saved as ``name``: the result, or None after a clean gesturecli error."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / name
        path.write_bytes(data)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                if name.endswith(".txt"):
                    return xsens.read_mtmanager(path)
                return ingest([path], steps=0).demonstration
            except GestureError:
                return None


NAMES = ["rec.csv", "take.mvnx", "rec.bag", "one.txt", "rec.mcap"]


@FUZZ
@given(name=st.sampled_from(NAMES + ["x.dat", "folder.db3"]), data=st.binary(max_size=3000))
def test_random_bytes(name, data):
    run_ingest(name, data)


@FUZZ
@given(name=st.sampled_from(NAMES), frac=st.floats(0.0, 1.0))
def test_truncated_files(name, frac):
    data = _samples()[name]
    run_ingest(name, data[: int(len(data) * frac)])


@FUZZ
@given(name=st.sampled_from(NAMES), seed=st.integers(0, 2**32 - 1), flips=st.integers(1, 20))
def test_corrupted_bytes(name, seed, flips):
    data = bytearray(_samples()[name])
    rng = np.random.default_rng(seed)
    for pos in rng.integers(0, len(data), flips):
        data[pos] = int(rng.integers(0, 256))
    run_ingest(name, bytes(data))


@FUZZ
@given(perm=st.permutations(list(range(7))))
def test_shuffled_columns_give_the_same_orientations(perm):
    samples = _samples()
    lines = samples["one.txt"].decode().splitlines()
    head = [ln for ln in lines if ln.startswith("//")]
    rows = [ln.split("\t") for ln in lines if not ln.startswith("//")]
    shuffled = ["\t".join(r[i] for i in perm) for r in rows]
    result = run_ingest("one.txt", "\n".join(head + shuffled).encode())
    reference = run_ingest("one.txt", samples["one.txt"])
    assert result is not None
    np.testing.assert_array_equal(result.quat, reference.quat)
    np.testing.assert_array_equal(result.time, reference.time)


@FUZZ
@given(name=st.sampled_from(["rec.csv", "one.txt"]), seed=st.integers(0, 2**32 - 1),
       share=st.floats(0.0, 0.5))
def test_random_nans(name, seed, share):
    lines = _samples()[name].decode().splitlines()
    sep = "," if name.endswith(".csv") else "\t"
    rng = np.random.default_rng(seed)
    out = []
    for ln in lines:
        if ln.startswith("//") or ln.startswith("time") or ln.startswith("PacketCounter"):
            out.append(ln)
            continue
        cells = ln.split(sep)
        for k in range(1, len(cells)):
            if rng.random() < share:
                cells[k] = rng.choice(["NaN", "", "nan"])
        out.append(sep.join(cells))
    result = run_ingest(name, "\n".join(out).encode())
    if result is not None and name.endswith(".csv"):
        assert np.all(np.isfinite(result.angles))


def test_nan_rows_of_one_sensor_are_bridged(samples):
    """A few NaN orientations of one segment become a short gap, bridged, close to the truth."""
    lines = samples["rec.csv"].decode().splitlines()
    for k in (30, 31, 32):
        cells = lines[k].split(",")
        cells[5:9] = ["NaN"] * 4  # the second segment's quaternion
        lines[k] = ",".join(cells)
    result = run_ingest("rec.csv", "\n".join(lines).encode())
    reference = run_ingest("rec.csv", samples["rec.csv"])
    assert result is not None and result.metadata["gaps_bridged"] == 1
    assert np.max(np.abs(result.angles - reference.angles)) < 0.05
