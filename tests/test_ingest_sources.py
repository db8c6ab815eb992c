"""Issue 12 (ingest half): native joint names, renaming, mocap poses, topic choice, BVH, Xsens DOT, APDM,
OpenSense sensor maps, inspect."""

from __future__ import annotations

import math

import ingest_helpers as H
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gesturecli import storage
from gesturecli.errors import EXIT_INPUT, InputError
from gesturecli.ingest import rosbag
from gesturecli.ingest.pipeline import ingest
from gesturecli.joints import ROBOT_JOINTS

from conftest import assert_clean_error, run_cli

KUKA = ("jointstate", "kuka_honeypot_test.bag")
ROS2_JS = ("rosbag2-jointstate", "ats_ros2bag_ats_2025-12-02_12-44-28")
# One segment has no hinge to find the heading from: its angles are in the world's frame.
ONE_SEGMENT = """name = "one"
[calibration]
heading = "world"
[segments.torso]
[[joints]]
name = "waist"
proximal = "world"
distal = "torso"
dofs = [{ angle = "x", robot_joint = "roll" }, { angle = "y", robot_joint = "pitch" },
        { angle = "z", robot_joint = "yaw" }]
"""


def _bag_joint_states(path):
    """(names, times s, positions (T, n)) of a bag's first JointState topic, read with rosbags alone."""
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        conns = [c for c in reader.connections if c.msgtype == "sensor_msgs/msg/JointState"][:1]
        rows, times, names = [], [], None
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            names = list(msg.name)
            rows.append(np.asarray(msg.position, dtype=float))
            times.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
    ns = np.asarray(times, dtype=np.int64)
    return names, (ns - ns[0]) / 1e9, np.vstack(rows)


# ----------------------------------------------------------------------------- native names


def test_kuka_bag_keeps_its_joint_names(realdata):
    path = realdata.joinpath(*KUKA)
    names, t, pos = _bag_joint_states(path)
    result = ingest([path], steps=0)
    demo = result.demonstration
    assert demo.joint_names == tuple(f"lwr_arm_{i}_joint" for i in range(7)) == tuple(names)
    assert demo.recorded.all() and demo.modality == "kinesthetic"
    assert demo.n_samples == 4101 and result.native_rate == pytest.approx(100.0, rel=1e-3)
    assert demo.metadata["skeleton"].startswith("none")
    # native rate: the encoder positions themselves, on the bag's clock
    np.testing.assert_allclose(demo.angles, np.array([np.interp(demo.time, t, p) for p in pos.T]).T,
                               atol=1e-9)


def test_kuka_bag_rename_and_joint_map(realdata, tmp_path):
    path = realdata.joinpath(*KUKA)
    jm = tmp_path / "map.toml"
    jm.write_text('[joints]\nlwr_arm_0_joint = "a0"\nlwr_arm_1_joint = { joint = "a1", sign = -1, offset = 0.5 }\n'
                  "lwr_arm_6_joint = false\n")
    out = tmp_path / "k.h5"
    proc = run_cli("ingest", path, "-o", out, "--joint-map", jm, "--rename", "lwr_arm_2_joint=a2",
                   "--steps", "0")
    assert proc.returncode == 0, proc.stderr
    demo = storage.read_demonstration(out)
    assert demo.joint_names == ("a0", "a1", "a2", "lwr_arm_3_joint", "lwr_arm_4_joint", "lwr_arm_5_joint")
    plain = ingest([path], steps=0).demonstration
    np.testing.assert_allclose(demo.angles[:, 1], -plain.angles[:, 1] + 0.5, atol=1e-12)
    np.testing.assert_allclose(demo.angles[:, 0], plain.angles[:, 0], atol=1e-12)
    # renaming to robot joints gives the humanoid's 16 columns, the others unrecorded
    with pytest.warns(UserWarning, match="not robot joints"):
        demo = ingest([path], steps=0, rename=_rename({"lwr_arm_0_joint": "l_shoulder_flexion"})).demonstration
    assert demo.joint_names == ROBOT_JOINTS and demo.recorded.sum() == 1


def _rename(pairs):
    from gesturecli.ingest.jointnames import joint_rename

    return joint_rename(pairs)


def test_rename_errors(tmp_path):
    t = np.arange(0, 0.5, 0.01)
    path = H.write_joint_bag(tmp_path / "j", t, {"a": np.sin(t), "b": np.cos(t)})
    with pytest.raises(InputError, match="not in the recording"):
        ingest([path], rename=_rename({"zz": "c"}))
    with pytest.raises(InputError, match="both renamed to c"):
        _rename({"a": "c", "b": "c"})
    with pytest.raises(InputError, match="recorded twice"):
        ingest([path], rename=_rename({"a": "b"}))
    proc = run_cli("ingest", path, "-o", tmp_path / "x.h5", "--rename", "a")
    assert proc.returncode == 2 and "expected OLD=NEW" in proc.stderr  # usage (issue 29)


def test_native_names_of_a_reproduction_csv(tmp_path):
    t = np.arange(0, 1, 0.01)
    p = tmp_path / "traj.csv"
    p.write_text("# gesturecli reproduction\ntime,a0,a1,a0_std,a1_std\n"
                 + "".join(f"{x!r},{math.sin(x)!r},{math.cos(x)!r},0.1,0.2\n" for x in t.tolist()))
    with pytest.warns(UserWarning, match="a0_std, a1_std are the standard deviations"):
        demo = ingest([p], steps=0).demonstration
    assert demo.joint_names == ("a0", "a1")
    np.testing.assert_allclose(demo.angles[:, 1], np.cos(t), atol=1e-12)


def test_robot_joint_names_keep_the_humanoid_columns(tmp_path):
    t = np.arange(0, 0.5, 0.01)
    path = H.write_joint_bag(tmp_path / "j", t, {"l_elbow_flexion": np.sin(t), "other": np.cos(t)})
    with pytest.warns(UserWarning, match="other"):
        demo = ingest([path], steps=0).demonstration
    assert demo.joint_names == ROBOT_JOINTS and demo.recorded.sum() == 1
    np.testing.assert_allclose(demo.angles[:, ROBOT_JOINTS.index("l_elbow_flexion")], np.sin(t), atol=1e-12)


def test_ros2_bag_with_foreign_types_and_topic_choice(realdata, tmp_path):
    path = realdata.joinpath(*ROS2_JS)
    # the same joint names on three JointState topics: ingest asks which
    proc = run_cli("ingest", path, "-o", tmp_path / "a.h5")
    assert_clean_error(proc, EXIT_INPUT)
    assert "--topic" in proc.stderr and "/servo/out/state (124 messages)" in proc.stderr
    out = tmp_path / "s.h5"
    proc = run_cli("ingest", path, "-o", out, "--topic", "/servo/out/state", "--steps", "0")
    assert proc.returncode == 0, proc.stderr
    demo = storage.read_demonstration(out)
    assert demo.joint_names == ("q0", "q1", "q2") and demo.n_samples == 124
    proc = run_cli("ingest", path, "-o", out, "--topic", "/fmu/out/vehicle_status_v1")
    assert_clean_error(proc, EXIT_INPUT)
    assert "not a type ingest reads" in proc.stderr
    proc = run_cli("ingest", path, "-o", out, "--topic", "/nope")
    assert_clean_error(proc, EXIT_INPUT)


# ----------------------------------------------------------------------------- poses


def _write_pose_bag(path, t, bodies: dict[str, Rotation], ros2: bool = True):
    """/tf (TFMessage, one transform per body per message; ROS 1: TransformStamped on /vicon/<body>)
    and the first body again as PoseStamped on /body0/pose."""
    bag = H.BagWriter(path, ros2=ros2)
    ts = bag.ts
    T = ts.types
    names = list(bodies)

    def header(ns, frame):
        kw = {"stamp": T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9), "frame_id": frame}
        if "seq" in T["std_msgs/msg/Header"].__dataclass_fields__:
            kw["seq"] = 0
        return T["std_msgs/msg/Header"](**kw)

    def quat(q):
        return T["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))

    for k, ti in enumerate(t):
        ns = 1_700_000_000 * 10**9 + int(round(ti * 1e9))
        transforms = [T["geometry_msgs/msg/TransformStamped"](
            header=header(ns, "world"), child_frame_id=n,
            transform=T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                rotation=quat(bodies[n][k].as_quat())))
            for n in names]
        if ros2:
            bag.write("/tf", "tf2_msgs/msg/TFMessage", T["tf2_msgs/msg/TFMessage"](transforms=transforms), ns)
        else:  # the ROS 1 type store has no tf2_msgs
            for n, tr in zip(names, transforms):
                bag.write(f"/vicon/{n}", "geometry_msgs/msg/TransformStamped", tr, ns)
        origin = T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0)
        pose = T["geometry_msgs/msg/PoseStamped"](header=header(ns, "world"), pose=T["geometry_msgs/msg/Pose"](
            position=origin, orientation=quat(bodies[names[0]][k].as_quat())))
        bag.write("/body0/pose", "geometry_msgs/msg/PoseStamped", pose, ns)
    bag.close()
    return path


@pytest.mark.parametrize("ros2", [True, False])
def test_pose_bag_streams(tmp_path, ros2):
    t = np.arange(0, 1, 0.01)
    bodies = {"torso_rb": Rotation.from_euler("z", 0.8 * t[:, None]),
              "head_rb": Rotation.from_euler("y", 0.3 * t[:, None])}
    path = _write_pose_bag(tmp_path / ("b" if ros2 else "b.bag"), t, bodies, ros2=ros2)
    streams = {s.name: s for s in rosbag.read_bag(path)}
    if not ros2:
        streams = {s.name.removeprefix("/vicon/"): s for s in streams.values()}
    assert set(streams) == {"torso_rb", "head_rb", "/body0/pose"}
    for name, rot in bodies.items():
        np.testing.assert_allclose(streams[name].time, t, atol=1e-9)
        assert (Rotation.from_quat(streams[name].quat) * rot.inv()).magnitude().max() < 1e-12
    assert streams["/body0/pose"].info["msgtype"] == "geometry_msgs/PoseStamped"
    assert streams["torso_rb"].aliases == (("/tf:torso_rb",) if ros2 else ("torso_rb",))


def test_pose_bag_ingests_like_imu(tmp_path):
    t = np.arange(0, 2, 0.01)
    yaw = np.where(t < 0.3, 0.0, np.sin(t - 0.3))
    mount = Rotation.from_euler("xyz", [0.3, -0.2, 1.0])
    bodies = {"torso_rb": Rotation.from_euler("z", yaw[:, None]) * mount, "x": Rotation.identity(t.size)}
    path = _write_pose_bag(tmp_path / "b", t, bodies)
    skel = tmp_path / "one.toml"
    skel.write_text(ONE_SEGMENT)
    with pytest.warns(UserWarning, match="matching no segment"):
        demo = ingest([path], skeleton=skel, steps=0, mapping={"torso_rb": "torso"}).demonstration
    assert demo.joint_names == ("roll", "pitch", "yaw")
    np.testing.assert_allclose(demo.angles[:, 2], yaw, atol=1e-9)
    np.testing.assert_allclose(demo.angles[:, :2], 0.0, atol=1e-9)


def test_vicon_transform_stamped_bag(realdata, tmp_path):
    """rbm_test.bag: TransformStamped from Vicon beside Imu topics without orientation."""
    from rosbags.highlevel import AnyReader

    path = realdata / "pose" / "rbm_test.bag"
    topic = "/vicon/t265_tracker/t265_tracker"
    with AnyReader([path]) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        msgs = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(connections=conns)]
    quat = np.array([[m.transform.rotation.x, m.transform.rotation.y, m.transform.rotation.z,
                      m.transform.rotation.w] for m in msgs])
    skel = tmp_path / "one.toml"
    skel.write_text(ONE_SEGMENT)
    with pytest.warns(UserWarning, match="carries no orientation"):
        result = ingest([path], skeleton=skel, steps=0, mapping={topic: "torso"})
    demo = result.demonstration
    assert demo.n_samples == 57 and result.native_rate == pytest.approx(50.0, rel=0.02)
    # independent: R(t) R(neutral)^T, neutral the mean of the first 10 samples (heading "world")
    rot = Rotation.from_quat(quat)
    expected = (rot * rot[:10].mean().inv()).as_euler("XYZ")
    np.testing.assert_allclose(demo.angles, np.unwrap(expected, axis=0), atol=2e-3)
    proc = run_cli("ingest", path, "-o", tmp_path / "v.h5", "--skeleton", skel, "--topic", topic,
                   "--map", f"{topic}=torso")
    assert proc.returncode == 0 and "carries no orientation" not in proc.stderr, proc.stderr


# ----------------------------------------------------------------------------- BVH

BVH_FILE = ("bvh", "pymo_AV_8Walk_Meredith_HVHA_Rep1.bvh")


def _raw_bvh(path):
    """Joint names, channel lists and motion rows, read independently with a plain split."""
    names, channels, rows, motion = [], [], [], False
    for line in path.read_text().splitlines():
        w = line.split()
        if not w:
            continue
        if motion:
            if w[0][0] in "-0123456789.":
                rows.append([float(x) for x in w])
        elif w[0] in ("ROOT", "JOINT"):
            names.append(w[1])
        elif w[0] == "CHANNELS":
            channels.append(w[2:])
        elif w[0] == "MOTION":
            motion = True
    start = np.cumsum([0] + [len(c) for c in channels])
    return names, channels, start, np.array(rows)


def _local(names, channels, start, rows, joint, frame):
    k = names.index(joint)
    rot = [(c[0], start[k] + i) for i, c in enumerate(channels[k]) if c.endswith("rotation")]
    return Rotation.from_euler("".join(a for a, _ in rot), [rows[frame, i] for _, i in rot], degrees=True)


def _close_angles(a, b, atol):
    np.testing.assert_allclose(np.angle(np.exp(1j * (np.asarray(a) - np.asarray(b)))), 0.0, atol=atol)


def test_bvh_joint_angles_against_scipy(realdata):
    from gesturecli.ingest import bvh

    path = realdata.joinpath(*BVH_FILE)
    motion = bvh.parse_bvh(path)
    assert len(motion.joints) == 23 and motion.values.shape == (1064, 6 + 3 * 22)  # ROOT + 22 JOINTs
    assert motion.frame_time == pytest.approx(0.008333)
    # Y up, X left (LeftUpLeg at +x), Z forward: x_g = Z, y_g = X, z_g = Y
    np.testing.assert_array_equal(bvh.body_axes(motion), [[0, 0, 1], [1, 0, 0], [0, 1, 0]])
    result = ingest([path], skeleton="bvh", steps=0)
    demo = result.demonstration
    assert demo.n_samples == 1064 and result.native_rate == pytest.approx(120.0, rel=1e-3)
    assert demo.metadata["calibration"].startswith("rest pose")
    names, channels, start, rows = _raw_bvh(path)
    C = Rotation.from_matrix([[0, 0, 1], [1, 0, 0], [0, 1, 0]])
    lower_left = Rotation.from_euler("x", -90, degrees=True)   # T-pose left arm (+y) turned down
    lower_right = Rotation.from_euler("x", 90, degrees=True)
    col = {n: demo.joint_names.index(n) for n in demo.joint_names}
    for frame in (0, 333, 700, 1063):
        loc = {j: _local(names, channels, start, rows, j, frame) for j in
               ("Head", "LeftShoulder", "LeftArm", "LeftForeArm", "RightForeArm")}
        neck = (C * loc["Head"] * C.inv()).as_euler("XYZ")
        _close_angles([demo.angles[frame, col[j]] for j in ("head_pan", "head_tilt", "head_roll")],
                      [neck[2], neck[1], -neck[0]], 1e-9)
        # YXZ elbows: flexion first, pronation last. The robot's chain takes the elbow's plane (its
        # forearm's direction exact): the file's channels, written to 1e-4 deg (1.7e-6 rad), leave
        # its hinges a carrying angle of that size, which moves the pronation by up to 3.4e-6 rad
        elbow = (lower_left * C * loc["LeftForeArm"] * C.inv() * lower_left.inv()).as_euler("YXZ")
        _close_angles([demo.angles[frame, col["l_elbow_flexion"]], demo.angles[frame, col["l_wrist_rotation"]]],
                      [-elbow[0], -elbow[2]], 1e-5)
        r_elbow = (lower_right * C * loc["RightForeArm"] * C.inv() * lower_right.inv()).as_euler("YXZ")
        _close_angles([demo.angles[frame, col["r_elbow_flexion"]], demo.angles[frame, col["r_wrist_rotation"]]],
                      [-r_elbow[0], r_elbow[2]], 1e-5)
        shoulder = (C * loc["LeftShoulder"] * loc["LeftArm"] * C.inv() * lower_left.inv()).as_euler("XYZ")
        _close_angles([demo.angles[frame, col[j]] for j in
                       ("l_shoulder_flexion", "l_shoulder_abduction", "l_shoulder_rotation")],
                      [-shoulder[1], shoulder[0], -shoulder[2]], 1e-5)  # its rotation: the elbow's plane
    # a walk: elbows bent forward, arms near the body
    assert 0.1 < np.median(demo.angles[:, col["l_elbow_flexion"]]) < 1.2
    assert abs(np.median(demo.angles[:, col["l_shoulder_abduction"]])) < 0.6
    assert not demo.metadata["gimbal_lock_frames"].strip("{}")  # YXZ elbows: no gimbal lock in the walk
    assert np.ptp(demo.angles[:, col["l_wrist_rotation"]]) < np.pi / 2  # and no pronation jumps


TINY_BVH = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Chest
  {
    OFFSET 0 10 0
    CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
  JOINT LeftLeg
  {
    OFFSET 2 0 0
    CHANNELS 2 Yrotation Xrotation
    End Site
    {
      OFFSET 0 -9 0
    }
  }
  JOINT RightLeg
  {
    OFFSET -2 0 0
    CHANNELS 3 Xrotation Yrotation Zrotation
    End Site
    {
      OFFSET 0 -9 0
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.1
"""


def test_bvh_channel_orders_and_truncated_last_frame(tmp_path):
    from gesturecli.ingest import bvh

    rows = [[1, 2, 3, 10, 20, 30, 0, 0, 0, 5, -40, 70, 15, 25, 1, 2, 3],
            [0, 0, 0, 0, 0, 0, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0],
            [0, 0, 0]]
    path = tmp_path / "t.bvh"
    path.write_text(TINY_BVH + "\n".join(" ".join(map(str, r)) for r in rows) + "\n")
    with pytest.warns(UserWarning) as caught:
        motion = bvh.parse_bvh(path)
    messages = [str(w.message) for w in caught]
    assert any("incomplete last frame" in m for m in messages)
    assert any("declares 3 frames, 2 read" in m for m in messages)
    assert motion.values.shape == (2, 17)
    assert [j.rotation_order for j in motion.joints] == ["ZXY", "ZXY", "YX", "XYZ"]
    hips = Rotation.from_euler("ZXY", [10, 20, 30], degrees=True)
    chest = Rotation.from_euler("ZXY", [5, -40, 70], degrees=True)
    world = motion.world_rotations()
    assert (world[1][0] * (hips * chest).inv()).magnitude() < 1e-12
    assert (motion.local_rotations(2)[0] * Rotation.from_euler("YX", [15, 25], degrees=True).inv()).magnitude() < 1e-12
    with pytest.warns(UserWarning):
        streams = {s.name: s for s in bvh.read_bvh(path)}
    assert set(streams) == {"Hips", "Chest", "LeftLeg", "RightLeg"}
    np.testing.assert_allclose(streams["Chest"].time, [0.0, 0.1])
    C = Rotation.from_matrix(bvh.body_axes(motion))
    assert (Rotation.from_quat(streams["Chest"].quat[0]) * (C * hips * chest * C.inv()).inv()).magnitude() < 1e-12


@pytest.mark.parametrize("text, match", [
    ("HIERARCHY\nROOT A\n{\n  OFFSET 0 0\n", "OFFSET needs 3 numbers"),
    ("HIERARCHY\nROOT A\n{\n  OFFSET 0 0 0\n  CHANNELS 2 Xrotation\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n0\n",
     "CHANNELS 2 must be followed"),
    ("HIERARCHY\nROOT A\n{\n  OFFSET 0 0 0\n  CHANNELS 1 Xrotation\n", "not closed"),
    ("HIERARCHY\nROOT A\n{\n  OFFSET 0 0 0\n  CHANNELS 1 Xrotation\n}\n", "no MOTION block"),
    ("HIERARCHY\nROOT A\n{\n  OFFSET 0 0 0\n  CHANNELS 1 Xrotation\n}\nMOTION\nFrames: 2\nFrame Time: 0.1\n"
     "1 2\n3\n", "line 10: 2 values, expected 1"),
])
def test_bvh_errors(tmp_path, text, match):
    from gesturecli.ingest import bvh

    path = tmp_path / "bad.bvh"
    path.write_text(text)
    with pytest.raises(InputError, match=match):
        bvh.parse_bvh(path)
    proc = run_cli("ingest", path, "-o", tmp_path / "x.h5", "--skeleton", "bvh")
    assert_clean_error(proc, EXIT_INPUT)


# ----------------------------------------------------------------------------- Xsens DOT

DOT_FILE = ("xsensdot", "kashyap_logfile_D4-22-CD-00-8C-B7.csv")


def test_xsensdot_sdk_log(realdata):
    from gesturecli.ingest import xsensdot
    from gesturecli.ingest.pipeline import detect_format

    path = realdata.joinpath(*DOT_FILE)
    assert detect_format(path) == "xsensdot"
    with pytest.warns(UserWarning) as caught:
        s = xsensdot.read_xsensdot(path)
    messages = " | ".join(str(w.message) for w in caught)
    assert "2 incomplete last row(s) dropped" in messages
    # SampleTimeFine steps of ~167 counts: 5990 Hz in microseconds against OutputRate 60: both figures given
    assert "5989.9 Hz" in messages and "OutputRate 60 Hz" in messages
    assert s.name == "D4-22-CD-00-8C-B7" and len(s) == 601 and s.info["rate_hz"] == 60.0
    lines = path.read_text(encoding="utf-8").splitlines()
    first = [float(x) for x in lines[2].split(",")]
    np.testing.assert_allclose(s.quat[0], [first[2], first[3], first[4], first[1]])  # w x y z -> x y z w
    last = [float(x) for x in lines[602].split(",")]
    assert s.time[-1] - s.time[0] == pytest.approx((last[0] - first[0]) * 1e-4)
    assert 1 / np.median(np.diff(s.time)) == pytest.approx(60.0, rel=0.01)


def _dot_app_export(path, stf, rot, *, rate="60Hz", counter=None, sync="Synced", euler=True, tag="lefthand"):
    lines = ["sep=,", f"DeviceTag:,{tag}", "FirmwareVersion:,3.0.0", "AppVersion:,2023.6.0", f"SyncStatus:,{sync}",
             f"OutputRate:,{rate}", "FilterProfile:,General", "Measurement Mode:,Sensor fusion Mode - Extended(Euler)",
             "StartTime: ,2025-07-11_20:06:00_086 WEST", "\u00a9 Movella Technologies B. V. 2005-2025", ""]
    if euler:
        lines.append("PacketCounter,SampleTimeFine,Euler_X,Euler_Y,Euler_Z,FreeAcc_X,FreeAcc_Y,FreeAcc_Z,")
        values = rot.as_euler("ZYX", degrees=True)[:, ::-1]
    else:
        lines.append("PacketCounter,SampleTimeFine,Quat_W,Quat_X,Quat_Y,Quat_Z")
        values = rot.as_quat()[:, [3, 0, 1, 2]]
    counter = np.arange(len(stf)) if counter is None else counter
    for c, t, v in zip(counter, stf, values):
        extra = ",0.1,0.2,9.8," if euler else ""
        fine = "" if t is None else int(t) % 2**32
        lines.append(f"{int(c) % 2**32},{fine}," + ",".join(f"{x:.10f}" for x in v) + extra)
    path.write_text("\n".join(lines) + "\n")
    return path


def test_xsensdot_app_export_euler_wraparound(tmp_path):
    from gesturecli.ingest import xsensdot

    n = 300
    stf = 2**32 - 100 * 16667 + np.arange(n) * 16667  # 60 Hz in microseconds, wraps after 100 samples
    rot = Rotation.from_euler("zyx", np.c_[np.linspace(0, 2, n), np.linspace(0, 0.5, n), np.zeros(n)])
    path = _dot_app_export(tmp_path / "dot_left.csv", stf, rot)
    s = xsensdot.read_xsensdot(path)
    assert s.name == "lefthand" and s.info["rate_hz"] == 60.0 and s.info["orientation"] == "euler"
    assert s.info["fields"]["SyncStatus"] == "Synced" and s.info["fields"]["StartTime"].startswith("2025-07-11_20:06")
    np.testing.assert_allclose(np.diff(s.time), 0.016667, atol=1e-9)
    assert (Rotation.from_quat(s.quat) * rot.inv()).magnitude().max() < 1e-8
    # 50 Hz of SampleTimeFine against OutputRate 60: a warning with both rates, the clock kept
    path = _dot_app_export(tmp_path / "dot_b.csv", np.arange(n) * 20000, rot, euler=False)
    with pytest.warns(UserWarning, match="gives 50 Hz but the header says OutputRate 60 Hz"):
        s = xsensdot.read_xsensdot(path)
    np.testing.assert_allclose(s.time[-1] - s.time[0], (n - 1) * 0.02)


def test_xsensdot_two_sensors_synchronised(tmp_path):
    """Two synchronised sensors, the second starting after the 32-bit SampleTimeFine wrapped."""
    from gesturecli.ingest import xsensdot
    from gesturecli.ingest.pipeline import read_inputs

    n = 240
    base = 2**32 - 60 * 16667
    yaw = np.where(np.arange(n) < 30, 0.0, 0.5 * np.sin(np.arange(n) / 40.0))
    torso = Rotation.from_euler("z", yaw[:, None])
    a = _dot_app_export(tmp_path / "torso.csv", base + np.arange(n) * 16667, torso, tag="torso")
    b = _dot_app_export(tmp_path / "head.csv", base + (90 + np.arange(n)) * 16667, torso, tag="head")  # 1.5 s later
    streams = read_inputs([(a, "xsensdot"), (b, "xsensdot")])
    by = {s.source: s for s in streams}
    assert by[str(b)].time[0] - by[str(a)].time[0] == pytest.approx(1.5, abs=1e-4)
    assert xsensdot.synchronise(streams)[0] is streams[0]
    with pytest.warns(UserWarning, match="SyncStatus is not 'Synced'"):
        c = _dot_app_export(tmp_path / "c.csv", base + np.arange(n) * 16667, torso, sync="Un-synced", tag="c")
        read_inputs([(a, "xsensdot"), (c, "xsensdot")])


def test_xsensdot_packet_counter_only(tmp_path):
    from gesturecli.ingest import xsensdot

    n = 100
    rot = Rotation.identity(n)
    path = _dot_app_export(tmp_path / "p.csv", [None] * n, rot, counter=2**32 - 36 + np.arange(n), rate="120Hz")
    s = xsensdot.read_xsensdot(path)
    np.testing.assert_allclose(np.diff(s.time), 1 / 120, atol=1e-7)  # counts near 2**32: float64 resolution
    assert s.info["time_source"] == "PacketCounter at OutputRate 120 Hz"
    path = _dot_app_export(tmp_path / "q.csv", [None] * n, rot, rate="")
    with pytest.raises(InputError, match="no OutputRate"):
        xsensdot.read_xsensdot(path)


# ----------------------------------------------------------------------------- inspect


def test_inspect_bags_json(realdata):
    import json

    proc = run_cli("inspect", realdata.joinpath(*KUKA), realdata / "pose" / "rbm_test.bag",
                   realdata.joinpath(*ROS2_JS), "--json")
    assert proc.returncode == 0, proc.stderr
    kuka, rbm, ros2 = json.loads(proc.stdout)
    (js,) = kuka["topics"]
    assert js["count"] == 4101 and js["rate_hz"] == pytest.approx(100.0, rel=1e-3)
    assert js["duration_s"] == pytest.approx(41.0, abs=0.01) and js["joints"][0] == "lwr_arm_0_joint"
    by = {t["topic"]: t for t in rbm["topics"]}
    assert by["/vicon/t265_tracker/t265_tracker"]["ingest"] == "orientation (TransformStamped)"
    assert by["/vicon/t265_tracker/t265_tracker"]["count"] == 57
    assert by["/camera/accel/sample"]["ingest"] == "no (Imu without orientation)"
    assert by["/camera/odom/sample"]["ingest"] == "orientation (Odometry)"
    by = {t["topic"]: t for t in ros2["topics"]}
    assert by["/servo/out/state"]["count"] == 124 and by["/servo/out/state"]["joints"] == ["q0", "q1", "q2"]
    assert by["/fmu/out/vehicle_attitude"]["type"] == "px4_msgs/VehicleAttitude"
    assert by["/fmu/out/vehicle_attitude"]["ingest"] == "no" and by["/tf"]["ingest"].startswith("orientation")
    # the counts are the bag's own (rosbags' connection index)
    from rosbags.highlevel import AnyReader

    with AnyReader([realdata.joinpath(*ROS2_JS)]) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == {t: v["count"] for t, v in by.items()}


def test_inspect_exports(realdata):
    import json

    proc = run_cli("inspect", realdata.joinpath(*BVH_FILE), realdata.joinpath(*DOT_FILE),
                   realdata / "mvnx" / "test_mocap.mvnx", "--json")
    assert proc.returncode == 0, proc.stderr
    bvh, dot, mvnx = json.loads(proc.stdout)
    assert len(bvh["streams"]) == 23 and bvh["calibration"].startswith("rest pose")
    assert bvh["streams"][0]["samples"] == 1064 and bvh["streams"][0]["rate_hz"] == pytest.approx(120, rel=1e-3)
    assert dot["columns"][:5] == ["SampleTimeFine", "Quat_W", "Quat_X", "Quat_Y", "Quat_Z"]
    assert any("OutputRate 60 Hz" in w for w in dot["warnings"])
    assert dot["streams"][0]["duration_s"] == pytest.approx(10.0, abs=0.01)
    assert "identity:1,tpose:1,tpose-isb:1" in mvnx["calibration"] and len(mvnx["streams"]) == 23
    assert mvnx["streams"][0]["samples"] == 112
    proc = run_cli("inspect", realdata.joinpath(*KUKA))
    assert proc.returncode == 0 and "/joint_states" in proc.stdout and "lwr_arm_0_joint" in proc.stdout
    proc = run_cli("inspect", realdata / "nope.bag")
    assert_clean_error(proc, EXIT_INPUT)
    proc = run_cli("inspect", realdata / "xsens-mtmanager" / "MT2022_ACC_00B42D4B.txt",
                   realdata.joinpath(*MAPPINGS), "--json")
    assert proc.returncode == 0, proc.stderr
    acc_only, mapping = json.loads(proc.stdout)
    assert "no orientation columns" in acc_only["error"] and acc_only["columns"][-1] == "Acc_Z"
    assert mapping["trial_prefix"] == "MT_012005D6_009-001" and len(mapping["sensors"]) == 8


# ----------------------------------------------------------------------------- APDM


def test_apdm_format7(realdata, tmp_path):
    from gesturecli.ingest import apdm
    from gesturecli.ingest.pipeline import detect_format

    path = realdata / "xsens-mtmanager" / "apdm_format7.csv"
    assert detect_format(path) == "apdm"
    streams = apdm.read_apdm(path)
    assert [s.name for s in streams] == ["Lumbar", "Right Ankle", "Left Ankle", "Left Foot", "Chest", "Right Foot"]
    assert streams[0].aliases == ("5718",) and len(streams[0]) == 3
    rows = [line.split(",") for line in path.read_text().splitlines()[3:]]
    # Lumbar's block: columns 1..14, orientation S X Y Z in 11..14; Time in microseconds
    np.testing.assert_allclose(streams[0].quat, [[float(r[c]) for c in (12, 13, 14, 11)] for r in rows])
    np.testing.assert_allclose(streams[1].quat[0], [float(rows[0][c]) for c in (26, 27, 28, 25)])
    np.testing.assert_allclose(streams[0].time, [(int(r[0]) - int(rows[0][0])) * 1e-6 for r in rows], atol=1e-12)
    assert streams[0].time_origin_ns == int(rows[0][0]) * 1000
    bad = tmp_path / "bad.csv"
    bad.write_text("Format=7,1,,,A,,\nTime,Accelerometer,,\n,X,Y,Z\n1,2,3,4\n")
    with pytest.raises(InputError, match="without Orientation"):
        apdm.read_apdm(bad)


def test_apdm_single_header_export_pendulum(realdata, tmp_path):
    """imuData01.csv (the other APDM layout): the orientation CSV reader, segments mapped with --map."""
    path = realdata / "xsens-mtmanager" / "imuData01.csv"
    skel = tmp_path / "one.toml"
    skel.write_text(ONE_SEGMENT)
    with pytest.warns(UserWarning, match="Static"):
        demo = ingest([path], skeleton=skel, steps=0, mapping={"Upper": "torso"}, max_gap=1.0).demonstration
    lines = path.read_text().splitlines()
    header = lines[2].split(",")
    cols = [header.index(f"Upper/Orientation/{c}") for c in ("X", "Y", "Z", "Scalar")]
    data = np.array([[float(line.split(",")[c]) for c in [0] + cols] for line in lines[4:]])
    rot = Rotation.from_quat(data[:, 1:])
    expected = np.unwrap((rot * rot[:10].mean().inv()).as_euler("XYZ"), axis=0)
    np.testing.assert_allclose(demo.angles, np.array([np.interp(demo.time + data[0, 0], data[:, 0], e)
                                                      for e in expected.T]).T, atol=2e-3)
    assert demo.metadata["sample_rate_hz"] == pytest.approx(128.0, rel=1e-3)


# ----------------------------------------------------------------------------- OpenSense sensor maps

MAPPINGS = ("xsens-mtmanager", "myIMUMappings.xml")


def test_opensense_xml_read(realdata):
    from gesturecli.ingest import opensense
    from gesturecli.ingest.skeleton import load_skeleton

    m = opensense.read_sensor_map(realdata.joinpath(*MAPPINGS))
    assert m.trial_prefix == "MT_012005D6_009-001" and len(m.entries) == 8
    assert m.entries["00B42268"] == "torso_imu" and m.entries["00B421E6"] == "calcn_l_imu"
    with pytest.warns(UserWarning, match="7 sensor"):
        assert opensense.sensor_mapping(m, load_skeleton("default")) == {"00B42268": "torso"}


def test_opensense_xml_on_real_export(realdata, tmp_path):
    """The sit-to-stand export of sensor 00B421ED, on OpenSense's tibia_l_imu, with a one-segment skeleton."""
    skel = tmp_path / "shank.toml"
    skel.write_text(ONE_SEGMENT.replace("torso", "tibia_l"))
    path = realdata / "xsens-mtmanager" / "MT_012005D6-000_sit_to_stand-000_00B421ED.txt"
    out = tmp_path / "s.h5"
    proc = run_cli("ingest", path, "-o", out, "--skeleton", skel, "--sensor-map", realdata.joinpath(*MAPPINGS))
    assert proc.returncode == 0, proc.stderr
    assert "trial prefix 'MT_012005D6_009-001'" in proc.stderr and "left out" in proc.stderr
    demo = storage.read_demonstration(out)
    assert "00B421ED" in demo.metadata["sensors"] and demo.joint_names == ("roll", "pitch", "yaw")
    proc = run_cli("ingest", path, "-o", out, "--skeleton", skel)  # without the map nothing names the segment
    assert_clean_error(proc, EXIT_INPUT)


def test_opensense_folder_with_trial_prefix(tmp_path):
    theta = H.gesture_angles(150, seed=4)
    folder = tmp_path / "trial"
    paths = H.write_mtmanager_set(folder, theta, kind="quat")
    prefix = "MT_0120_001-000"
    for p in paths:
        p.rename(folder / p.name.replace("trial-000", prefix))
    other = H.write_mtmanager_set(tmp_path / "other", theta[:50], seed=7)[0]
    other.rename(folder / other.name.replace("trial-000", "MT_0120_002-000"))  # another trial, same sensor
    bodies = {"torso": "torso_imu", "head": "head_imu", "left_upper_arm": "humerus_l_imu",
              "left_forearm": "radius_l_imu", "left_hand": "hand_l_imu", "right_upper_arm": "humerus_r_imu",
              "right_forearm": "ulna_r_imu", "right_hand": "hand_r_imu"}
    sensors = "\n".join(f'<ExperimentalSensor name="_{H.SENSOR_IDS[seg]}"><name_in_model>{body}</name_in_model>'
                        "</ExperimentalSensor>" for seg, body in bodies.items())
    xml = tmp_path / "map.xml"
    xml.write_text(f'<?xml version="1.0"?><OpenSimDocument><XsensDataReaderSettings><trial_prefix>{prefix}'
                   f"</trial_prefix><ExperimentalSensors>{sensors}</ExperimentalSensors></XsensDataReaderSettings>"
                   "</OpenSimDocument>")
    with pytest.warns(UserWarning, match="1 input file"):
        demo = ingest([folder], steps=0, sensor_map=xml).demonstration
    assert np.max(np.abs(demo.angles - theta)) < 1e-9
    toml = tmp_path / "map.toml"
    toml.write_text("[sensors]\n" + "\n".join(f'"{sid}" = "{seg}"' for seg, sid in H.SENSOR_IDS.items()))
    demo = ingest([folder / p.name.replace("trial-000", prefix) for p in paths], steps=0,
                  sensor_map=toml).demonstration
    assert np.max(np.abs(demo.angles - theta)) < 1e-9
    bad = tmp_path / "bad.xml"
    bad.write_text("<OpenSimDocument><XsensDataReaderSettings/></OpenSimDocument>")
    with pytest.raises(InputError, match="no <ExperimentalSensor>"):
        ingest([folder], sensor_map=bad)


def test_bvh_z_up_file_gives_the_same_angles(realdata, tmp_path):
    """The PyMO walk rewritten with z up and y back (offsets and channels turned): the same joint angles."""
    from gesturecli.ingest import bvh

    path = realdata.joinpath(*BVH_FILE)
    motion = bvh.parse_bvh(path)
    P = Rotation.from_matrix([[1, 0, 0], [0, 0, -1], [0, 1, 0]])  # file y -> z, z -> -y
    frames = 120
    values = motion.values[:frames].copy()
    lines = path.read_text().splitlines()
    out, k = [], 0
    for line in lines[: lines.index("MOTION")]:
        w = line.split()
        if w and w[0] == "OFFSET":
            turned_offset = P.apply([float(x) for x in w[1:]])
            line = line[: line.index("OFFSET")] + "OFFSET " + " ".join(f"{v:.10f}" for v in turned_offset)
        out.append(line)
    for j in motion.joints:
        cols = j.rotation_columns
        values[:, cols] = (P * motion.local_rotations(k)[:frames] * P.inv()).as_euler(j.rotation_order, degrees=True)
        pos = [j.first + i for i, c in enumerate(j.channels) if c.lower().endswith("position")]
        if pos:
            values[:, pos] = P.apply(values[:, pos])
        k += 1
    turned = tmp_path / "zup.bvh"
    turned.write_text("\n".join(out + ["MOTION", f"Frames: {frames}", f"Frame Time: {motion.frame_time}"]
                                + [" ".join(f"{v:.10f}" for v in row) for row in values]) + "\n")
    np.testing.assert_array_equal(bvh.body_axes(bvh.parse_bvh(turned)), [[0, -1, 0], [1, 0, 0], [0, 0, 1]])
    a = ingest([path], skeleton="bvh", steps=0).demonstration
    b = ingest([turned], skeleton="bvh", steps=0).demonstration
    _close_angles(b.angles, a.angles[:frames], 1e-7)


def _a_pose() -> str:
    """An A-pose hierarchy (arms 45 deg down) whose joints have names no exporter uses."""
    def arm(s, n):
        return (f"c{n}", f"{s}1 20 0", [(f"u{n}", f"{s}12 0 0", [(f"f{n}", f"{s}20 -20 0", [], f"{s}15 -15 0")], None)],
                None)

    def leg(s, n):
        return (f"t{n}", f"{s}9 -1 0", [(f"s{n}", "0 -40 0", [(f"k{n}", "0 -40 0", [], "0 -4 10")], None)], None)

    root = ("h", "0 0 0", [("p", "0 5 0", [("n", "0 20 0", [], "0 8 1"), arm("", "a"), arm("-", "b")], None),
                           leg("", "a"), leg("-", "b")], None)
    lines, count = ["HIERARCHY"], [0]

    def write(node, kind):
        name, offset, children, tip = node
        count[0] += 1
        lines.extend([f"{kind} {name}", "{", f"OFFSET {offset}", "CHANNELS 3 Zrotation Xrotation Yrotation"])
        for child in children:
            write(child, "JOINT")
        if tip:
            lines.extend(["End Site", "{", f"OFFSET {tip}", "}"])
        lines.append("}")

    write(root, "ROOT")
    return "\n".join(lines + ["MOTION", "Frames: 1", "Frame Time: 0.01", " ".join(["0"] * 3 * count[0])]) + "\n"


def test_bvh_neutral_pose_hangs_the_arms_found_from_the_hierarchy(tmp_path):
    """A-pose arm (45 deg down), joints named by no convention: found by the hierarchy and the
    bone lengths, lowered; the root, the spine, the clavicle: not."""
    from gesturecli.ingest import bvh

    path = tmp_path / "a.bvh"
    path.write_text(_a_pose())
    motion = bvh.parse_bvh(path)
    parts = {k: motion.joints[v].name for k, v in bvh.body_parts(motion).items()}
    assert parts["left_upper_arm"] == "ua" and parts["right_forearm"] == "fb" and parts["left_clavicle"] == "ca"
    assert parts["chest"] == "p" and parts["head"] == "n" and parts["left_thigh"] == "ta"
    axes = bvh.body_axes(motion)
    np.testing.assert_array_equal(axes, [[0, 0, 1], [1, 0, 0], [0, 1, 0]])
    neutral = dict(zip([j.name for j in motion.joints], bvh.neutral_pose(motion, axes)))
    for name in ("h", "p", "ca"):
        assert neutral[name].magnitude() == 0.0, name
    arm = np.array([20.0, -20.0, 0.0]) @ axes.T / np.hypot(20, 20)   # the upper arm's bone, gesturecli axes
    np.testing.assert_allclose(neutral["ua"].apply(arm), [0, 0, -1], atol=1e-12)
    assert neutral["ua"].magnitude() == pytest.approx(np.pi / 4)


def test_options_that_do_not_apply_are_warned_about(tmp_path):
    t = np.arange(0, 0.5, 0.01)
    p = tmp_path / "k.csv"
    p.write_text("time,a,b\n" + "".join(f"{x!r},{math.sin(x)!r},0.5\n" for x in t.tolist()))
    with pytest.warns(UserWarning, match="--topic applies to ROS bags only"):
        ingest([p], steps=0, topics=["/joint_states"])
    bag = H.write_segment_bag(tmp_path / "bag", H.gesture_angles(60))
    with pytest.warns(UserWarning, match="--rename: renaming applies to joint logs"):
        ingest([bag], rename=_rename({"a": "b"}))
