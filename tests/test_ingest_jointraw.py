"""The bulk JointState decoder (ingest/jointraw.py) against rosbags' deserialisation of every message.

The reference is the reader as it was: every message deserialised by
rosbags, one sample per (topic, joint name) appended in message order. The
synthetic bags hold what the fast path must leave to rosbags or get right:
messages whose names, counts or frame_id differ from the connection's first
message, empty and non-empty velocity/effort, a name twice in one message,
several topics naming the same joints (refused), zero stamps, NaN positions.
"""

from __future__ import annotations

from pathlib import Path

import ingest_helpers as H
import numpy as np
import pytest

from gesturecli.errors import InputError
from gesturecli.ingest import jointraw, rosbag

T0_NS = 1_700_000_000 * 10**9


def _reference(path: Path, topics=None, **kwargs) -> list[tuple]:
    """(topic, name, times ns, positions, message numbers) per stream: rosbags message by message."""
    from rosbags.highlevel import AnyReader

    stamper = rosbag.Stamper(**kwargs)
    acc: dict = {}
    with AnyReader([path]) as reader:
        stamper.start_ns = int(reader.start_time)
        conns = [c for c in reader.connections if c.msgtype == rosbag.JOINT_STATE_TYPE
                 and (topics is None or c.topic in topics)]
        for number, (conn, rec_ns, raw) in enumerate(reader.messages(connections=conns), 1):
            msg = reader.deserialize(raw, conn.msgtype)
            header_ns = int(msg.header.stamp.sec) * 10**9 + int(msg.header.stamp.nanosec)
            for name, value in zip(msg.name, np.asarray(msg.position, dtype=float).tolist()):
                t, v, n = acc.setdefault((conn.topic, str(name)), ([], [], []))
                t.append(stamper(header_ns, rec_ns, len(t))[0])
                v.append(value)
                n.append(number)
    return [(topic, name, np.array(t, dtype=np.int64), np.array(v), np.array(n))
            for (topic, name), (t, v, n) in acc.items()]


def _assert_same(path: Path, **kwargs) -> list:
    got = rosbag.read_bag(path, kind="joints", **kwargs)
    want = _reference(path, **kwargs)
    assert [(s.info.get("topic", t), s.name) for s, (t, *_) in zip(got, want)] == [(t, n) for t, n, *_ in want]
    for s, (_, _, t, v, n) in zip(got, want):
        np.testing.assert_array_equal(s.time, (t - s.time_origin_ns) / 1e9)
        assert s.position.tobytes() == v.tobytes()  # NaN payloads too
        np.testing.assert_array_equal(s.place, n)
    return got


def _state(bag: H.BagWriter, k: int, names, position, *, frame: str = "", velocity=(), effort=(), ns=None):
    ts = bag.ts.types
    ns = T0_NS + k * 10_000_000 if ns is None else ns
    header = {"stamp": ts["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9), "frame_id": frame}
    if "seq" in ts["std_msgs/msg/Header"].__dataclass_fields__:
        header["seq"] = k
    return ts["sensor_msgs/msg/JointState"](
        header=ts["std_msgs/msg/Header"](**header), name=list(names), position=np.array(position, dtype=float),
        velocity=np.asarray(velocity, dtype=float), effort=np.asarray(effort, dtype=float))


def _odd_bag(path: Path, ros2: bool, storage: str = "sqlite3", n: int = 300) -> Path:
    """A /joint_states bag whose messages mostly share a layout, with every kind of exception."""
    bag = H.BagWriter(path, ros2=ros2, storage=storage)
    rng = np.random.default_rng(3)
    names = ["shoulder", "elbow", "wrist_joint_with_a_long_name"]
    for k in range(n):
        pos = rng.normal(size=3)
        kw: dict = {"velocity": rng.normal(size=3)} if k % 2 else {}
        if k == 7:
            pos[1] = np.nan
        if k % 50 == 13:  # the names in another order
            msg = _state(bag, k, names[::-1], pos[::-1], **kw)
        elif k % 50 == 21:  # one more joint
            msg = _state(bag, k, [*names, "gripper"], [*pos, 0.5], **kw)
        elif k % 50 == 33:  # another frame_id, and an effort
            msg = _state(bag, k, names, pos, frame="base", effort=[1.0, 2.0, 3.0])
        elif k % 50 == 40:  # a zero stamp: the record time stands in
            msg = _state(bag, k, names, pos, ns=0, **kw)
        else:
            msg = _state(bag, k, names, pos, **kw)
        bag.write("/joint_states", rosbag.JOINT_STATE_TYPE, msg, T0_NS + k * 10_000_000)
        if k % 3 == 0:  # a second topic with other joints, and a name twice in one message
            bag.write("/gripper/joint_states", rosbag.JOINT_STATE_TYPE,
                      _state(bag, k, ["finger", "finger"], [0.1 * k, -0.1 * k]), T0_NS + k * 10_000_000 + 5)
    bag.close()
    return path


@pytest.mark.parametrize("ros2,storage", [(False, ""), (True, "sqlite3"), (True, "mcap")])
def test_bulk_joint_states_equal_rosbags(tmp_path, monkeypatch, ros2, storage):
    path = _odd_bag(tmp_path / ("bag" if ros2 else "bag.bag"), ros2, storage)
    from gesturecli.ingest.bagreader import OneBag

    calls = []
    deserialize = OneBag.deserialize

    def counting(self, raw, msgtype):
        calls.append(msgtype)
        return deserialize(self, raw, msgtype)

    monkeypatch.setattr(OneBag, "deserialize", counting)
    got = rosbag.read_bag(path, kind="joints")
    # rosbags reads the first message of each of 5 layouts and the 6 messages of a sixth, numpy the other 389
    assert len(calls) == 11
    monkeypatch.undo()
    assert [(s.name, s.time.tobytes(), s.position.tobytes()) for s in got] == \
        [(s.name, s.time.tobytes(), s.position.tobytes()) for s in _assert_same(path)]
    assert {s.name for s in got} == {"shoulder", "elbow", "wrist_joint_with_a_long_name", "gripper", "finger"}
    _assert_same(path, clock="record")
    _assert_same(path, rate=250.0)


def test_layout_of_a_message_read_by_rosbags(tmp_path):
    for ros2 in (False, True):
        bag = H.BagWriter(tmp_path / f"x{ros2}", ros2=ros2)
        for velocity, effort in (((), ()), ((1.0, 2.0), ()), ((), (3.0, 4.0)), ((1.0, 2.0), (3.0, 4.0))):
            msg = _state(bag, 5, ["a", "bcd"], [0.25, -1.5], frame="odd", velocity=velocity, effort=effort)
            raw = (bag.ts.serialize_cdr if ros2 else bag.ts.serialize_ros1)(msg, rosbag.JOINT_STATE_TYPE)
            layout = jointraw.joint_state_layout(bytes(raw), ros2)
            assert layout is not None and layout.size == len(raw) and (layout.names, layout.positions) == (2, 2)
            buf = np.frombuffer(bytes(raw), dtype=np.uint8)
            ok, header_ns, position = jointraw.decode_joint_states(buf, np.array([0]), np.array([len(raw)]), layout)
            assert ok[0] and header_ns[0] == T0_NS + 50_000_000
            np.testing.assert_array_equal(position[0], [0.25, -1.5])
            assert jointraw.joint_state_layout(bytes(raw) + b"\0", ros2) is None  # an extra byte
            assert jointraw.joint_state_layout(bytes(raw)[:-3], ros2) is None  # cut short
        bag.close()
    assert jointraw.joint_state_layout(b"\x01\x00\x00\x00" + bytes(40), True) is None  # big-endian CDR


def test_names_and_positions_of_different_lengths_are_refused(tmp_path):
    bag = H.BagWriter(tmp_path / "bad", ros2=True)
    for k in range(10):
        msg = _state(bag, k, ["a", "b"], [0.0, 1.0] if k != 6 else [0.0])
        bag.write("/joint_states", rosbag.JOINT_STATE_TYPE, msg, T0_NS + k * 10_000_000)
    bag.close()
    with pytest.raises(InputError, match=r"JointState message 7 on /joint_states has 2 names but 1 positions"):
        rosbag.read_bag(tmp_path / "bad", kind="joints")


def test_real_joint_state_bags_equal_rosbags(realdata):
    from rosbags.highlevel import AnyReader

    assert len(_assert_same(realdata / "jointstate" / "kuka_honeypot_test.bag")) == 7
    ros2 = realdata / "rosbag2-jointstate" / "ats_ros2bag_ats_2025-12-02_12-44-28"
    with AnyReader([ros2]) as reader:  # its topics share joint names: one at a time
        topics = sorted({c.topic for c in reader.connections if c.msgtype == rosbag.JOINT_STATE_TYPE})
    assert len(topics) >= 3
    for topic in topics:
        assert _assert_same(ros2, topics=[topic])
