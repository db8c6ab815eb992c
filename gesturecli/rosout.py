"""Reproductions for the robot stack: ROS 1 bags and ROS 2 bag folders, written with rosbags.

``gesturecli reproduce MODEL -o traj.bag`` (ROS 1) or ``-o traj/`` (ROS 2, mcap or sqlite3
storage) writes two topics (``docs/formats.md#trajectory-bags``):

* ``/joint_trajectory``: one ``trajectory_msgs/JointTrajectory`` with every point of the
  reproduction: positions (the GMR mean, eq. 4-6), velocities (its time derivative),
  accelerations (when given), ``time_from_start``; ``header.stamp`` is zero ("start when
  received").
* ``/joint_states``: one ``sensor_msgs/JointState`` per point at the trajectory's rate, stamped
  ``start + time``, with positions and velocities.

Both carry the model's joint names. The bag is written under a temporary name beside the target
and renamed into place, so a failed write leaves nothing behind. rosbags is imported on first use.
"""

from __future__ import annotations

import os
import time as _time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gesturecli.errors import DataError, OutputError

TRAJECTORY_TOPIC = "/joint_trajectory"
STATES_TOPIC = "/joint_states"
ROS2_STORAGES = ("mcap", "sqlite3")
#: rosbag2 metadata version written (rosbags writes 8 or 9; 8 is read by ROS 2 Iron and later).
ROS2_BAG_VERSION = 8


@dataclass(frozen=True)
class BagTrajectory:
    """A reproduction ready for a bag.

    Attributes
    ----------
    time : ndarray, shape (T,)
        Seconds from the start, increasing.
    joint_names : tuple of str, length n
    positions : ndarray, shape (T, n)
        rad.
    velocities : ndarray, shape (T, n)
        rad/s.
    accelerations : ndarray, shape (T, n), optional
        rad/s^2; the points' ``accelerations`` are empty without them.
    """

    time: np.ndarray
    joint_names: tuple[str, ...]
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray | None = None


def bag_kind(path: str | Path, storage: str | None = None) -> str | None:
    """``"ros1"`` for ``*.bag``, ``"ros2"`` for a folder path (trailing ``/``) or a storage choice, else ``None``.

    Raises
    ------
    OutputError
        A storage choice with a ``.bag`` file or another file suffix, or an unknown storage.
    """
    text = str(path)
    p = Path(path)
    if storage is not None and storage not in ROS2_STORAGES:
        raise OutputError(f"--ros2-storage must be one of {', '.join(ROS2_STORAGES)}, got {storage!r}")
    if p.suffix.lower() == ".bag":
        if storage is not None:
            raise OutputError(f"cannot write {p}: a .bag file is a ROS 1 bag; --ros2-storage needs "
                              "a folder path (e.g. traj/)")
        return "ros1"
    if text.endswith(("/", "\\")) or (storage is not None and not p.suffix):
        return "ros2"
    if storage is not None:
        raise OutputError(f"cannot write a ROS 2 bag to {p}: give a folder path without suffix (e.g. traj/)")
    return None


#: What a bag writer adds to the bag's name for the files it makes (ROS 2: ``NAME/NAME.mcap``, and
#: sqlite3's ``NAME/NAME.db3-journal``).
_BAG_SUFFIXES = {"ros1": "", "mcap": ".mcap", "sqlite3": ".db3-journal"}
#: The longest path sqlite3's unix file system layer opens (``mxPathname``).
SQLITE_MAX_PATHNAME = 512


def check_bag_output(path: str | Path, kind: str, storage: str = "mcap") -> None:
    """Refuse early a bag output that cannot be written (missing folder, an existing ROS 2 folder,
    a name too long for the files the writer makes from it)."""
    p = Path(str(path).rstrip("/\\") or ".")
    folder = p.parent if str(p.parent) else Path(".")
    suffix = _BAG_SUFFIXES["ros1" if kind == "ros1" else storage]
    try:
        limit = int(os.pathconf(folder, "PC_NAME_MAX"))
    except (OSError, ValueError):
        limit = 255
    if len(os.fsencode(p.name + suffix)) > limit:
        raise OutputError(f"cannot write {p}: file name longer than {limit - len(suffix)} bytes"
                          + (f" (the bag's {p.name[:8]}...{suffix} file must fit {limit})" if suffix else ""))
    if storage == "sqlite3" and kind == "ros2":
        from gesturecli.fileio import temp_name

        staged = Path(os.path.abspath(folder)) / temp_name(p, ".d") / p.name / f"{p.name}{suffix}"
        if len(os.fsencode(staged)) > SQLITE_MAX_PATHNAME:
            raise OutputError(f"cannot write {p}: sqlite3 opens paths of at most {SQLITE_MAX_PATHNAME} bytes, "
                              f"and the bag's database would be at {len(os.fsencode(staged))} while written; "
                              "give a shorter name or --ros2-storage mcap")
    if not folder.is_dir():
        raise OutputError(f"cannot write {p}: folder {folder} does not exist")
    if kind == "ros2" and p.exists():
        raise OutputError(f"cannot write the ROS 2 bag {p}: it exists; remove it or give a new folder")
    if kind == "ros1" and p.is_dir():
        raise OutputError(f"cannot write {p}: it is a folder")


#: The last second a ROS time stamp holds (``builtin_interfaces/Time.sec`` and durations: int32).
ROS_MAX_SECONDS = 2**31 - 1


def _bag_start(start_ns: int | None, seconds: float) -> int:
    """The ROS time of a bag's first point (ns; default now), refusing a trajectory of ``seconds``
    whose time stamps would pass :data:`ROS_MAX_SECONDS` (a model lasting 1e308 s)."""
    start = int(_time.time_ns() if start_ns is None else start_ns)
    room = ROS_MAX_SECONDS - start / 1e9
    if not seconds < room:
        raise DataError(f"the trajectory lasts {seconds:.3g} s: a ROS bag's time stamps (signed 32-bit "
                        f"seconds) end {room:.3g} s after its start")
    return start


def _stamp(ns: int):
    return divmod(int(ns), 1_000_000_000)


def _checked_time(traj: BagTrajectory) -> np.ndarray:
    """The trajectory's times, refused unless increasing and matching the arrays' shapes."""
    t = np.asarray(traj.time, dtype=float)
    if t.ndim != 1 or t.shape[0] < 1 or np.any(np.diff(t) <= 0):
        raise DataError("a trajectory bag needs increasing times")
    if traj.positions.shape != (t.shape[0], len(traj.joint_names)) or \
            traj.velocities.shape != traj.positions.shape or \
            (traj.accelerations is not None and traj.accelerations.shape != traj.positions.shape):
        raise DataError("positions, velocities and accelerations must have shape (T, n_joints)")
    return t


def write_bag(traj: BagTrajectory, path: str | Path, kind: str, storage: str = "mcap",
              start_ns: int | None = None) -> Path:
    """Write a reproduction as a ROS 1 bag or a ROS 2 bag folder.

    Parameters
    ----------
    traj : BagTrajectory
    path : str or Path
        ``*.bag`` (ROS 1) or a folder (ROS 2).
    kind : {"ros1", "ros2"}
    storage : {"mcap", "sqlite3"}
        ROS 2 storage plugin.
    start_ns : int, optional
        ROS time of the first point, nanoseconds (default: now).

    Returns
    -------
    Path
        The bag written.
    """
    from rosbags.typesys import Stores, get_typestore

    t = _checked_time(traj)
    start = _bag_start(start_ns, float(t[-1] - t[0]))
    offsets = np.rint((t - t[0]) * 1e9).astype(np.int64)
    ros1 = kind == "ros1"
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    types = store.types
    Time, Duration = types["builtin_interfaces/msg/Time"], types["builtin_interfaces/msg/Duration"]

    def header(ns: int, seq: int):
        sec, nsec = _stamp(ns)
        extra = {"seq": seq} if ros1 else {}
        return types["std_msgs/msg/Header"](stamp=Time(sec=sec, nanosec=nsec), frame_id="", **extra)

    empty = np.zeros(0, dtype=np.float64)
    names = [str(n) for n in traj.joint_names]
    points = [
        types["trajectory_msgs/msg/JointTrajectoryPoint"](
            positions=np.ascontiguousarray(traj.positions[i], dtype=np.float64),
            velocities=np.ascontiguousarray(traj.velocities[i], dtype=np.float64),
            accelerations=empty if traj.accelerations is None else
            np.ascontiguousarray(traj.accelerations[i], dtype=np.float64), effort=empty,
            time_from_start=Duration(*_stamp(offsets[i])))
        for i in range(t.shape[0])
    ]
    trajectory = types["trajectory_msgs/msg/JointTrajectory"](header=header(0, 0), joint_names=names,
                                                               points=points)
    serialize = store.serialize_ros1 if ros1 else store.serialize_cdr
    target = Path(str(path).rstrip("/\\"))
    check_bag_output(target, kind, storage)
    from gesturecli.fileio import atomic_entry

    # a fresh path beside the target, renamed over it with the command's other outputs
    with atomic_entry(target) as tmp:
        if ros1:
            from rosbags.rosbag1 import Writer

            writer = Writer(tmp)
        else:
            from rosbags.rosbag2 import StoragePlugin, Writer

            plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
            writer = Writer(tmp, version=ROS2_BAG_VERSION, storage_plugin=plugin)
        with writer:
            c_traj = writer.add_connection(TRAJECTORY_TOPIC, trajectory.__msgtype__, typestore=store)
            c_state = writer.add_connection(STATES_TOPIC, "sensor_msgs/msg/JointState", typestore=store)
            writer.write(c_traj, start, serialize(trajectory, trajectory.__msgtype__))
            for i in range(t.shape[0]):
                ns = start + int(offsets[i])
                msg = types["sensor_msgs/msg/JointState"](
                    header=header(ns, i), name=names,
                    position=np.ascontiguousarray(traj.positions[i], dtype=np.float64),
                    velocity=np.ascontiguousarray(traj.velocities[i], dtype=np.float64), effort=empty)
                writer.write(c_state, ns, serialize(msg, msg.__msgtype__))
    return target
