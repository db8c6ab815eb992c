"""Issue 24 (real recordings, second round): the readers' smaller defects found on real files.

Movella DOT app exports padded with commas, MAC addresses without dashes, unsynchronised DOT
sensors aligned on their headers' StartTime, nav_msgs/Odometry orientations, OptiTrack Motive
rigid-body exports, and what inspect says of an MVNX file's calibration.
"""

from __future__ import annotations

import warnings

import ingest_helpers as H
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gesturecli.errors import EXIT_INPUT, InputError
from gesturecli.ingest import xsensdot
from gesturecli.ingest.pipeline import detect_format, read_inputs

from conftest import assert_clean_error, run_cli


def _no_warnings(fn, *args, **kw):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = fn(*args, **kw)
    return out, [str(w.message) for w in caught]


# ----------------------------------------------------------------------------- Movella DOT


def test_padded_dot_export_reads_its_fields_and_no_false_truncation(tmp_path):
    rot = Rotation.from_euler("zyx", np.c_[np.linspace(0, 1.5, 120), np.linspace(0, -0.4, 120), np.zeros(120)])
    path = H.padded_dot_export(tmp_path / "take.csv", rot)
    assert detect_format(path) == "xsensdot"
    s, caught = _no_warnings(xsensdot.read_xsensdot, path)
    assert caught == []  # whole, ended without a line end as the app writes it: no "truncated?" warning
    assert s.name == "RF-2" and s.info["fields"]["DeviceTag"] == "RF-2"
    assert s.info["fields"]["StartTime"] == "2025-07-11_20:06:00_086 WEST" and s.info["rate_hz"] == 60.0
    assert (Rotation.from_quat(s.quat) * rot.inv()).magnitude().max() < 2e-6  # 6 decimals
    np.testing.assert_allclose(np.diff(s.time), 1 / 60, atol=1e-6)


def test_padded_dot_export_cut_inside_its_last_number_still_warns(tmp_path):
    rot = Rotation.from_euler("z", np.linspace(0, 1, 50)[:, None])
    path = H.padded_dot_export(tmp_path / "take.csv", rot, status=False)
    data = path.read_bytes()
    path.write_bytes(data[:-3])  # ...,-0.004000,0.031000 -> ...,-0.004000,0.031
    with pytest.warns(UserWarning, match=r"line 62: the file ends without a line end and its last row has fewer"):
        s = xsensdot.read_xsensdot(path)
    assert len(s) == 50


def test_dot_map_by_padded_tag_through_the_cli(tmp_path):
    """`--map RF-2=seg` works on a padded export (the stream was named 'RF-2,,,,,,,,' before)."""
    skel = tmp_path / "one.toml"
    skel.write_text('name = "one"\n[calibration]\nheading = "world"\n[segments.torso]\n[[joints]]\n'
                    'name = "waist"\nproximal = "world"\ndistal = "torso"\n'
                    'dofs = [{ angle = "z", robot_joint = "yaw" }]\n')
    n = 180
    yaw = np.where(np.arange(n) < 20, 0.0, 0.6 * np.sin((np.arange(n) - 20) / 25.0))
    path = H.padded_dot_export(tmp_path / "take.csv", Rotation.from_euler("z", yaw[:, None]))
    out = tmp_path / "d.h5"
    proc = run_cli("ingest", path, "-o", out, "--skeleton", skel, "--map", "RF-2=torso", "--steps", "0")
    assert proc.returncode == 0, proc.stderr
    assert "truncated" not in proc.stderr and "warning" not in proc.stderr, proc.stderr
    from gesturecli import storage

    demo = storage.read_demonstration(out)
    np.testing.assert_allclose(demo.angles[:, 0], yaw, atol=2e-5)


@pytest.mark.parametrize("stem, name", [
    ("D422CD008CB7_20220623_124052", "D4-22-CD-00-8C-B7"),
    ("Xsens DOT_d422cd008cb7", "D4-22-CD-00-8C-B7"),
    ("logfile_D4-22-CD-00-8C-B7", "D4-22-CD-00-8C-B7"),
    ("logfile_D4:22:CD:00:8C:B8", "D4-22-CD-00-8C-B8"),
    ("take_202506231240", "RF-2"),  # twelve digits: a date and time, not an address
    ("D422CD008CB7X", "RF-2"),  # thirteen characters: not an address
])
def test_dot_mac_address_in_the_file_name(tmp_path, stem, name):
    path = H.padded_dot_export(tmp_path / f"{stem}.csv", Rotation.identity(5))
    assert xsensdot.read_xsensdot(path).name == name


def test_unsynced_dot_sensors_are_aligned_on_start_time(tmp_path):
    """Two sensors not synchronised: their SampleTimeFine clocks count from unrelated origins; the
    headers' StartTime (2.250 s apart) puts them on one clock."""
    n = 300
    rot = Rotation.from_euler("z", np.linspace(0, 1, n)[:, None])
    a = H.padded_dot_export(tmp_path / "a.csv", rot, tag="A", sync="Unsynced", stf0=4_000_000_000,
                          start="2025-07-11_20:06:00_086 WEST", newline_at_end=True)
    b = H.padded_dot_export(tmp_path / "b.csv", rot, tag="B", sync="Unsynced", stf0=17_000,
                          start="2025-07-11_20:06:02_336 WEST")
    with pytest.warns(UserWarning, match=r"A, B: SyncStatus is not 'Synced'; the sensors' clocks are aligned on "
                                         r"their headers' StartTime \(A \+0.000 s, B \+2.250 s\)"):
        streams = {s.name: s for s in read_inputs([(a, "xsensdot"), (b, "xsensdot")])}
    assert streams["A"].time[0] == pytest.approx(0.0, abs=1e-9)
    assert streams["B"].time[0] == pytest.approx(2.25, abs=1e-9)
    np.testing.assert_allclose(np.diff(streams["B"].time), 1 / 60, atol=1e-6)  # the sensor's own steps kept
    assert streams["B"].info["time_source"].endswith("started at the header's StartTime")
    # without a StartTime in one header: the clocks are left alone and the warning says why
    c = H.padded_dot_export(tmp_path / "c.csv", rot, tag="C", sync="Unsynced", start=None)
    with pytest.warns(UserWarning, match="no StartTime in the header of C to align them on"):
        streams = {s.name: s for s in read_inputs([(a, "xsensdot"), (c, "xsensdot")])}
    assert streams["C"].time[0] == pytest.approx(1.0)


def test_start_time_parsing():
    assert xsensdot.start_time({"StartTime": "2025-07-11_20:06:00_086 WEST"}) == (
        pytest.approx(1752264360.086), "WEST")
    assert xsensdot.start_time({"StartTime": "2025-13-11_20:06:00_086"}) is None  # month 13
    assert xsensdot.start_time({"StartTime": "yesterday"}) is None and xsensdot.start_time({}) is None


def test_real_dot_sdk_log_still_warns_of_its_cut_last_rows(realdata):
    """The real PC SDK log ends with short rows: one warning for them, none for the line end."""
    path = realdata / "xsensdot" / "kashyap_logfile_D4-22-CD-00-8C-B7.csv"
    s, caught = _no_warnings(xsensdot.read_xsensdot, path)
    assert any("incomplete last row(s) dropped" in w for w in caught), caught
    assert not any("without a line end" in w for w in caught), caught
    assert s.name == "D4-22-CD-00-8C-B7" and len(s) == 601


# ----------------------------------------------------------------------------- nav_msgs/Odometry


def _write_odometry_bag(path, t, rot: Rotation, ros2: bool):
    """/odom: nav_msgs/Odometry of child base_link in frame odom, positions along x."""
    bag = H.BagWriter(path, ros2=ros2)
    T = bag.ts.types
    for k, ti in enumerate(t):
        ns = 1_700_000_000 * 10**9 + int(round(ti * 1e9))
        head = {"stamp": T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9), "frame_id": "odom"}
        if "seq" in T["std_msgs/msg/Header"].__dataclass_fields__:
            head["seq"] = k
        x, y, z, w = (float(v) for v in rot[k].as_quat())
        pose = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=0.1 * k, y=0.0, z=0.0),
                                           orientation=T["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w))
        zero = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
        msg = T["nav_msgs/msg/Odometry"](
            header=T["std_msgs/msg/Header"](**head), child_frame_id="base_link",
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](linear=zero, angular=zero), covariance=np.zeros(36)))
        bag.write("/odom", "nav_msgs/msg/Odometry", msg, ns)
    bag.close()
    return path


@pytest.mark.parametrize("ros2", [True, False])
def test_odometry_orientations_are_a_stream(tmp_path, ros2):
    from gesturecli.ingest import rosbag

    t = np.arange(0, 1.5, 0.02)
    rot = Rotation.from_euler("zyx", np.c_[np.sin(t), 0.2 * t, -0.1 * t])
    path = _write_odometry_bag(tmp_path / ("o" if ros2 else "o.bag"), t, rot, ros2)
    (s,) = rosbag.read_bag(path)
    assert s.name == "/odom" and s.aliases == ("base_link",) and s.info["msgtype"] == "nav_msgs/Odometry"
    assert s.info["parent_frame_id"] == "odom"
    np.testing.assert_allclose(s.time, t, atol=1e-9)
    assert (Rotation.from_quat(s.quat) * rot.inv()).magnitude().max() < 1e-12


def test_real_odometry_topics(realdata):
    """rbm_test.bag: the T265's odometry and the Vicon body on the same camera turn alike (the angle
    turned since the first common frame agrees within 0.35 deg over a 0.78 deg motion); test2.bag:
    the Jackal's wheel odometry, read message by message with rosbags alone, is planar (roll and
    pitch exactly zero)."""
    from rosbags.highlevel import AnyReader
    from scipy.spatial.transform import Slerp

    from gesturecli.ingest import rosbag

    streams = {s.name: s for s in rosbag.read_bag(realdata / "pose" / "rbm_test.bag")}
    odom, vicon = streams["/camera/odom/sample"], streams["/vicon/t265_tracker/t265_tracker"]
    assert len(odom) == 228 and odom.aliases == ("camera_pose_frame",)
    t = vicon.time[(vicon.time > odom.time[0]) & (vicon.time < odom.time[-1])]
    turned = [np.degrees((r[0].inv() * r).magnitude())
              for r in (Slerp(s.time, Rotation.from_quat(s.quat))(t) for s in (odom, vicon))]
    assert len(t) == 42 and turned[1].max() > 0.6
    np.testing.assert_allclose(turned[0], turned[1], atol=0.35)
    path = realdata / "rosbag1" / "test2.bag"
    with AnyReader([path]) as reader:
        conns = [c for c in reader.connections if c.msgtype == "nav_msgs/msg/Odometry"]
        msgs = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(connections=conns)]
    quat = np.array([[m.pose.pose.orientation.x, m.pose.pose.orientation.y, m.pose.pose.orientation.z,
                      m.pose.pose.orientation.w] for m in msgs])
    s = {s.name: s for s in rosbag.read_bag(path)}["/jackal_velocity_controller/odom"]
    np.testing.assert_array_equal(s.quat, quat)
    rpy = Rotation.from_quat(s.quat).as_euler("ZYX")
    assert np.abs(rpy[:, 1:]).max() < 1e-9 and np.ptp(np.unwrap(rpy[:, 0])) > np.pi


# ----------------------------------------------------------------------------- inspect of MVNX


@pytest.mark.parametrize("name", ["test_mocap.mvnx", "Meri-020.mvnx"])
def test_inspect_mvnx_names_the_calibration_ingest_uses(realdata, name):
    """inspect says what ingest's metadata says: the file's own frames, not "first 10 frames"."""
    import json

    from gesturecli.ingest.pipeline import ingest

    path = realdata / "mvnx" / name
    proc = run_cli("inspect", path, "--json")
    assert proc.returncode == 0, proc.stderr
    (report,) = json.loads(proc.stdout)
    v3 = name == "Meri-020.mvnx"  # ISB segment frames: the npose frame, limbs lowered
    assert report["calibration"].startswith("the file's npose frame, limbs lowered" if v3 else
                                            "the file's own segment frames (MVN's calibration, no re-zeroing)")
    assert "first 10 frames" not in report["calibration"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        meta = ingest([path], skeleton="mvn", steps=0).demonstration.metadata
    assert meta["calibration"] == ("the file's npose frame" if v3 else "the recording's own frames (no re-zeroing)")
    mt = realdata / "xsens-mtmanager" / "MT_012005D6_031-000_00B421AF.txt"
    (report,) = json.loads(run_cli("inspect", mt, "--json").stdout)
    assert report["calibration"] == "first 10 frames (0.1 s) (or --calibration FILE)"


# ----------------------------------------------------------------------------- OptiTrack Motive


def _motion(n):
    t = np.arange(n) / 120.0
    return t, {"Torso": Rotation.from_euler("zyx", np.c_[np.sin(2 * t), 0.3 * t, 0.1 * np.cos(t)]),
               "Forearm": Rotation.from_euler("xyz", np.c_[0.5 * np.sin(3 * t), -0.2 * t, 1.2 + 0 * t])}


def test_motive_rigid_bodies_quaternion(tmp_path):
    from gesturecli.ingest import motive

    t, bodies = _motion(240)
    path = H.motive_export(tmp_path / "take.csv", t, bodies, lost=[("Forearm", 50), ("Forearm", 51)], markers=["M1"])
    assert detect_format(path) == "motive"
    streams, caught = _no_warnings(motive.read_motive, path)
    assert caught == []
    by = {s.name: s for s in streams}
    assert set(by) == {"Torso", "Forearm"} and by["Forearm"].aliases == ("2",)
    assert by["Torso"].info["body_type"] == "Rigid Body" and by["Torso"].info["fields"]["Format Version"] == "1.23"
    np.testing.assert_allclose(by["Torso"].time, np.round(t, 6), atol=0)
    for name, rot in bodies.items():
        q = by[name].quat
        ok = np.all(np.isfinite(q), axis=1)
        assert ok.sum() == (238 if name == "Forearm" else 240)
        assert (Rotation.from_quat(q[ok]) * rot[ok].inv()).magnitude().max() < 3e-6  # 6 decimals
    assert np.isnan(by["Forearm"].quat[50:52]).all() and by["Forearm"].place[50] == 58  # the line of frame 50


@pytest.mark.parametrize("order", ["XYZ", "ZXY", "YZX"])
def test_motive_euler_in_the_stated_order(tmp_path, order):
    from gesturecli.ingest import motive

    t, bodies = _motion(60)
    path = H.motive_export(tmp_path / "take.csv", t, bodies, rotation=order)
    for s in motive.read_motive(path):
        assert s.info["rotation"] == order
        assert (Rotation.from_quat(s.quat) * bodies[s.name].inv()).magnitude().max() < 1e-6


def test_motive_lost_frames_become_a_bridged_gap(tmp_path):
    """Through ingest: frames where a body was lost are bridged (and said so), the angles elsewhere exact."""
    from gesturecli.ingest.pipeline import ingest

    t, bodies = _motion(240)
    still = np.where(t < 0.2, 0.0, np.sin(2 * (t - 0.2)))
    bodies = {"Torso": Rotation.from_euler("z", still[:, None])}
    path = H.motive_export(tmp_path / "take.csv", t, bodies, lost=[("Torso", 100), ("Torso", 101)])
    skel = tmp_path / "one.toml"
    skel.write_text('name = "one"\n[calibration]\nheading = "world"\n[segments.torso]\n[[joints]]\n'
                    'name = "waist"\nproximal = "world"\ndistal = "torso"\n'
                    'dofs = [{ angle = "z", robot_joint = "yaw" }]\n')
    with pytest.warns(UserWarning, match=r"bridged 1 gap\(s\)"):
        demo = ingest([path], skeleton=skel, steps=0, mapping={"Torso": "torso"}).demonstration
    keep = np.r_[0:99, 103:240]
    np.testing.assert_allclose(demo.angles[keep, 0], still[keep], atol=1e-5)


def test_motive_markers_only_is_refused_saying_rigid_bodies_are_needed(tmp_path):
    t = np.arange(20) / 120.0
    path = H.motive_export(tmp_path / "markers.csv", t, {}, markers=["Hand:Thumb", "Hand:Index"])
    out = tmp_path / "m.h5"
    proc = run_cli("ingest", path, "-o", out)
    assert_clean_error(proc, EXIT_INPUT)
    assert "markers.csv: a Motive export without rigid bodies (2 Marker (Hand:Thumb, Hand:Index))" in proc.stderr
    assert "ingest needs rigid bodies" in proc.stderr and not out.exists()
    proc = run_cli("inspect", path)  # inspect still shows what the file holds
    assert proc.returncode == 0 and "Hand:Thumb Position X" in proc.stdout and "rigid bodies" in proc.stdout


@pytest.mark.parametrize("change, message", [
    ({"version": "1.1"}, "Motive CSV format version 1.1; the reader knows 1.2"),
    ({"rotation": "Euler"}, "Rotation Type 'Euler'; expected Quaternion or one of XYZ"),
])
def test_motive_refusals(tmp_path, change, message):
    from gesturecli.ingest import motive

    t, bodies = _motion(10)
    path = H.motive_export(tmp_path / "take.csv", t, bodies, **change) if "rotation" not in change else None
    if path is None:  # an unknown rotation type: the header says one thing, the columns another
        path = H.motive_export(tmp_path / "take.csv", t, bodies)
        path.write_text(path.read_text().replace("Rotation Type,Quaternion", "Rotation Type,Euler"))
    with pytest.raises(InputError, match=message):
        motive.read_motive(path)


def test_motive_rate_check(tmp_path):
    from gesturecli.ingest import motive

    t, bodies = _motion(50)
    path = H.motive_export(tmp_path / "take.csv", t, bodies, rate=100)
    with pytest.warns(UserWarning, match="gives 120 Hz but the header says Export Frame Rate 100"):
        motive.read_motive(path)
