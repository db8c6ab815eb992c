"""What a ROS bag holds, for ``gesturecli inspect``: every topic with its message type, count,
rate and duration (from the record times; no message is deserialised except the first of each Imu
and JointState topic, to see whether it carries an orientation and which joints) and whether ingest
can read it. The ``describe`` of the registry's ``rosbag`` reader (:mod:`.registry`).
"""

from __future__ import annotations

from array import array
from pathlib import Path

import numpy as np

from gesturecli.errors import InputError

#: What ingest makes of each readable message type.
READS = {
    "sensor_msgs/msg/Imu": "orientation (Imu)",
    "sensor_msgs/msg/JointState": "joint angles (JointState)",
}


def describe_bag(path: Path) -> dict:
    """What a bag holds (``gesturecli inspect``): every topic from the record, its first message decoded.

    Returns
    -------
    dict
        ``topics`` (one dict per topic: ``topic``, ``type``, ``count``, ``rate_hz`` (mean),
        ``duration_s``, ``ingest``: what ingest reads it as, or ``"no"``; ``joints``: the first
        JointState message's names) and ``duration_s``.

    Raises
    ------
    InputError
        Not a readable bag, or a truncated or corrupt one.
    """
    from gesturecli.ingest.poses import POSE_TYPES
    from gesturecli.ingest.rosbag import IMU_TYPE, JOINT_STATE_TYPE, open_bag, why_failed

    reader = open_bag(path)
    try:
        times: dict[int, array] = {id(c): array("q") for c in reader.connections}
        first: dict[int, bytes] = {}
        try:
            for conn, ns, raw in reader.messages():
                times[id(conn)].append(ns)
                if conn.msgtype in (IMU_TYPE, JOINT_STATE_TYPE) and id(conn) not in first:
                    first[id(conn)] = raw
        except Exception as exc:  # truncated or corrupt chunk inside rosbags
            raise InputError(f"{path}: read error after {sum(map(len, times.values()))} messages "
                             f"({why_failed(exc)}); the bag is truncated or corrupt") from exc
        topics = []
        for c in reader.connections:
            t = np.frombuffer(times[id(c)], dtype=np.int64)
            duration = float(t[-1] - t[0]) / 1e9 if t.size else 0.0
            rate = (t.size - 1) / duration if duration > 0 else None  # mean rate: record times bunch up
            if c.msgtype in READS:
                what = READS[c.msgtype]
            elif c.msgtype in POSE_TYPES:
                what = f"orientation ({c.msgtype.rsplit('/', 1)[-1]})"
            else:
                what = "no"
            msg = _decode(reader, first.get(id(c)), c.msgtype)
            if msg is None and id(c) in first:
                what = "no (its first message cannot be decoded)"
            elif c.msgtype == IMU_TYPE and msg is not None:
                o = msg.orientation
                if msg.orientation_covariance[0] == -1 or (o.x, o.y, o.z, o.w) == (0, 0, 0, 0):
                    what = "no (Imu without orientation)"
            row = {"topic": c.topic, "type": c.msgtype.replace("/msg/", "/"), "count": int(t.size),
                   "rate_hz": rate, "duration_s": duration, "ingest": what}
            if c.msgtype == JOINT_STATE_TYPE and msg is not None:
                row["joints"] = list(msg.name)
                row["ingest"] = f"{what}: {', '.join(row['joints'][:8])}" + (" ..." if len(row["joints"]) > 8 else "")
            topics.append(row)
        return {"topics": topics, "duration_s": reader.duration / 1e9 if reader.connections else 0.0}
    finally:
        reader.close()


def _decode(reader, raw: bytes | None, msgtype: str):
    """A deserialised message, or None when there is none or it cannot be decoded."""
    if raw is None:
        return None
    try:
        return reader.deserialize(raw, msgtype)
    except Exception:  # a corrupt message: reported in the topic's row
        return None
