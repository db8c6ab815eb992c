"""Motion-capture poses in ROS bags: orientation streams from pose and transform messages.

Vicon, OptiTrack and other mocap bridges publish rigid bodies as
``geometry_msgs/PoseStamped``, ``Pose``, ``TransformStamped``,
``QuaternionStamped`` or ``tf2_msgs/TFMessage``; odometry (a tracking
camera's, a robot base's) comes as ``nav_msgs/Odometry``, whose
``pose.pose.orientation`` is the ``child_frame_id`` in the ``header.frame_id``
frame. Each rigid body (a topic, or a ``child_frame_id`` of a transform
topic) becomes an
:class:`~.streams.OrientationStream` like an Imu topic: orientation
``x y z w`` (the body in its parent frame), time ``header.stamp`` or the
record time when the stamp is zero or the message has no header. The
positions are not used (joint angles need orientations only).

Stream names: the topic, or ``topic:child_frame_id`` when a topic carries
several bodies; a ``TFMessage`` stream is named by its ``child_frame_id``
(the topic, ``/tf``, says nothing). Aliases hold the other names.
"""

from __future__ import annotations

from array import array
from collections.abc import Callable
from pathlib import Path

import numpy as np

from gesturecli.ingest.streams import OrientationStream

POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
POSE = "geometry_msgs/msg/Pose"
TRANSFORM_STAMPED = "geometry_msgs/msg/TransformStamped"
QUATERNION_STAMPED = "geometry_msgs/msg/QuaternionStamped"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
ODOMETRY = "nav_msgs/msg/Odometry"
#: Message types read as orientation streams.
POSE_TYPES = (POSE_STAMPED, POSE, TRANSFORM_STAMPED, QUATERNION_STAMPED, TF_MESSAGE, ODOMETRY)
_PROGRESS_EVERY = 20000


def _stamp(header) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _quat(q) -> tuple[float, float, float, float]:
    return (float(q.x), float(q.y), float(q.z), float(q.w))


def message_orientations(msg, msgtype: str) -> list[tuple[str, int, tuple, str]]:
    """The bodies of one deserialised message.

    Returns
    -------
    list of (child_frame_id, stamp_ns, quaternion_xyzw, parent_frame_id)
        ``stamp_ns`` is 0 when the message has no header or an empty stamp;
        ``child_frame_id`` is empty for the types without one.
    """
    if msgtype == POSE:
        return [("", 0, _quat(msg.orientation), "")]
    if msgtype == POSE_STAMPED:
        return [("", _stamp(msg.header), _quat(msg.pose.orientation), msg.header.frame_id)]
    if msgtype == QUATERNION_STAMPED:
        return [("", _stamp(msg.header), _quat(msg.quaternion), msg.header.frame_id)]
    if msgtype == TRANSFORM_STAMPED:
        return [(msg.child_frame_id, _stamp(msg.header), _quat(msg.transform.rotation), msg.header.frame_id)]
    if msgtype == ODOMETRY:
        return [(msg.child_frame_id, _stamp(msg.header), _quat(msg.pose.pose.orientation), msg.header.frame_id)]
    if msgtype == TF_MESSAGE:
        return [item for t in msg.transforms for item in message_orientations(t, TRANSFORM_STAMPED)]
    raise ValueError(f"not a pose message type: {msgtype}")


class _Body:
    __slots__ = ("ns", "quat", "place", "zero_stamps", "parent", "msgtype")

    def __init__(self, parent: str, msgtype: str) -> None:
        self.ns, self.quat, self.place = array("q"), array("d"), array("q")
        self.zero_stamps = 0
        self.parent, self.msgtype = parent, msgtype


def streams_per_topic(keys) -> dict[str, int]:
    """Number of streams per topic, from (topic, frame) keys."""
    per_topic: dict[str, int] = {}
    for topic, _ in keys:
        per_topic[topic] = per_topic.get(topic, 0) + 1
    return per_topic


def read_pose_streams(reader, path: Path, conns, progress: Callable | None, done: list | None,
                      stamper) -> list[OrientationStream]:
    """Read the pose topics ``conns`` of an open ``rosbags`` reader into orientation streams.

    Parameters
    ----------
    reader : gesturecli.ingest.bagreader.OneBag
        Open reader.
    path : Path
        The bag (for messages).
    conns : list of rosbags connections
        Connections of the :data:`POSE_TYPES`.
    progress : callable, optional
        ``progress(done, total, what)``.
    done : list of int, optional
        One-element counter of the messages read (for error messages).
    stamper : gesturecli.ingest.rosbag.Stamper
        The clock (``--clock``, ``--rate``), as the bag's other topics are read with (this
        module does not import :mod:`.rosbag`, which calls it).

    Returns
    -------
    list of OrientationStream
        One per (topic, child frame), times in seconds since the bag's start.
    """
    done = done if done is not None else [0]
    total = sum(c.msgcount for c in conns)
    start_ns = int(reader.start_time)
    bodies: dict[tuple[str, str], _Body] = {}
    for conn, rec_ns, raw in reader.messages(connections=conns):
        done[0] += 1
        msg = reader.deserialize(raw, conn.msgtype)
        for child, stamp, quat, parent in message_orientations(msg, conn.msgtype):
            body = bodies.get((conn.topic, child))
            if body is None:
                body = bodies[(conn.topic, child)] = _Body(parent, conn.msgtype)
            stamp, zero = stamper(stamp, rec_ns, len(body.ns))
            body.zero_stamps += zero
            body.ns.append(stamp)
            body.quat.extend(quat)
            body.place.append(done[0])
        if progress is not None and done[0] % _PROGRESS_EVERY == 0:
            progress(done[0], total, "")
    per_topic = streams_per_topic(bodies)
    return [_stream(path, topic, child, body, start_ns, per_topic[topic] > 1, stamper)
            for (topic, child), body in bodies.items()]


def _stream(path: Path, topic: str, child: str, body: _Body, start_ns: int, split: bool,
            stamper) -> OrientationStream:
    n = len(body.ns)
    time = (np.frombuffer(body.ns, dtype=np.int64) - start_ns) / 1e9
    quat = np.frombuffer(body.quat, dtype=np.float64).reshape(-1, 4).copy()
    if body.msgtype == TF_MESSAGE and child:
        name, aliases = child, (f"{topic}:{child}",)
    elif split:
        name, aliases = f"{topic}:{child}", (child,)
    else:
        name, aliases = topic, (child,) if child else ()
    source = stamper.source(body.zero_stamps, n)
    zero = np.all(quat == 0.0, axis=1)
    info = {"reader": "rosbag", "time_source": source, "topic": topic, "frame_id": child,
            "parent_frame_id": body.parent, "msgtype": body.msgtype.replace("/msg/", "/"),
            "no_orientation": bool(n and np.all(zero))}
    if info["no_orientation"]:
        info["no_orientation_reason"] = "all-zero quaternions"
    return OrientationStream(name=name, time=time, quat=quat, source=str(path),
                             place=np.frombuffer(body.place, dtype=np.int64).copy(),
                             place_label=f"message of {topic}", aliases=aliases, info=info,
                             time_origin_ns=start_ns)
