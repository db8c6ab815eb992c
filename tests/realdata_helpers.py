"""Demonstrations built straight from real JointState bags with rosbags (independent of ingest)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gesturecli.demonstration import Demonstration

KUKA_BAG = ("jointstate", "kuka_honeypot_test.bag")
KUKA_JOINTS = tuple(f"lwr_arm_{i}_joint" for i in range(7))
ROS2_BAG = ("rosbag2-jointstate", "ats_ros2bag_ats_2025-12-02_12-44-28")


def joint_state_demo(path: Path, topic: str | None = None, gesture: str = "") -> Demonstration:
    """Every JointState message of a bag (one topic) as a demonstration with the bag's joint names.

    Time is the header stamp, from the first message.
    """
    from rosbags.highlevel import AnyReader

    with AnyReader([Path(path)]) as reader:
        conns = [c for c in reader.connections if c.msgtype == "sensor_msgs/msg/JointState"
                 and (topic is None or c.topic == topic)]
        stamps, rows, names = [], [], None
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            names = tuple(msg.name)
            stamps.append(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec)
            rows.append(np.asarray(msg.position, dtype=float))
    t = np.asarray(stamps)
    return Demonstration(t - t[0], np.vstack(rows), names, np.ones(len(names), dtype=bool),
                         modality="kinesthetic", gesture=gesture, source=str(path))
