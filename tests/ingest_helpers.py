"""Fixtures for the ingest tests: synthetic recordings written as MT Manager files, bags, CSV."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from gesturecli.ingest import joint_angles as kin
from gesturecli.ingest.skeleton import load_skeleton
from gesturecli.joints import ROBOT_JOINTS

SKELETON = load_skeleton("default")
#: A sensor id per segment, as MT Manager names them.
SENSOR_IDS = {seg: f"00B4{i:04X}" for i, seg in enumerate(SKELETON.used_segments, start=0x21A0)}


def gesture_angles(n: int, still: int = 20, seed: int = 0) -> np.ndarray:
    """Joint angles (n, 16): ``still`` neutral frames, a smooth gesture, still at the end."""
    rng = np.random.default_rng(seed)
    s = np.clip((np.arange(n) - still) / max(n - 2 * still, 1), 0, 1)[:, None]
    amp = rng.uniform(-0.9, 0.9, 16)
    for name in ("l_elbow_flexion", "r_elbow_flexion"):  # elbows bend one way, enough to give the heading
        amp[ROBOT_JOINTS.index(name)] = 0.5 + 0.4 * abs(amp[ROBOT_JOINTS.index(name)])
    freq = rng.uniform(0.5, 1.5, 16)
    return amp * np.sin(np.pi * s) ** 2 * (0.7 + 0.3 * np.sin(2 * np.pi * freq * s))


def sensor_recording(theta: np.ndarray, seed: int = 0, heading: float = 0.0) -> dict[str, Rotation]:
    """Sensor orientations (segment -> Rotation) of sensors mounted at random on each segment."""
    rng = np.random.default_rng(seed + 100)
    segs = kin.segment_orientations_from_joint_angles(theta, SKELETON,
                                                      heading=Rotation.from_euler("z", heading))
    offsets = {s: Rotation.random(random_state=int(rng.integers(1 << 30))) for s in SKELETON.used_segments}
    return kin.sensor_orientations_from_segments(segs, offsets)


def write_mtmanager(path: Path, rot: Rotation, counter: np.ndarray, *, device: str = "00B421AF",
                    sep: str = "\t", kind: str = "quat", rate: float | None = 100.0,
                    fmt: str = "%.17g") -> Path:
    """An MT Manager export of one sensor (PacketCounter + orientation columns)."""
    lines = ["// General information: ", "//  MT Manager version: 2022.2.0 ",
             "// Device information: ", f"//  DeviceId: {device}"]
    if rate:
        lines.append(f"// Update Rate: {rate:.1f}Hz")
    lines.append("// Coordinate system: ENU")
    if kind == "quat":
        cols = ["Quat_q0", "Quat_q1", "Quat_q2", "Quat_q3"]
        q = rot.as_quat()
        values = q[:, [3, 0, 1, 2]]
    elif kind == "mat":
        cols = [f"Mat[{i}][{j}]" for j in (1, 2, 3) for i in (1, 2, 3)]
        values = rot.as_matrix().transpose(0, 2, 1).reshape(-1, 9)  # column by column
    else:
        cols = ["Roll", "Pitch", "Yaw"]
        values = rot.as_euler("ZYX", degrees=True)[:, ::-1]
    lines.append(sep.join(["PacketCounter", "SampleTimeFine", "Acc_X", *cols]))
    for c, row in zip(counter, values):
        cells = [f"{int(c) % 65536:05d}", "", "9.81"] + [fmt % v for v in row]
        lines.append(sep.join(cells))
    path.write_text("\n".join(lines) + "\n")
    return path


def write_mtmanager_set(folder: Path, theta: np.ndarray, *, seed: int = 0, start: int = 1000,
                        names: str = "id", **kw) -> list[Path]:
    """One MT Manager file per segment; named by sensor id (``names='id'``) or by segment."""
    folder.mkdir(parents=True, exist_ok=True)
    sensors = sensor_recording(theta, seed)
    counter = start + np.arange(theta.shape[0])
    paths = []
    for seg, rot in sensors.items():
        stem = f"trial-000_{SENSOR_IDS[seg]}" if names == "id" else f"trial_{seg}"
        paths.append(write_mtmanager(folder / f"{stem}.txt", rot, counter, device=SENSOR_IDS[seg], **kw))
    return paths


def mapping_toml(path: Path) -> Path:
    """A skeleton extending the default with the sensor ids of :data:`SENSOR_IDS`."""
    rows = "\n".join(f'"{sid}" = "{seg}"' for seg, sid in SENSOR_IDS.items())
    path.write_text(f'extends = "default"\nname = "lab"\n[sensors]\n{rows}\n')
    return path


def _typestore(ros2: bool):
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE if ros2 else Stores.ROS1_NOETIC)


def imu_message(ts, sec: int, nsec: int, frame: str, quat_xyzw, cov0: float = 0.01):
    Imu = ts.types["sensor_msgs/msg/Imu"]
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    Quaternion = ts.types["geometry_msgs/msg/Quaternion"]
    Vector3 = ts.types["geometry_msgs/msg/Vector3"]
    cov = np.zeros(9)
    cov[0] = cov0
    kwargs = {"stamp": Time(sec=sec, nanosec=nsec), "frame_id": frame}
    if "seq" in Header.__dataclass_fields__:
        kwargs["seq"] = 0
    x, y, z, w = (float(v) for v in quat_xyzw)
    return Imu(header=Header(**kwargs), orientation=Quaternion(x=x, y=y, z=z, w=w),
               orientation_covariance=cov, angular_velocity=Vector3(x=0.0, y=0.0, z=0.0),
               angular_velocity_covariance=np.zeros(9), linear_acceleration=Vector3(x=0.0, y=0.0, z=9.81),
               linear_acceleration_covariance=np.zeros(9))


class BagWriter:
    """A ROS 1 bag or ROS 2 bag (sqlite3 or mcap) written with rosbags' writers."""

    def __init__(self, path: Path, ros2: bool = True, storage: str = "sqlite3") -> None:
        self.ros2 = ros2
        self.ts = _typestore(ros2)
        if ros2:
            from rosbags.rosbag2 import StoragePlugin, Writer

            plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
            self.writer = Writer(path, version=9, storage_plugin=plugin)
        else:
            from rosbags.rosbag1 import Writer

            self.writer = Writer(path)
        self.writer.open()
        self.conns: dict[str, object] = {}

    def write(self, topic: str, msgtype: str, msg, t_ns: int) -> None:
        if topic not in self.conns:
            self.conns[topic] = self.writer.add_connection(topic, msgtype, typestore=self.ts)
        raw = (self.ts.serialize_cdr(msg, msgtype) if self.ros2 else self.ts.serialize_ros1(msg, msgtype))
        self.writer.write(self.conns[topic], t_ns, raw)

    def close(self) -> None:
        self.writer.close()


def write_imu_bag(path: Path, streams: dict[str, tuple[np.ndarray, np.ndarray]], *, ros2: bool = True,
                  storage: str = "sqlite3", frame_ids: dict[str, str] | None = None,
                  t0: float = 1_700_000_000.0, cov0: float = 0.01) -> Path:
    """An Imu bag: topic -> (time (T,), quaternions xyzw (T, 4)), messages in time order."""
    bag = BagWriter(path, ros2=ros2, storage=storage)
    events = []
    for topic, (t, q) in streams.items():
        frame = (frame_ids or {}).get(topic, topic.strip("/").replace("/", "_"))
        for ti, qi in zip(t, q):
            events.append((ti, topic, frame, qi))
    events.sort(key=lambda e: e[0])
    for ti, topic, frame, qi in events:
        ns = int(t0 * 1e9) + int(round(ti * 1e9))
        msg = imu_message(bag.ts, ns // 1_000_000_000, ns % 1_000_000_000, frame, qi, cov0)
        bag.write(topic, "sensor_msgs/msg/Imu", msg, ns)
    bag.close()
    return path


def write_segment_bag(path: Path, theta: np.ndarray, rate: float = 100.0, seed: int = 0, **kw) -> Path:
    """An Imu bag with one topic /imu/<segment> per segment of the default skeleton."""
    sensors = sensor_recording(theta, seed)
    t = np.arange(theta.shape[0]) / rate
    return write_imu_bag(path, {f"/imu/{seg}": (t, rot.as_quat()) for seg, rot in sensors.items()}, **kw)


def write_joint_bag(path: Path, time: np.ndarray, angles: dict[str, np.ndarray], *, ros2: bool = True,
                    t0: float = 1_700_000_000.0) -> Path:
    """A sensor_msgs/JointState bag on /joint_states with the given joints."""
    bag = BagWriter(path, ros2=ros2)
    JointState = bag.ts.types["sensor_msgs/msg/JointState"]
    Header = bag.ts.types["std_msgs/msg/Header"]
    Time = bag.ts.types["builtin_interfaces/msg/Time"]
    names = list(angles)
    for k, ti in enumerate(time):
        ns = int(t0 * 1e9) + int(round(ti * 1e9))
        kwargs = {"stamp": Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000), "frame_id": ""}
        if "seq" in Header.__dataclass_fields__:
            kwargs["seq"] = k
        msg = JointState(header=Header(**kwargs), name=names,
                         position=np.array([angles[n][k] for n in names], dtype=float),
                         velocity=np.zeros(0), effort=np.zeros(0))
        bag.write("/joint_states", "sensor_msgs/msg/JointState", msg, ns)
    bag.close()
    return path


def write_orientation_csv(path: Path, time: np.ndarray, sensors: dict[str, Rotation],
                          style: str = "q") -> Path:
    """A segment-orientation CSV: time, <segment>.qw/qx/qy/qz (or .r11..r33)."""
    header = ["time"]
    blocks = [time[:, None]]
    for seg, rot in sensors.items():
        if style == "q":
            header += [f"{seg}.{c}" for c in ("qw", "qx", "qy", "qz")]
            blocks.append(rot.as_quat()[:, [3, 0, 1, 2]])
        else:
            header += [f"{seg}.r{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)]
            blocks.append(rot.as_matrix().reshape(-1, 9))
    data = np.hstack(blocks)
    lines = [",".join(header)] + [",".join(repr(float(v)) for v in row) for row in data]
    path.write_text("\n".join(lines) + "\n")
    return path


def robot_column(name: str) -> int:
    return ROBOT_JOINTS.index(name)


MVN_LABELS = {"torso": "T8", "head": "Head", "left_upper_arm": "LeftUpperArm",
              "left_forearm": "LeftForeArm", "left_hand": "LeftHand", "right_upper_arm": "RightUpperArm",
              "right_forearm": "RightForeArm", "right_hand": "RightHand"}


def write_mvnx(path: Path, labels: list[str], quats: np.ndarray, *, rate: float = 60.0,
               version: str = "4", extra_frames: tuple[str, ...] = ("identity", "tpose")) -> Path:
    """An MVNX file: segments ``labels``, frames of ``quats`` (T, n_seg, 4) scalar-last."""
    ns = 'xmlns="http://www.xsens.com/mvn/mvnx"'
    segs = "\n".join(f'      <segment label="{lab}" id="{i + 1}"><points/></segment>'
                     for i, lab in enumerate(labels))
    frames = []
    ident = " ".join(["1 0 0 0"] * len(labels))
    for kind in extra_frames:
        frames.append(f'      <frame time="0" type="{kind}"><orientation>{ident}</orientation></frame>')
    for k, q in enumerate(quats):
        text = " ".join(f"{v:.17g}" for v in q[:, [3, 0, 1, 2]].ravel())
        frames.append(f'      <frame time="{int(1000 * k / rate)}" index="{k}" tc="00:00:00:00" '
                      f'ms="{k}" type="normal">\n        <orientation>{text}</orientation>\n'
                      f'        <position>{" ".join(["0 0 0"] * len(labels))}</position>\n      </frame>')
    body = "\n".join(frames)
    path.write_text(f'<?xml version="1.0" encoding="UTF-8"?>\n<mvnx {ns} version="{version}">\n'
                    f'  <mvn version="2019.0.0"/>\n  <subject label="s" frameRate="{rate:g}" '
                    f'segmentCount="{len(labels)}">\n    <segments>\n{segs}\n    </segments>\n'
                    f'    <frames segmentCount="{len(labels)}">\n{body}\n    </frames>\n  </subject>\n</mvnx>\n')
    return path


def write_mvnx_recording(path: Path, theta: np.ndarray, rate: float = 60.0, seed: int = 0,
                         offsets: bool = False) -> Path:
    """An MVNX file of the default skeleton's segments (MVN labels) plus a Pelvis segment.

    MVN writes calibrated segment orientations; ``offsets=True`` writes sensor-like ones instead.
    """
    sensors = (sensor_recording(theta, seed) if offsets else
               {s: r for s, r in kin.segment_orientations_from_joint_angles(theta, SKELETON).items()
                if s in SKELETON.used_segments})
    labels = ["Pelvis"] + [MVN_LABELS[s] for s in sensors]
    quats = np.stack([Rotation.identity(theta.shape[0]).as_quat()] + [r.as_quat() for r in sensors.values()],
                     axis=1)
    return write_mvnx(path, labels, quats, rate=rate)


#: Columns of a DOT app export in quaternion mode (the padding of its header fields).
DOT_COLUMNS = ["PacketCounter", "SampleTimeFine", "Quat_W", "Quat_X", "Quat_Y", "Quat_Z",
               "FreeAcc_X", "FreeAcc_Y", "FreeAcc_Z", "Status"]


def padded_dot_export(path: Path, rot: Rotation, *, tag="RF-2", sync="Synced", start="2025-07-11_20:06:00_086 WEST",
                      stf0=1_000_000, rate=60, newline_at_end=False, status=True):
    """A DOT app export as the app writes it: every header field padded with commas to the
    table's width, values with 6 decimals, no line end after the last row."""
    columns = DOT_COLUMNS if status else DOT_COLUMNS[:-1]
    pad = "," * (len(columns) - 2)
    fields = [("DeviceTag", tag), ("FirmwareVersion", "2.0.2"), ("AppVersion", "2022.0.0"),
              ("SyncStatus", sync), ("OutputRate", f"{rate}Hz"), ("FilterProfile", "General"),
              ("Measurement Mode", "Sensor fusion Mode - Extended(Quaternion)")]
    if start is not None:
        fields.append(("StartTime", start))
    lines = ["sep=,"] + [f"{k}:,{v}{pad}" for k, v in fields]
    lines += ["\u00a9 Xsens Technologies B. V. 2005-2022" + pad, "," * (len(columns) - 1), ",".join(columns)]
    q = rot.as_quat()[:, [3, 0, 1, 2]]
    for k, row in enumerate(q):
        stf = stf0 + round(k * 1e6 / rate)
        acc = ",0.012000,-0.004000,0.031000" + (",0" if status else "")
        lines.append(f"{k + 1},{stf}," + ",".join(f"{v:.6f}" for v in row) + acc)
    path.write_text("\n".join(lines) + ("\n" if newline_at_end else ""), encoding="utf-8")
    return path


def motive_export(path: Path, t: np.ndarray, bodies: dict[str, Rotation], *, rotation="Quaternion", lost=(), markers=(),
                  version="1.23", space="Global", rate=None, fmt="{:.6f}"):
    """A Motive 1.2x CSV export: rigid bodies (Rotation then Position, Mean Marker Error), then
    ``markers`` (Position only); ``lost``: (body, frame) pairs left empty, as Motive does."""
    rate = rate or round(1 / (t[1] - t[0]))
    axes_r = list("XYZW") if rotation == "Quaternion" else list("XYZ")
    types, names, ids, quantity, axes = [], [], [], [], []
    for k, name in enumerate(bodies):
        cols = [("Rotation", a) for a in axes_r] + [("Position", a) for a in "XYZ"] + [("Mean Marker Error", "")]
        for q, a in cols:
            types.append("Rigid Body"), names.append(name), ids.append(str(k + 1)), quantity.append(q), axes.append(a)
    for k, name in enumerate(markers):
        for a in "XYZ":
            types.append("Marker"), names.append(name), ids.append(f"Marker{k}"), quantity.append("Position")
            axes.append(a)
    lines = [f"Format Version,{version},Take Name,wave,Take Notes,,Capture Frame Rate,{rate:.6f},Export Frame Rate,"
             f"{rate:.6f},Capture Start Time,2024-03-01 10.00.00.000 AM,Total Frames in Take,{len(t)},Total Exported "
             f"Frames,{len(t)},Rotation Type,{rotation},Length Units,Meters,Coordinate Space,{space}", "",
             ",Type," + ",".join(types), ",Name," + ",".join(names), ",ID," + ",".join(ids),
             ",," + ",".join(quantity), "Frame,Time (Seconds)," + ",".join(axes)]
    for f, ti in enumerate(t):
        cells = []
        for name, rot in bodies.items():
            r = rot[f].as_quat() if rotation == "Quaternion" else rot[f].as_euler(rotation, degrees=True)
            if rotation != "Quaternion":  # the columns are X Y Z whatever the order
                r = r[[rotation.index(a) for a in "XYZ"]]
            values = [*r, 0.1, 1.2, 0.3, 0.0004]
            cells += [""] * len(values) if (name, f) in lost else [fmt.format(v) for v in values]
        cells += ["0.5", "1.0", "0.2"] * len(markers)
        lines.append(f"{f},{ti:.6f}," + ",".join(cells))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def quiet_ingest(paths, **kw):
    """``ingest(paths, steps=0, **kw)`` with its warnings silenced (the retargeting checks)."""
    import warnings

    from gesturecli.ingest.pipeline import ingest

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ingest(paths, steps=0, **kw)


def shared_takes() -> dict[str, Path]:
    """The shared motion-capture takes the retargeting is checked on: MVNX v4, MVN Studio's BVH of
    the same take, and the PyMO (CMU names) walk; the test is skipped when the folder is absent."""
    import pytest

    from conftest import REALDATA as root

    if not root.is_dir():
        pytest.skip(f"real-data folder {root} is absent")
    return {"mvnx": root / "mvnx" / "test_mocap.mvnx", "mvn_bvh": root / "bvh" / "mvn_test_mocap.bvh",
            "pymo": root / "bvh" / "pymo_AV_8Walk_Meredith_HVHA_Rep1.bvh"}


def ingest_mounted_person(path: Path, segs: dict, rng, **kw):
    """A synthetic person's segment orientations through ingest, each sensor mounted at random.

    Every segment's sensor is turned by a random rotation (drawn from ``rng``), the torso's about
    its x axis only so that x still points forward (``heading="torso:x"``); the sensors are written
    as an orientation CSV at 100 Hz to ``path`` and ingested at their native rate, calibrated on
    their first 40 frames (the neutral pose). ``kw`` goes to :func:`quiet_ingest` (``robot=``).
    """
    n = len(next(iter(segs.values())))
    mounts = {k: Rotation.random(random_state=int(rng.integers(1 << 30))) for k in segs}
    mounts["torso"] = Rotation.from_euler("x", rng.uniform(-np.pi, np.pi))  # its x axis points forward
    sensors = {k: segs[k] * mounts[k].inv() for k in segs}
    csv = write_orientation_csv(path, np.arange(n) / 100.0, sensors)
    return quiet_ingest([csv], calibration_frames=40, heading="torso:x", **kw).demonstration
