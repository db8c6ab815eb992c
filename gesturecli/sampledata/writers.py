"""Writing simulated recordings in the formats real set-ups produce.

* :func:`write_imu_bag` - a ROS 2 bag (MCAP storage, zstd chunks, one
  folder) or a ROS 1 bag of ``sensor_msgs/Imu``, one topic per sensor;
* :func:`write_xsens_exports` - Xsens MT Manager 2022 ASCII exports, one
  ``.txt`` file per sensor, tab separated, ``// `` header lines,
  ``PacketCounter``, ``SampleTimeFine`` and ``Quat_q0..q3`` (scalar first);
* :func:`write_joint_state_bag` - ``sensor_msgs/JointState`` at the encoder
  rate, in a ROS 1 bag (bz2 chunks) or a ROS 2 bag (MCAP, zstd).

Bags are written with rosbags' writers and typestores. Everything written is
a function of the arguments only (timestamps come from the caller, no clock
is read), so the same recording gives the same bytes. Outputs are written to
a temporary name beside the target and renamed into place.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path

import numpy as np

from gesturecli.fileio import atomic_entry

#: Version strings written in the Xsens export headers (those of MT Manager 2022.2).
XSENS_HEADER = (
    "// General information: ",
    "//  MT Manager version: 2022.2.0 ",
    "//  XDA version: 2022.2.0 build 7381 rev 124627 built on 2023-07-19",
    "// Device information: ",
    "//  DeviceId: {device_id}",
    "//  ProductCode: MTW2-3A7G6",
    "//  Firmware Version: 4.4.0",
    "//  Hardware Version: 1.1.0",
    "// Device settings: ",
    "//  Filter Profile: human(46.1)",
    "//  Option Flags: Orientation Smoother Disabled, Position/Velocity Smoother Disabled, "
    "Continuous Zero Rotation Update Disabled, AHS Disabled, ICC Disabled",
    "// Coordinate system: ENU",
)
#: Xsens SampleTimeFine ticks per second.
XSENS_TICKS = 10_000


def _split_ns(t_ns: int) -> tuple[int, int]:
    return int(t_ns // 1_000_000_000), int(t_ns % 1_000_000_000)


def stamps_ns(start_ns: int, time: np.ndarray) -> np.ndarray:
    """Integer nanosecond timestamps ``start_ns + round(time * 1e9)``."""
    return start_ns + np.round(np.asarray(time, dtype=float) * 1e9).astype(np.int64)


def float32_quaternions(quat: np.ndarray) -> np.ndarray:
    """Quaternions as a sensor outputs them: single precision, then widened to float64."""
    return np.asarray(quat, dtype=np.float32).astype(np.float64)


@contextlib.contextmanager
def _bag_writer(path: Path, ros: int) -> Iterator[tuple[object, object]]:
    """An open rosbags writer (ROS 1: bz2 chunks; ROS 2: MCAP, zstd chunks) and its typestore."""
    from rosbags.typesys import Stores, get_typestore

    if ros == 1:
        from rosbags.rosbag1 import Writer

        writer = Writer(path)
        writer.set_compression(Writer.CompressionFormat.BZ2)
        typestore = get_typestore(Stores.ROS1_NOETIC)
    elif ros == 2:
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

        writer = Writer(path, version=Writer.VERSION_LATEST, storage_plugin=StoragePlugin.MCAP)
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        typestore = get_typestore(Stores.ROS2_HUMBLE)
    else:
        raise ValueError(f"ros must be 1 or 2, got {ros}")
    with writer:
        yield writer, typestore


def _serialize(typestore, ros: int):
    return typestore.serialize_ros1 if ros == 1 else typestore.serialize_cdr


def _header(typestore, ros: int, t_ns: int, frame_id: str, seq: int):
    types = typestore.types
    sec, nsec = _split_ns(t_ns)
    stamp = types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
    if ros == 1:
        return types["std_msgs/msg/Header"](seq=seq, stamp=stamp, frame_id=frame_id)
    return types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)


def write_imu_bag(path: str | Path, time: np.ndarray, quat: Mapping[str, np.ndarray], *,
                  start_ns: int, topics: Mapping[str, str], frame_ids: Mapping[str, str],
                  noise_deg: float, ros: int = 2) -> Path:
    """Write orientation streams as ``sensor_msgs/Imu`` messages, one topic per sensor.

    Each message carries the orientation (x, y, z, w; single precision, as
    the sensor gives it) with ``orientation_covariance`` the diagonal
    ``noise^2`` (rad^2); angular velocity and linear acceleration are not
    provided (their covariance's element 0 is -1, the ``sensor_msgs/Imu``
    convention). The header stamp and the bag time of sample i of every
    sensor are ``start_ns + time[i]``; messages are written in time order.

    Parameters
    ----------
    path : str or Path
        ROS 2: the bag folder (``metadata.yaml`` and one ``.mcap``);
        ROS 1: the ``.bag`` file. Replaced if it exists.
    time : ndarray, shape (T,)
        Seconds from the first sample.
    quat : mapping of str to ndarray, shape (T, 4)
        Sensor key -> scalar-last quaternions.
    start_ns : int
        Time of the first sample, nanoseconds since the epoch.
    topics, frame_ids : mapping of str to str
        Sensor key -> topic name, -> header frame_id.
    noise_deg : float
        Orientation precision put in the covariance (degrees).
    ros : int
        1 or 2.

    Returns
    -------
    Path
    """
    path = Path(path)
    keys = list(quat)
    stamps = stamps_ns(start_ns, time)
    var = float(np.deg2rad(noise_deg)) ** 2
    orient_cov = np.diag([var, var, var]).ravel()
    absent = np.zeros(9)
    absent[0] = -1.0
    q32 = {k: float32_quaternions(quat[k]) for k in keys}
    with atomic_entry(path) as tmp, _bag_writer(tmp, ros) as (writer, typestore):
        types = typestore.types
        imu_type = "sensor_msgs/msg/Imu"
        conns = {k: writer.add_connection(topics[k], imu_type, typestore=typestore) for k in keys}
        serialize = _serialize(typestore, ros)
        zero = types["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
        quaternion = types["geometry_msgs/msg/Quaternion"]
        for i, t_ns in enumerate(stamps):
            for k in keys:
                x, y, z, w = q32[k][i]
                msg = types[imu_type](
                    header=_header(typestore, ros, int(t_ns), frame_ids[k], i),
                    orientation=quaternion(x=x, y=y, z=z, w=w),
                    orientation_covariance=orient_cov,
                    angular_velocity=zero, angular_velocity_covariance=absent,
                    linear_acceleration=zero, linear_acceleration_covariance=absent,
                )
                writer.write(conns[k], int(t_ns), serialize(msg, imu_type))
    return path


def write_joint_state_bag(path: str | Path, time: np.ndarray, position: np.ndarray,
                          names: Sequence[str], *, start_ns: int, topic: str = "/joint_states",
                          ros: int = 1) -> Path:
    """Write joint encoder readings as ``sensor_msgs/JointState`` messages on one topic.

    One message per sample with every joint's name and position; velocity
    and effort are empty (position-only encoders).

    Parameters
    ----------
    path : str or Path
        ROS 1: the ``.bag`` file; ROS 2: the bag folder. Replaced if it exists.
    time : ndarray, shape (T,)
    position : ndarray, shape (T, n)
        Radians.
    names : sequence of str, length n
    start_ns : int
    topic : str
    ros : int
        1 or 2.

    Returns
    -------
    Path
        The bag written: the ``.bag`` file or the bag folder.
    """
    path = Path(path)
    stamps = stamps_ns(start_ns, time)
    names = [str(n) for n in names]
    position = np.asarray(position, dtype=float)
    empty = np.zeros(0)
    with atomic_entry(path) as tmp, _bag_writer(tmp, ros) as (writer, typestore):
        msgtype = "sensor_msgs/msg/JointState"
        conn = writer.add_connection(topic, msgtype, typestore=typestore)
        serialize = _serialize(typestore, ros)
        js = typestore.types[msgtype]
        for i, t_ns in enumerate(stamps):
            msg = js(header=_header(typestore, ros, int(t_ns), "", i), name=names,
                     position=position[i].copy(), velocity=empty, effort=empty)
            writer.write(conn, int(t_ns), serialize(msg, msgtype))
    return path


def write_xsens_exports(folder: str | Path, log_name: str, time: np.ndarray,
                        quat: Mapping[str, np.ndarray], device_ids: Mapping[str, str], *,
                        packet_start: int, sample_time_start: int) -> list[Path]:
    """Write one MT Manager 2022 ASCII export per sensor, ``MT_<log_name>_<DeviceId>.txt``, in a folder.

    The header is MT Manager's ``// `` block (device id, product code,
    filter profile, coordinate system ENU); the columns are
    ``PacketCounter`` (5 digits, wrapping at 65536), ``SampleTimeFine``
    (10 kHz ticks) and the orientation quaternion ``Quat_q0..q3`` (scalar
    first, sensor to ENU), tab separated, 6 decimals, as MT Manager exports
    them.

    Parameters
    ----------
    folder : str or Path
        The folder of the recording, created (or replaced) with just these files.
    log_name : str
        The recording's name (``MT_<log_name>_<id>.txt``).
    time : ndarray, shape (T,)
        Seconds from the first sample.
    quat : mapping of str to ndarray, shape (T, 4)
        Sensor key -> scalar-last quaternions.
    device_ids : mapping of str to str
        Sensor key -> 8-hex-digit Xsens DeviceId.
    packet_start, sample_time_start : int
        PacketCounter and SampleTimeFine of the first sample.

    Returns
    -------
    list of Path
        The files, in ``quat`` order.
    """
    folder = Path(folder)
    ticks = sample_time_start + np.round(np.asarray(time, dtype=float) * XSENS_TICKS).astype(np.int64)
    counter = (packet_start + np.arange(len(ticks))) % 65536
    names = []
    with atomic_entry(folder) as tmp:
        tmp.mkdir()
        for key, q in quat.items():
            device = device_ids[key]
            wxyz = float32_quaternions(q)[:, [3, 0, 1, 2]]
            lines = [h.format(device_id=device) for h in XSENS_HEADER]
            lines.append("\t".join(("PacketCounter", "SampleTimeFine", "Quat_q0", "Quat_q1", "Quat_q2",
                                    "Quat_q3")))
            for c, tick, row in zip(counter, ticks, wxyz):
                lines.append(f"{c:05d}\t{tick:d}\t" + "\t".join(f"{v:.6f}" for v in row))
            name = f"MT_{log_name}_{device}.txt"
            (tmp / name).write_text("\n".join(lines) + "\n", encoding="ascii")
            names.append(name)
    return [folder / n for n in names]
