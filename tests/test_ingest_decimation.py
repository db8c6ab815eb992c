"""Bounded decimation of long bag streams (DecimatingAccumulator and its use by ingest)."""

from __future__ import annotations

import gc
import tracemalloc
import warnings
from dataclasses import replace

import ingest_helpers as H
import numpy as np
import pytest
from helpers import jittered_recording
from scipy.spatial.transform import Rotation

from gesturecli.errors import DataError
from gesturecli.ingest import joint_angles as kin
from gesturecli.ingest.inputs import _join_split_recordings
from gesturecli.ingest.pipeline import ingest
from gesturecli.ingest.streams import DecimatingAccumulator, OrientationStream, clean_orientation_stream


def _stream(time, quat, place=None, info=None):
    return OrientationStream(name="s", time=time, quat=quat, source="f.bag", place=place,
                             place_label="message of s", info=info or {})


def _accumulate(ns, quat, capacity, origin=None):
    acc = DecimatingAccumulator(capacity)
    for t, q in zip(ns.tolist(), quat.tolist()):
        acc.append(t, q)
    time, q, place, native = acc.arrays(int(ns[0] if origin is None else origin))
    return acc, _stream(time, q, place, None if native is None else {"native": native})


def _cleaned(stream):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = clean_orientation_stream(stream)
    return out, [str(w.message) for w in caught]


_recording = jittered_recording  # n samples at 100 Hz in ns, with gaps, NaN and zero rows, a repeated stamp


def test_short_stream_is_kept_as_given():
    ns, quat = _recording(500)
    acc, s = _accumulate(ns, quat, capacity=500)
    assert s.info == {} and s.place is None
    np.testing.assert_array_equal(s.time, (ns - ns[0]) / 1e9)
    np.testing.assert_array_equal(s.quat, quat)


def test_long_stream_is_bounded_evenly_spaced_and_keeps_native_facts():
    n, cap = 20000, 400
    ns, quat = _recording(n)
    acc, dec = _accumulate(ns, quat, cap)
    full = _stream((ns - ns[0]) / 1e9, quat)
    assert len(acc) == n and len(dec) <= cap + 1
    assert len(dec) > cap // 2
    # the head (100 samples) is the full-rate stream; then evenly spaced by sample number; the last one kept
    clean_full, warn_full = _cleaned(full)
    clean_dec, warn_dec = _cleaned(dec)
    head = acc.head
    np.testing.assert_array_equal(clean_dec.time[:head], clean_full.time[:head])
    np.testing.assert_array_equal(clean_dec.quat[:head], clean_full.quat[:head])
    strides = np.diff(np.searchsorted(clean_full.time, clean_dec.time[head:-1]))
    assert strides.size > 100 and np.all(strides == strides[0]) and strides[0] > 1
    assert clean_dec.time[-1] == clean_full.time[-1]
    # same warnings (counts and first places of the whole stream), same clock and gaps
    assert warn_dec == warn_full and len(warn_full) == 2
    assert dec.info["native"].step == pytest.approx(kin.nominal_step(clean_full.time), rel=1e-4)
    gaps_full = kin.find_gaps(clean_full, 0.0, 1e9)
    gaps_dec = kin.find_gaps(clean_dec, 0.0, 1e9)
    assert gaps_dec == gaps_full  # the dropped NaN, zero and repeated rows, and the 0.2 s gap
    assert [round(g.duration, 2) for g in gaps_full] == [0.06, 0.02, 0.02, 0.21, 0.02]


def test_time_going_backwards_is_refused_with_the_same_message():
    ns, quat = _recording(5000, seed=2)
    ns[4000] = ns[3990]
    messages = []
    for s in (_stream((ns - ns[0]) / 1e9, quat), _accumulate(ns, quat, 200)[1]):
        with pytest.raises(DataError, match="time goes backwards") as err, warnings.catch_warnings():
            warnings.simplefilter("ignore")
            clean_orientation_stream(s)
        messages.append(str(err.value))
    assert messages[0] == messages[1] and "message of s 4001" in messages[0]


def test_split_decimated_streams_keep_their_parts_facts():
    """A stream split over two files (split bags): counts are summed, time going backwards is caught."""
    ns, quat = _recording(3000, seed=3)
    first = replace(_accumulate(ns[:1500], quat[:1500], 200)[1], source="a.bag")
    ns2 = ns[1500:].copy()
    ns2[1000] = ns2[990]
    second = replace(_accumulate(ns2, quat[1500:], 200, origin=ns[0])[1], source="b.bag")
    (joined,) = _join_split_recordings([first, second])
    native = joined.info["native"]
    assert native.invalid[0] == 2 and native.repeated[0] == 1
    join = float(second.time[0] - first.time[-1])  # the 0.21 s gap falls between the files
    expected = ([g.duration for g in kin.find_gaps(first, 0.0, 1e9)] + [pytest.approx(join)]
                + [g.duration for g in kin.find_gaps(second, 0.0, 1e9)])
    assert len(expected) >= 4 and join == pytest.approx(0.21, abs=1e-3)
    assert [g.duration for g in kin.find_gaps(joined, 0.0, 1e9)] == expected
    with pytest.raises(DataError, match="time goes backwards at message of s 1001"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        clean_orientation_stream(joined)


@pytest.fixture(scope="module")
def long_bag(tmp_path_factory):
    """An 8-topic bag of 40 s at 100 Hz with an 80 ms gap in one topic."""
    theta = H.gesture_angles(4000, still=200, seed=7)
    sensors = H.sensor_recording(theta, seed=7)
    t = np.arange(4000) / 100.0
    keep = np.ones(4000, dtype=bool)
    keep[2500:2507] = False
    streams = {f"/imu/{seg}": (t[keep], r.as_quat()[keep]) if seg == "head" else (t, r.as_quat())
               for seg, r in sensors.items()}
    return H.write_imu_bag(tmp_path_factory.mktemp("long") / "bag", streams), theta


def test_decimated_ingest_equals_the_full_one(long_bag):
    bag, theta = long_bag
    with pytest.warns(UserWarning, match=r"bridged 1 gap\(s\).*0.08 s in /imu/head .*message of /imu/head 2500"):
        full = ingest([bag], steps=100)
    with pytest.warns(UserWarning, match=r"bridged 1 gap\(s\).*0.08 s in /imu/head .*message of /imu/head 2500"):
        dec = ingest([bag], steps=100, capacity=300)
    assert full.demonstration.metadata["sample_rate_hz"] == pytest.approx(100.0)
    assert dec.demonstration.metadata["sample_rate_hz"] < 10.0  # decimated: a 40 s stream in 300 rows
    assert [g.duration for g in dec.gaps] == pytest.approx([g.duration for g in full.gaps])
    np.testing.assert_allclose(dec.demonstration.time, full.demonstration.time, atol=0.1)
    err = np.max(np.abs(dec.demonstration.angles - full.demonstration.angles))
    assert err < 1e-2, err  # 0.6 deg; samples 0.32 s apart (stride 32) are interpolated
    assert np.max(np.abs(full.demonstration.angles - theta[np.linspace(0, 3999, 100).round().astype(int)])) < 0.05
    refused = []
    for capacity in (None, 300):
        with pytest.raises(DataError, match="no data for 0.08 s") as info:
            ingest([bag], steps=100, capacity=capacity, max_gap=0.05)
        refused.append(str(info.value))
    assert refused[0] == refused[1]


def test_decimated_ingest_memory_does_not_grow(long_bag, tmp_path):
    """With a small capacity, a 4 times longer bag needs no more memory (tracemalloc peak).

    Each run starts from a collected heap (``gc.collect``), so that garbage the tests before left
    is not collected inside one run and not another, and the short bag's figure is the larger of
    two warm runs: in one shuffled run of the suite the warm short run peaked 0.14 MB below its
    usual figure, which the 0.12 MB this test allows the long bag could not absorb.
    """
    bag, theta = long_bag
    short = H.write_segment_bag(tmp_path / "short", theta[:1000])
    peaks = []
    for path in (short, short, short, bag):  # the first run warms one-time caches (imports, typestores)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            gc.collect()
            tracemalloc.start()
            ingest([path], steps=100, capacity=300, heading="world")
            peaks.append(tracemalloc.get_traced_memory()[1])
            tracemalloc.stop()
    per_message = (peaks[3] - max(peaks[1:3])) / ((4000 - 1000) * 8)
    assert per_message < 5, (peaks, per_message)  # undecimated: about 75 bytes per message


def test_split_bags_decimated_on_one_clock(tmp_path):
    """Two consecutive bags (different time origins), decimated: same angles as undecimated."""
    theta = H.gesture_angles(1200, still=100, seed=11)
    sensors = H.sensor_recording(theta, seed=11)
    t = np.arange(1200) / 100.0
    keep = np.ones(1200, dtype=bool)
    keep[900:906] = False  # a 70 ms gap in the second file
    for name, part, t0 in (("a.bag", slice(0, 600), 1_700_000_000.0), ("b.bag", slice(600, 1200), 1_700_000_006.0)):
        part = np.flatnonzero(keep[part]) + part.start
        H.write_imu_bag(tmp_path / name, {f"/imu/{s}": (t[part] - t[part][0], r[part].as_quat())
                                          for s, r in sensors.items()}, ros2=False, t0=t0)
    bags = [tmp_path / "a.bag", tmp_path / "b.bag"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        full = ingest(bags, steps=100)
        dec = ingest(bags, steps=100, capacity=100)
    assert len(full.gaps) == 8  # every topic, at 8.99 s
    assert [x for g in dec.gaps for x in (g.start, g.duration)] == pytest.approx(
        [x for g in full.gaps for x in (g.start, g.duration)], abs=1e-9)
    assert full.gaps[0].start == pytest.approx(8.99)
    assert dec.demonstration.metadata["sample_rate_hz"] < 50.0
    err = np.max(np.abs(dec.demonstration.angles - full.demonstration.angles))
    assert 0 < err < 1e-2, err


def _messy_stream(rng, n: int):
    """Times (ns) with jitter, gaps, repeats and a step back; quaternions with NaN and zero rows."""
    steps = rng.choice([10_000_000, 10_000_000, 9_000_000, 11_000_000, 50_000_000, 0], size=n,
                       p=[0.5, 0.2, 0.1, 0.1, 0.05, 0.05])
    ns = 1_700_000_000 * 10**9 + np.cumsum(steps).astype(np.int64)
    if n > 10:
        ns[rng.integers(5, n)] -= 30_000_000  # one sample going backwards
    quat = Rotation.random(n, random_state=int(rng.integers(1 << 30))).as_quat()
    quat[rng.random(n) < 0.03] = np.nan
    quat[rng.random(n) < 0.03] = 0.0
    return ns, quat


@pytest.mark.parametrize("seed", range(12))
def test_vectorised_accumulator_equals_the_per_sample_one(seed):
    """extend() in blocks of random sizes gives what appending one sample at a time gave, exactly."""
    from decimation_reference import ReferenceAccumulator

    rng = np.random.default_rng(seed)
    n = int(rng.integers(50, 3000))
    capacity, head = int(rng.integers(64, 400)), [None, 0, 10][seed % 3]
    ns, quat = _messy_stream(rng, n)
    ref, new, one = (cls(capacity, head=head) for cls in (ReferenceAccumulator, DecimatingAccumulator,
                                                             DecimatingAccumulator))
    for k in range(n):
        ref.append(int(ns[k]), quat[k])
        one.append(int(ns[k]), quat[k])
    cuts = np.unique(np.r_[0, rng.integers(0, n, 6), n])
    for a, b in zip(cuts[:-1], cuts[1:]):
        new.extend(ns[a:b], quat[a:b])
    want = ref.arrays(int(ns[0]))
    assert len(new) == len(one) == len(ref) == n
    for got in (new.arrays(int(ns[0])), one.arrays(int(ns[0]))):
        for x, y in zip(got[:3], want[:3]):
            np.testing.assert_array_equal(x, y)
        if want[3] is None:
            assert got[3] is None
            continue
        for name in ("step", "invalid", "repeated", "backwards", "samples"):
            assert getattr(got[3], name) == getattr(want[3], name), name
        for name in ("gap_time", "gap_duration", "gap_place"):
            np.testing.assert_array_equal(getattr(got[3], name), getattr(want[3], name))


@pytest.mark.parametrize("fmt", ["xsens", "csv"])
def test_files_read_whole_are_bounded_like_bags(tmp_path, fmt):
    """MT Manager and CSV streams past the capacity are decimated once read: same warnings, gaps, angles."""
    theta = H.gesture_angles(3000, still=200, seed=9)
    if fmt == "xsens":
        paths = H.write_mtmanager_set(tmp_path / "mt", theta, seed=9)
        lines = paths[3].read_text().splitlines()
        for k in (900, 901, 1500):  # NaN quaternions (empty cells) in one file
            cells = lines[k].split("\t")
            lines[k] = "\t".join(cells[:3] + [""] * 4)
        del lines[2000:2012]  # 12 dropped packets: a 0.13 s gap
        paths[3].write_text("\n".join(lines) + "\n")
        inputs, skel = [tmp_path / "mt"], H.mapping_toml(tmp_path / "lab.toml")
    else:
        sensors = H.sensor_recording(theta, seed=9)
        inputs, skel = [H.write_orientation_csv(tmp_path / "o.csv", np.arange(3000) / 100.0, sensors)], None
    results, said = [], []
    for capacity in (None, 400):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            results.append(ingest(inputs, steps=100, capacity=capacity, skeleton=skel, heading="world"))
        said.append(sorted(str(w.message) for w in caught))
    full, dec = results
    assert said[0] == said[1]
    if fmt == "xsens":
        assert any("3 sample(s) with a NaN or zero-norm quaternion dropped (first at line" in w for w in said[0])
        assert len(full.gaps) == 3 and [g.duration for g in dec.gaps] == pytest.approx([g.duration for g in full.gaps])
    assert full.native_rate == pytest.approx(100.0) and dec.native_rate < 30.0  # decimated: a coarser clock
    np.testing.assert_allclose(dec.demonstration.time, full.demonstration.time, atol=0.1)
    assert np.max(np.abs(dec.demonstration.angles - full.demonstration.angles)) < 1e-2
    short = ingest(inputs, steps=100, capacity=5000, skeleton=skel, heading="world")  # fits: exactly the same
    np.testing.assert_array_equal(short.demonstration.angles, full.demonstration.angles)
