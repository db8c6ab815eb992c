"""The bulk Imu decoder (ingest/imuraw.py) against rosbags' own reading and deserialisation.

Real ROS 1 Imu bags (../shared/realdata: robot_localization's test2.bag, the
bz2-chunked phidgets bag) and ROS 2 bags rebuilt from their messages (sqlite3
and mcap; no real ROS 2 Imu bag is at hand), plus synthetic bags with what the
fast path must leave to rosbags: big-endian CDR, several frame_ids and
several connections on one topic, extra bytes.
"""

from __future__ import annotations

from pathlib import Path

import ingest_helpers as H
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gesturecli.ingest import imuraw, rosbag

REAL_IMU_BAGS = ("rosbag1/test2.bag", "rosbag1/phidgets_imu_upside_down.bag")


def _rosbags_messages(path: Path) -> list[tuple[str, int, bytes, tuple]]:
    """(topic, record ns, raw bytes, deserialised fields) of every Imu message, by rosbags alone."""
    from rosbags.highlevel import AnyReader

    out = []
    with AnyReader([path]) as reader:
        conns = [c for c in reader.connections if c.msgtype == rosbag.IMU_TYPE]
        for conn, rec_ns, raw in reader.messages(connections=conns):
            m = reader.deserialize(raw, conn.msgtype)
            o = m.orientation
            fields = (int(m.header.stamp.sec) * 10**9 + int(m.header.stamp.nanosec), m.header.frame_id.encode(),
                      (o.x, o.y, o.z, o.w, float(m.orientation_covariance[0])))
            out.append((conn.topic, int(rec_ns), bytes(raw), fields))
    return out


def _bulk_messages(path: Path, batch: int = 700) -> tuple[list, np.ndarray]:
    """The same list through raw_batches + decode_imu, and the decoder's ok flags."""
    from rosbags.highlevel import AnyReader

    out, ok = [], []
    with AnyReader([path]) as reader:
        conns = [c for c in reader.connections if c.msgtype == rosbag.IMU_TYPE]
        for b in imuraw.raw_batches(reader, conns, batch=batch):
            block = imuraw.decode_imu(b.buf, b.start, b.size, reader.is2)
            ok.append(block.ok)
            for i in range(len(b)):
                fields = (int(block.header_ns[i]), block.frames[block.frame[i]], tuple(block.values[i].tolist())) \
                    if block.ok[i] else None
                out.append((conns[b.conn[i]].topic, int(b.rec_ns[i]), b.message(i), fields))
    return out, np.concatenate(ok) if ok else np.zeros(0, dtype=bool)


def _to_ros2(src: Path, dst: Path, storage: str, little_endian: bool = True) -> Path:
    """A ROS 2 bag holding the Imu messages of a ROS 1 bag, re-serialised as CDR."""
    from rosbags.highlevel import AnyReader

    bag = H.BagWriter(dst, ros2=True, storage=storage)
    with AnyReader([src]) as reader:
        conns = [c for c in reader.connections if c.msgtype == rosbag.IMU_TYPE]
        for conn, rec_ns, raw in reader.messages(connections=conns):
            m = reader.deserialize(raw, conn.msgtype)
            o = m.orientation
            msg = H.imu_message(bag.ts, int(m.header.stamp.sec), int(m.header.stamp.nanosec), m.header.frame_id,
                                [o.x, o.y, o.z, o.w], float(m.orientation_covariance[0]))
            if conn.topic not in bag.conns:
                bag.conns[conn.topic] = bag.writer.add_connection(conn.topic, rosbag.IMU_TYPE, typestore=bag.ts)
            data = bag.ts.serialize_cdr(msg, rosbag.IMU_TYPE, little_endian=little_endian)
            bag.writer.write(bag.conns[conn.topic], rec_ns, data)
    bag.close()
    return dst


def _reference_streams(path: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per (topic, frame_id): header times (ns) and quaternions (NaN where covariance[0] is -1)."""
    acc: dict = {}
    for topic, _, _, (ns, frame, values) in _rosbags_messages(path):
        t, q = acc.setdefault((topic, frame), ([], []))
        t.append(ns)
        q.append(values[:4] if values[4] != -1.0 else (np.nan,) * 4)
    return {k: (np.array(t), np.array(q)) for k, (t, q) in acc.items()}


def _assert_streams_equal(path: Path) -> None:
    ref = _reference_streams(path)
    got = [s for s in rosbag.read_imu_streams(path) if "msgtype" not in s.info]  # the Imu topics (not odometry)
    assert [(s.info["topic"], s.info["frame_id"].encode()) for s in got] == list(ref)
    for s in got:
        t, q = ref[(s.info["topic"], s.info["frame_id"].encode())]
        np.testing.assert_array_equal(s.time, (t - s.time_origin_ns) / 1e9)
        np.testing.assert_array_equal(s.quat, q)


@pytest.mark.parametrize("name", REAL_IMU_BAGS)
def test_bulk_decode_equals_rosbags_on_real_ros1_bags(realdata, name):
    path = realdata / name
    want = _rosbags_messages(path)
    got, ok = _bulk_messages(path)
    assert len(want) > 1000 and ok.all()
    assert got == want  # same order, record times, bytes and fields
    _assert_streams_equal(path)


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_bulk_decode_equals_rosbags_on_ros2_copies_of_real_bags(realdata, tmp_path, storage):
    path = _to_ros2(realdata / REAL_IMU_BAGS[0], tmp_path / "b2", storage)
    want = _rosbags_messages(path)
    got, ok = _bulk_messages(path)
    assert len(want) == 3061 and ok.all()
    assert got == want
    _assert_streams_equal(path)


def test_big_endian_cdr_goes_through_rosbags(realdata, tmp_path):
    """Big-endian CDR is not the fast layout: every message is deserialised by rosbags, same streams."""
    path = _to_ros2(realdata / REAL_IMU_BAGS[0], tmp_path / "be", "sqlite3", little_endian=False)
    got, ok = _bulk_messages(path)
    assert len(got) == 3061 and not ok.any()
    assert [g[:3] for g in got] == [w[:3] for w in _rosbags_messages(path)]
    _assert_streams_equal(path)


@pytest.mark.parametrize("ros2,storage", [(False, ""), (True, "sqlite3"), (True, "mcap")])
def test_frames_connections_and_odd_messages(tmp_path, ros2, storage):
    """Several frame_ids on one topic, two connections of one topic (ROS 1), a message with extra bytes."""
    rots = Rotation.random(60, random_state=4).as_quat()
    path = tmp_path / ("m.bag" if not ros2 else "m2")
    bag = H.BagWriter(path, ros2=ros2, storage=storage or "sqlite3")
    second = None
    for k in range(60):
        ns = 10**9 + k * 10**7
        frame = ("left", "right_hand", "")[k % 3]
        msg = H.imu_message(bag.ts, 1, k * 10**7, frame, rots[k], cov0=-1.0 if k == 7 else 0.01)
        bag.write("/imus", rosbag.IMU_TYPE, msg, ns)
        if not ros2 and k % 2:  # a second publisher on the same topic: a second connection
            second = second or bag.writer.add_connection("/imus", rosbag.IMU_TYPE, typestore=bag.ts,
                                                         callerid="/other")
            bag.writer.write(second, ns + 5 * 10**6, bag.ts.serialize_ros1(
                H.imu_message(bag.ts, 1, k * 10**7 + 5 * 10**6, "left", rots[-k]), rosbag.IMU_TYPE))
    if ros2:  # CDR may end with up to 3 bytes of padding: rosbags reads it, the fixed layout does not
        odd = bag.writer.add_connection("/odd", rosbag.IMU_TYPE, typestore=bag.ts)
        bag.writer.write(odd, 2 * 10**9, bytes(bag.ts.serialize_cdr(msg, rosbag.IMU_TYPE)) + b"\x00" * 3)
    bag.close()
    got, ok = _bulk_messages(path, batch=16)
    want = _rosbags_messages(path)
    assert [g[:3] for g in got] == [w[:3] for w in want]
    assert [g for g in got if g[3] is not None] == [w for w, good in zip(want, ok) if good]
    assert ok.sum() == len(got) - ros2
    _assert_streams_equal(path)


def test_message_neither_decoder_reads(tmp_path):
    """A ROS 1 Imu message with bytes too many: neither the fixed layout nor rosbags reads it."""
    from gesturecli.errors import InputError

    path = tmp_path / "bad.bag"
    bag = H.BagWriter(path, ros2=False)
    for k in range(5):
        bag.write("/imu", rosbag.IMU_TYPE, H.imu_message(bag.ts, 1, k, "imu", [0, 0, 0, 1]), 10**9 + k)
    bag.writer.write(bag.conns["/imu"], 10**9 + 9, bytes(bag.ts.serialize_ros1(
        H.imu_message(bag.ts, 1, 9, "imu", [0, 0, 0, 1]), rosbag.IMU_TYPE)) + b"\x00")
    bag.close()
    with pytest.raises(InputError, match=r"cannot decode message 6 \(.*does not deserialise"):
        rosbag.read_imu_streams(path)


def test_gather_is_byte_slices():
    buf = np.random.default_rng(1).integers(0, 256, 1000, dtype=np.uint8)
    at = np.array([0, 5, 5, 990, 17])
    for width in (1, 4, 10):
        want = np.array([buf[a:a + width] for a in at])
        np.testing.assert_array_equal(imuraw.gather(buf, at, width), want)
    assert imuraw.gather(buf, np.array([], dtype=np.int64), 4).shape == (0, 4)
    assert imuraw.gather(buf, at, 0).shape == (5, 0)
    with pytest.raises(IndexError):
        imuraw.gather(buf, np.array([3, 991]), 10)  # past the end
    with pytest.raises(IndexError):
        imuraw.gather(buf, np.array([3]), 1001)
