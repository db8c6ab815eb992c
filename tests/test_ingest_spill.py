"""Long streams' quaternions in a temporary file while ingest works (gesturecli/ingest/spill.py; issue 30).

Spilling must change nothing but memory: the demonstration of a spilled ingest is the one of an
ingest held in memory, bit for bit, on synthetic sensor sets (retargeted to the robot, and the
skeleton's Cardan angles) and on real takes; letting go of a spilled array's pages gives its
memory back and its values stay. The peak memory itself is a benchmark figure
(docs/ingest.md, Memory), not a timed test.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from ingest_helpers import gesture_angles, mapping_toml, quiet_ingest, shared_takes, write_mtmanager_set

from gesturecli.ingest import spill
from gesturecli.retarget import stage


def _resident_bytes() -> int:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * spill.mmap.PAGESIZE


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and a.dtype == b.dtype and np.array_equal(
        np.ascontiguousarray(a).view(np.uint8), np.ascontiguousarray(b).view(np.uint8))


def test_a_spilled_array_is_the_same_bits_read_only_and_gives_its_pages_back():
    a = np.random.default_rng(0).normal(size=(1 << 20, 4))  # 32 MiB
    b = spill.spilled(a)
    assert _same_bits(a, b) and not b.flags.writeable and spill._map_of(b) is not None
    with pytest.raises(ValueError, match="read-only"):
        b[0, 0] = 1.0
    total = float(b.sum())  # every page read
    before = _resident_bytes()
    spill.release(b, b.shape[0] // 2)
    half = before - _resident_bytes()
    spill.release(b[b.shape[0] // 2:])  # a view of its rows: the rest
    rest = before - _resident_bytes() - half
    assert 15e6 < half < 18e6 and 15e6 < rest < 18e6  # 16.8 MB each, give or take a page and other allocations
    assert float(b.sum()) == total and _same_bits(a, b)  # read again from the file, unchanged


def test_a_scratch_array_keeps_what_is_written_after_its_pages_are_let_go_of(monkeypatch):
    assert spill._map_of(spill.scratch(10)) is None  # small: in memory
    monkeypatch.setattr(spill, "SPILL_BYTES", 0)
    assert not spill.scratch(1000).any()
    a = spill.scratch(1 << 22)  # 32 MiB on the file
    assert spill._map_of(a) is not None and a.flags.writeable
    values = np.random.default_rng(1).normal(size=a.shape[0])
    before = _resident_bytes()
    a[:] = values
    written = _resident_bytes() - before
    spill.release(a)
    left = _resident_bytes() - before
    assert written > 30e6 and left < 3e6, (written, left)  # the pages written, then let go of
    assert _same_bits(a, values)  # read back from the file


def test_release_leaves_arrays_in_memory_alone():
    a = np.ones((1000, 4))
    spill.release(a)
    spill.release(a, 10)
    assert np.all(a == 1.0) and a.flags.writeable


def test_only_long_streams_read_whole_are_spilled(monkeypatch, tmp_path):
    from gesturecli.ingest.pipeline import read_input

    paths = write_mtmanager_set(tmp_path / "mt", gesture_angles(600, seed=1), seed=1)
    (s,) = read_input(paths[0], "xsens")
    assert spill.spill_streams([s])[0] is s  # 600 samples: far below SPILL_BYTES
    monkeypatch.setattr(spill, "SPILL_BYTES", 0)
    (t,) = spill.spill_streams([s])
    assert spill._map_of(t.quat) is not None and _same_bits(t.quat, s.quat) and t.time is s.time
    assert spill.spill_streams([t])[0] is t  # spilled once


@given(st.integers(1, 40), st.integers(1, 9), st.integers(1, 7), st.randoms(use_true_random=False))
def test_columns_put_in_order_in_place_are_fancy_indexing(rows, n, block, rnd):
    a = np.random.default_rng(rows * 100 + n).normal(size=(rows, n))
    columns = list(range(n))
    rnd.shuffle(columns)
    expected = a[:, columns]
    got = stage._in_column_order(a, columns, rows=block)
    assert got is a and _same_bits(got, expected)


def _both(monkeypatch, ingest_it):
    """The demonstration ingested in memory, then with every orientation stream spilled."""
    held = ingest_it().demonstration
    monkeypatch.setattr(spill, "SPILL_BYTES", 0)
    spilled = []
    real = spill.spilled
    monkeypatch.setattr(spill, "spilled", lambda q: spilled.append(q.shape) or real(q))
    return held, ingest_it().demonstration, spilled


def test_a_spilled_ingest_is_the_same_demonstration(monkeypatch, tmp_path):
    """Eight MT Manager files retargeted to the robot (its chain, windows of 4096 frames)."""
    paths = write_mtmanager_set(tmp_path / "mt", gesture_angles(9000, still=200, seed=2), seed=2)
    lab = mapping_toml(tmp_path / "lab.toml")
    held, spilled, shapes = _both(monkeypatch, lambda: quiet_ingest([tmp_path / "mt"], heading="world",
                                                                     skeleton=str(lab)))
    assert len(shapes) == len(paths)  # each file's stream, once
    assert "retarget_robot" in held.metadata
    assert _same_bits(held.time, spilled.time) and _same_bits(held.angles, spilled.angles)
    assert held.joint_names == spilled.joint_names and held.metadata == spilled.metadata


def _leg_take():
    """opensim-core's two MTw sensors of one leg (the skeleton's Cardan angles: it has no [retarget])."""
    folder = shared_takes()["mvnx"].parent.parent / "xsens-mtmanager"
    files = [folder / "MT_012005D6_031-000_00B421AF.txt", folder / "MT_012005D6_031-000_00B4227B.txt"]
    return quiet_ingest(files, skeleton="leg", mapping={"00B421AF": "shank", "00B4227B": "thigh"})


@pytest.mark.parametrize("take", ["mvnx", "pymo", "leg"])
def test_a_spilled_ingest_of_a_real_take_is_the_same_demonstration(monkeypatch, take):
    run = _leg_take if take == "leg" else (lambda: quiet_ingest([shared_takes()[take]]))
    held, spilled, shapes = _both(monkeypatch, run)
    assert shapes  # the take's streams went through the temporary file
    assert ("retarget_robot" in held.metadata) == (take != "leg")
    assert _same_bits(held.time, spilled.time) and _same_bits(held.angles, spilled.angles)
    assert held.metadata == spilled.metadata


def test_without_a_temporary_folder_the_ingest_goes_on_in_memory_with_a_warning(monkeypatch, tmp_path):
    paths = write_mtmanager_set(tmp_path / "mt", gesture_angles(600, seed=3), seed=3)
    lab = mapping_toml(tmp_path / "lab.toml")
    held = quiet_ingest([tmp_path / "mt"], heading="world", skeleton=str(lab)).demonstration
    monkeypatch.setattr(spill, "SPILL_BYTES", 0)

    def full(*_args, **_kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(spill.tempfile, "TemporaryFile", full)
    from gesturecli.ingest.pipeline import ingest

    with pytest.warns(RuntimeWarning, match=r"long streams kept in memory: .*\(No space left on device\); set TMPDIR"):
        got = ingest([tmp_path / "mt"], steps=0, heading="world", skeleton=str(lab)).demonstration
    assert len(paths) == 8 and _same_bits(held.angles, got.angles) and _same_bits(held.time, got.time)


# ----------------------------------------------------------------------------- bags: spilled as they are read


def test_rows_appended_past_the_threshold_grow_in_a_temporary_file(monkeypatch):
    monkeypatch.setattr(spill, "SPILL_BYTES", 32 * 100)  # 100 quaternions
    rows = np.random.default_rng(3).normal(size=(1000, 4))
    rows[7] = np.nan
    grown = spill.Spilling(4)
    for a in range(0, 1000, 37):  # uneven blocks, crossing the threshold inside one
        grown.extend(rows[a:a + 37])
    out = grown.array()
    assert _same_bits(out, rows) and not out.flags.writeable
    assert spill._map_of(out) is not None  # in the file, not in memory
    short = spill.Spilling(4)
    short.extend(rows[:99])
    kept = short.array()
    assert _same_bits(kept, rows[:99]) and spill._map_of(kept) is None  # below the threshold: in memory


def test_rows_stay_in_memory_with_a_warning_when_no_temporary_file_can_be_written(monkeypatch):
    monkeypatch.setattr(spill, "SPILL_BYTES", 0)

    def full(*_args, **_kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(spill.tempfile, "TemporaryFile", full)
    rows = np.arange(40.0).reshape(10, 4)
    grown = spill.Spilling(4)
    with pytest.warns(RuntimeWarning, match="long streams kept in memory.*No space left"):
        grown.extend(rows[:3])
    grown.extend(rows[3:])
    out = grown.array()
    assert _same_bits(out, rows) and spill._map_of(out) is None


def _bag_both_ways(monkeypatch, read):
    """``read()`` held in memory, then with every Imu stream spilled as read (threshold 0)."""
    held = read()
    monkeypatch.setattr(spill, "SPILL_BYTES", 0)
    return held, read()


@pytest.mark.parametrize("ros2", [True, False])
def test_a_bag_spilled_as_it_is_read_is_the_same_demonstration(monkeypatch, tmp_path, ros2):
    """Eight Imu topics of one bag (ROS 2 sqlite3 and ROS 1), the default skeleton's angles."""
    from ingest_helpers import write_segment_bag

    from gesturecli.ingest.rosbag import read_bag

    bag = write_segment_bag(tmp_path / ("b" if ros2 else "b.bag"), gesture_angles(1500, still=100, seed=4),
                            seed=4, ros2=ros2)
    streams = read_bag(bag, spill=True)
    assert all(spill._map_of(s.quat) is None for s in streams)  # 1500 quaternions: below 1 MiB, in memory
    monkeypatch.setattr(spill, "SPILL_BYTES", 0)
    mapped = read_bag(bag, spill=True)
    assert len(mapped) == 8 and all(spill._map_of(s.quat) is not None for s in mapped)
    assert all(spill._map_of(s.quat) is None for s in read_bag(bag))  # only when asked (ingest asks)
    for a, b in zip(streams, mapped):
        assert a.name == b.name and _same_bits(a.time, b.time) and _same_bits(a.quat, b.quat)
        assert a.info == b.info
    monkeypatch.undo()
    held, spilled = _bag_both_ways(monkeypatch, lambda: quiet_ingest([bag]).demonstration)
    assert held.n_samples == 1500
    assert _same_bits(held.time, spilled.time) and _same_bits(held.angles, spilled.angles)
    assert held.metadata == spilled.metadata


@pytest.mark.parametrize("name", ["rosbag1/test2.bag", "rosbag1/phidgets_imu_upside_down.bag", "ros2"])
def test_real_imu_bags_spilled_as_read_are_the_same_streams(monkeypatch, realdata, tmp_path, name):
    """The real ROS 1 Imu bags (one with all-zero orientations: still flagged), and the first as ROS 2 CDR."""
    from test_ingest_imuraw import _to_ros2

    from gesturecli.ingest.rosbag import read_bag

    path = (_to_ros2(realdata / "rosbag1" / "test2.bag", tmp_path / "b2", "sqlite3") if name == "ros2"
            else realdata / name)
    held, spilled = _bag_both_ways(monkeypatch, lambda: read_bag(path, kind="imu", spill=True))
    imu = [s for s in spilled if s.info.get("topic") is not None and "imu" in s.info["topic"]]
    assert imu and all(spill._map_of(s.quat) is not None for s in imu)
    assert [s.name for s in held] == [s.name for s in spilled]
    for a, b in zip(held, spilled):
        assert _same_bits(a.time, b.time) and _same_bits(a.quat, b.quat) and a.info == b.info
    assert spilled[0].info["no_orientation"] == ("phidgets" in name)
    if name == "rosbag1/test2.bag":  # and its demonstration, one segment's three angles
        from test_ingest_realfuzz import SKELETONS

        (tmp_path / "one.toml").write_text(SKELETONS["one.toml"])
        held_demo, spilled_demo = _bag_both_ways(monkeypatch, lambda: quiet_ingest(
            [path], mapping={"/imu/data": "torso"}, skeleton=str(tmp_path / "one.toml")).demonstration)
        assert held_demo.n_samples == 3061
        assert _same_bits(held_demo.time, spilled_demo.time) and _same_bits(held_demo.angles, spilled_demo.angles)


def test_rows_written_before_the_folder_filled_come_back_to_memory(monkeypatch):
    """The temporary folder fills after the file was made: its rows are read back, the ingest goes on."""
    monkeypatch.setattr(spill, "SPILL_BYTES", 32 * 4)
    real = spill.tempfile.TemporaryFile

    class Filling:
        def __init__(self):
            self.fh, self.writes = real(), 0

        def write(self, data):
            self.writes += 1
            if self.writes > 1:
                raise OSError(28, "No space left on device")
            return self.fh.write(data)

        def __getattr__(self, name):
            return getattr(self.fh, name)

    monkeypatch.setattr(spill.tempfile, "TemporaryFile", Filling)
    rows = np.random.default_rng(5).normal(size=(30, 4))
    grown = spill.Spilling(4)
    grown.extend(rows[:5])  # past the threshold: to the file
    with pytest.warns(RuntimeWarning, match="No space left"):
        grown.extend(rows[5:9])
    grown.extend(rows[9:])
    out = grown.array()
    assert _same_bits(out, rows) and spill._map_of(out) is None


def test_a_spilled_stream_turned_in_blocks_is_the_turn_at_once(monkeypatch):
    """A chain's sensors turned to the reference chain's heading (chains.align_references)."""
    from scipy.spatial.transform import Rotation

    monkeypatch.setattr(spill, "SPILL_BYTES", 0)
    quat = Rotation.random(1000, random_state=8).as_quat() * 1.5  # not unit: from_quat normalises
    turn = Rotation.from_euler("z", 0.7)
    expected = (turn * Rotation.from_quat(quat)).as_quat()
    out = spill.turned(turn, spill.spilled(quat), block=64)
    assert _same_bits(out, expected) and not out.flags.writeable and spill._map_of(out) is not None
    assert _same_bits(spill.turned(turn, quat), expected)  # in memory: at once


@pytest.mark.parametrize("ros2", [True, False])
def test_the_benchmarks_bag_spilled_as_read_is_the_same_demonstration(monkeypatch, tmp_path, ros2):
    """benchmarks/bench_ingest.py's 8-topic bag (20 s): its sensors are mounted at random, so two
    chains disagree on the heading and their sensors are turned (:func:`spill.turned`) too."""
    import sys
    from pathlib import Path

    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parent.parent / "benchmarks"))
    import bench_ingest

    bag = tmp_path / ("b" if ros2 else "b.bag")
    assert bench_ingest.write_bag(bag, 20.0, ros2=ros2) == 16000
    turns = []
    real = spill.turned
    held = quiet_ingest([bag]).demonstration
    monkeypatch.setattr(spill, "SPILL_BYTES", 0)
    monkeypatch.setattr(spill, "turned", lambda turn, q, **kw: turns.append(spill._map_of(q) is not None)
                        or real(turn, q, **kw))
    spilled = quiet_ingest([bag]).demonstration
    sys.modules.pop("bench_ingest", None)
    assert turns and all(turns)  # the turned sensors were spilled ones
    assert held.n_samples == 2000
    assert _same_bits(held.time, spilled.time) and _same_bits(held.angles, spilled.angles)
    assert held.metadata == spilled.metadata


def test_rows_expected_to_be_long_go_to_the_file_from_the_first(monkeypatch):
    """A bag topic's message count (its index) says the stream will be long: no first megabyte in memory."""
    monkeypatch.setattr(spill, "SPILL_BYTES", 32 * 100)
    rows = np.random.default_rng(6).normal(size=(10, 4))
    hinted = spill.Spilling(4, expected=100)
    assert hinted._mem is None  # in the file before any row
    hinted.extend(rows)
    out = hinted.array()
    assert _same_bits(out, rows) and spill._map_of(out) is not None  # fewer rows than said: kept all the same
    short = spill.Spilling(4, expected=99)
    short.extend(rows)
    assert spill._map_of(short.array()) is None


def test_a_bag_stream_spilled_as_read_crosses_to_another_process(monkeypatch, tmp_path):
    """``ingest --jobs`` reads files in a pool: a mapped stream is pickled as its values."""
    import pickle

    from ingest_helpers import write_segment_bag

    from gesturecli.ingest.rosbag import read_bag

    bag = write_segment_bag(tmp_path / "b", gesture_angles(300, still=50, seed=7), seed=7)
    monkeypatch.setattr(spill, "SPILL_BYTES", 0)
    streams = read_bag(bag, spill=True)
    back = pickle.loads(pickle.dumps(streams))
    assert all(spill._map_of(s.quat) is not None for s in streams)
    for a, b in zip(streams, back):
        assert _same_bits(a.quat, b.quat) and _same_bits(a.time, b.time) and a.name == b.name


def test_bounded_bag_streams_make_no_temporary_file(monkeypatch, tmp_path):
    """``--steps`` > 0: the streams are decimated while read, nothing is spilled (nor warned about)."""
    import warnings

    from ingest_helpers import write_segment_bag

    from gesturecli.ingest.rosbag import read_bag

    bag = write_segment_bag(tmp_path / "b", gesture_angles(300, still=50, seed=7), seed=7)
    monkeypatch.setattr(spill, "SPILL_BYTES", 0)

    def refused(*_args, **_kwargs):
        raise AssertionError("a temporary file was made")

    monkeypatch.setattr(spill.tempfile, "TemporaryFile", refused)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        streams = read_bag(bag, spill=True, capacity=20000)
    assert len(streams) == 8 and all(spill._map_of(s.quat) is None for s in streams)


def test_times_in_nanoseconds_spill_as_int64_with_the_quaternions(monkeypatch):
    """A bag stream's times (int64 nanoseconds, past 2**53: float64 would round them) go to their
    file at the row its quaternions do (``row_bytes=32``), the same bits."""
    monkeypatch.setattr(spill, "SPILL_BYTES", 32 * 100)  # 100 quaternions
    ns = 1_700_000_000 * 10**9 + np.arange(150, dtype=np.int64) * 10_000_001 + 1
    assert not np.array_equal(ns.astype(np.float64).astype(np.int64), ns)  # not exact as float64
    times, quats = spill.Spilling(1, dtype=np.int64, row_bytes=32), spill.Spilling(4)
    for a in range(0, 150, 33):
        times.extend(ns[a:a + 33])
        quats.extend(np.ones((len(ns[a:a + 33]), 4)))
        assert (times._file is None) == (quats._file is None) and len(times) == len(quats) == min(a + 33, 150)
    out = times.array()
    assert out.dtype == np.int64 and out.shape == (150, 1) and np.array_equal(out[:, 0], ns)
    assert spill._map_of(out) is not None and spill._map_of(quats.array()) is not None
    alone = spill.Spilling(1, dtype=np.int64)  # 8 bytes a row of its own: 400 rows before the file
    alone.extend(ns)
    assert spill._map_of(alone.array()) is None
    hinted = spill.Spilling(1, expected=100, dtype=np.int64, row_bytes=32)
    assert hinted._mem is None  # the topic's count says it is long: in the file from the first row
    with pytest.raises(ValueError, match="float64 or int64"):
        spill.Spilling(1, dtype=np.float32)


def test_a_spilled_bags_streams_stamped_alike_share_one_time_array(monkeypatch, tmp_path):
    """The times of a bag's spilled streams are made in memory from their files, once per clock."""
    import sys
    from pathlib import Path

    from gesturecli.ingest.rosbag import read_bag

    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parent.parent / "benchmarks"))
    import bench_ingest

    bag = tmp_path / "b"
    bench_ingest.write_bag(bag, 5.0, ros2=True)  # 8 topics with the same stamps
    sys.modules.pop("bench_ingest", None)
    held = read_bag(bag, spill=True)
    monkeypatch.setattr(spill, "SPILL_BYTES", 0)
    mapped = read_bag(bag, spill=True)
    assert len({id(s.time) for s in held}) == 8 and len({id(s.time) for s in mapped}) == 1
    for a, b in zip(held, mapped):
        assert _same_bits(a.time, b.time) and _same_bits(a.quat, b.quat) and a.info == b.info
        assert spill._map_of(b.time) is None and b.time.flags.writeable  # in memory, not a map


def test_streams_stamped_differently_keep_their_own_times_when_spilled(monkeypatch, tmp_path):
    from ingest_helpers import write_imu_bag

    from gesturecli.ingest.rosbag import read_bag

    quat = np.tile([0.0, 0.0, 0.0, 1.0], (50, 1))
    t = np.arange(50) / 100.0
    bag = write_imu_bag(tmp_path / "b", {"/imu/a": (t, quat), "/imu/b": (t + 0.003, quat), "/imu/c": (t, quat)})
    held = read_bag(bag, spill=True)
    monkeypatch.setattr(spill, "SPILL_BYTES", 0)
    mapped = {s.name: s for s in read_bag(bag, spill=True)}
    assert mapped["/imu/a"].time is mapped["/imu/c"].time and mapped["/imu/b"].time is not mapped["/imu/a"].time
    for a in held:
        assert _same_bits(a.time, mapped[a.name].time) and _same_bits(a.quat, mapped[a.name].quat)


def test_a_spilled_ingest_leaves_no_file_in_the_temporary_folder(monkeypatch, tmp_path):
    """On success and on an error after the bag was read and its angles made (``--start`` past its end)."""
    from ingest_helpers import write_segment_bag

    from gesturecli.errors import GestureError

    bag = write_segment_bag(tmp_path / "b", gesture_angles(400, still=50, seed=9), seed=9)
    folder = tmp_path / "tmp"
    folder.mkdir()
    monkeypatch.setattr(spill.tempfile, "tempdir", str(folder))
    monkeypatch.setattr(spill, "SPILL_BYTES", 0)
    made = []
    real = spill.tempfile.TemporaryFile
    monkeypatch.setattr(spill.tempfile, "TemporaryFile", lambda *a, **k: made.append(1) or real(*a, **k))
    assert quiet_ingest([bag]).demonstration.n_samples == 400
    assert made and not list(folder.iterdir())
    before = len(made)
    with pytest.raises(GestureError, match="start"):
        quiet_ingest([bag], start=1000.0)
    assert len(made) > before and not list(folder.iterdir())  # the bag was read (spilled) before the error


def test_a_spilled_read_in_small_batches_is_the_read_in_whole_batches(monkeypatch, tmp_path):
    """``--steps 0`` decodes spilled Imu topics :data:`~.rosbag.SPILLED_BATCH` messages at a time, not
    :data:`~.imuraw.BATCH`: the streams do not depend on where the batches end (7 messages here,
    against 4000 for the read that is not spilled), nor on the topics' messages interleaving."""
    from ingest_helpers import write_segment_bag

    from gesturecli.ingest import imuraw, rosbag

    bag = write_segment_bag(tmp_path / "b", gesture_angles(600, still=50, seed=11), seed=11)
    whole = rosbag.read_bag(bag)
    sizes = []
    real = imuraw.raw_batches
    monkeypatch.setattr(imuraw, "raw_batches",
                        lambda reader, conns, **kw: sizes.append(kw) or real(reader, conns, **kw))
    monkeypatch.setattr(rosbag, "SPILLED_BATCH", 7)
    monkeypatch.setattr(spill, "SPILL_BYTES", 0)
    small = rosbag.read_bag(bag, spill=True)
    assert sizes == [{"batch": 7}] and len(whole) == len(small) == 8
    for a, b in zip(whole, small):
        assert a.name == b.name and a.info == b.info and _same_bits(a.time, b.time) and _same_bits(a.quat, b.quat)
    sizes.clear()
    rosbag.read_bag(bag, spill=True, capacity=1000)  # bounded streams are not spilled: the usual batches
    assert sizes == [{}]
