"""Readers: MT Manager exports, MVNX, ROS bags, CSV; on written fixtures and on the real files."""

from __future__ import annotations

import warnings

import ingest_helpers as H
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gesturecli.errors import DataError, InputError
from gesturecli.ingest import csvfmt, joint_angles, mvnx, rosbag, xsens
from gesturecli.ingest.pipeline import detect_format
from gesturecli.ingest.streams import NoOrientationError, clean_orientation_stream


def angle_between(qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    """Rotation angle (rad) between two quaternion arrays (scalar-last)."""
    return (Rotation.from_quat(qa).inv() * Rotation.from_quat(qb)).magnitude()


@pytest.fixture
def rots():
    return Rotation.random(50, random_state=7)


# ----------------------------------------------------------------------------- MT Manager


@pytest.mark.parametrize("sep", ["\t", ",", ";", " "])
@pytest.mark.parametrize("kind", ["quat", "mat", "euler"])
def test_mtmanager_separators_and_orientation_kinds(tmp_path, rots, sep, kind):
    p = H.write_mtmanager(tmp_path / "x_00B421AF.txt", rots, 100 + np.arange(50), sep=sep, kind=kind)
    assert detect_format(p) == "xsens"
    s = xsens.read_mtmanager(p)
    assert s.name == "00B421AF"
    assert np.max(angle_between(s.quat, rots.as_quat())) < 1e-9
    np.testing.assert_allclose(s.time, (100 + np.arange(50)) / 100.0, atol=1e-12)
    assert s.where(0) == "line 8"  # 6 header lines + column header


def test_mtmanager_packet_counter_gap_and_wrap(tmp_path, rots):
    counter = np.concatenate([np.arange(65530, 65536), np.arange(0, 30), np.arange(40, 54)])
    p = H.write_mtmanager(tmp_path / "s.txt", rots, counter, rate=50.0)
    s = xsens.read_mtmanager(p)
    assert np.all(np.diff(s.time) > 0)
    gaps = joint_angles.find_gaps(s, -np.inf, np.inf)
    assert len(gaps) == 1 and gaps[0].duration == pytest.approx(11 / 50)
    assert gaps[0].place == f"line {7 + 6 + 30}"


def test_mtmanager_rate_missing_warns(tmp_path, rots):
    p = H.write_mtmanager(tmp_path / "s.txt", rots, np.arange(50), rate=None)
    with pytest.warns(UserWarning, match="assuming 100 Hz"):
        s = xsens.read_mtmanager(p)
    assert s.time[1] == pytest.approx(0.01)
    s = xsens.read_mtmanager(p, rate=40.0)
    assert s.time[1] == pytest.approx(0.025)


def test_mtmanager_nan_cells_become_dropped_samples(tmp_path, rots):
    p = H.write_mtmanager(tmp_path / "s.txt", rots, np.arange(50))
    lines = p.read_text().splitlines()
    cells = lines[12].split("\t")
    cells[3] = "NaN"
    lines[12] = "\t".join(cells)
    cells = lines[13].split("\t")
    cells[3:7] = ["", "", "", ""]
    lines[13] = "\t".join(cells)
    p.write_text("\n".join(lines) + "\n")
    s = xsens.read_mtmanager(p)
    assert np.isnan(s.quat[5]).any() and np.isnan(s.quat[6]).all()
    with pytest.warns(UserWarning, match=r"2 sample\(s\) with a NaN.*line 13"):
        clean = clean_orientation_stream(s)
    assert len(clean) == 48


def test_mtmanager_corrupt_rows(tmp_path, rots):
    p = H.write_mtmanager(tmp_path / "s.txt", rots, np.arange(50))
    text = p.read_text()
    cut = tmp_path / "cut.txt"
    cut.write_text(text[: text.rindex("\t")])  # last row cut mid-line
    with pytest.warns(UserWarning, match="incomplete last row"):
        assert len(xsens.read_mtmanager(cut)) == 49
    lines = text.splitlines()
    lines[20] = lines[20].rsplit("\t", 2)[0]
    bad = tmp_path / "bad.txt"
    bad.write_text("\n".join(lines))
    with pytest.raises(InputError, match=r"bad.txt, line 21: \d+ cells for 7 columns"):
        xsens.read_mtmanager(bad)
    lines = text.splitlines()
    cells = lines[15].split("\t")
    cells[4] = "0,5x"
    lines[15] = "\t".join(cells)
    word = tmp_path / "word.txt"
    word.write_text("\n".join(lines))
    with pytest.raises(InputError, match=r"word.txt, line 16, column Quat_q1: '0,5x' is not a number"):
        xsens.read_mtmanager(word)


def test_mtmanager_without_orientation(tmp_path):
    p = tmp_path / "acc.txt"
    p.write_text("// x\nPacketCounter\tAcc_X\n1\t0.1\n")
    with pytest.raises(InputError, match="no orientation columns"):
        xsens.read_mtmanager(p)


def test_ned_file_is_turned_z_up(tmp_path):
    rot = Rotation.identity(3)
    p = H.write_mtmanager(tmp_path / "ned.txt", rot, np.arange(3))
    p.write_text(p.read_text().replace("Coordinate system: ENU", "Coordinate system: NED"))
    s = xsens.read_mtmanager(p)
    # a sensor aligned with NED: its z axis points down, i.e. -z in the ENU world
    np.testing.assert_allclose(Rotation.from_quat(s.quat[0]).apply([0, 0, 1]), [0, 0, -1], atol=1e-12)


def test_real_mtmanager_separators_give_the_same_orientations(realdata):
    folder = realdata / "xsens-mtmanager"
    read = {sep: xsens.read_mtmanager(folder / f"MT2022_ACC_GYRO_ROT_MAT_{sep}_00B42D4B.txt", rate=100)
            for sep in ("COMMA", "SEMICOLON", "SPACE")}
    for s in read.values():
        assert s.name == "00B42D4B" and len(s) == 5
        np.testing.assert_array_equal(s.quat, read["COMMA"].quat)
        np.testing.assert_array_equal(s.time, read["COMMA"].time)
    # the tab export with every representation: quaternion, matrix, Euler agree (6 decimals)
    every = folder / "MT2022_ACC_GYRO_ROT_ALL_TAB_NAN_00B42D4B.txt"
    q = xsens.read_mtmanager(every, rate=100, orientation="quat")
    m = xsens.read_mtmanager(every, rate=100, orientation="mat")
    e = xsens.read_mtmanager(every, rate=100, orientation="euler")
    assert np.degrees(np.max(angle_between(q.quat, m.quat))) < 1e-3
    assert np.degrees(np.max(angle_between(q.quat, e.quat))) < 1e-3
    assert np.degrees(np.max(angle_between(q.quat, read["COMMA"].quat))) < 1e-3


def test_real_mtmanager_recordings(realdata):
    folder = realdata / "xsens-mtmanager"
    for name in ("MT_012005D6_031-000_00B421AF.txt", "MT_012005D6_031-000_00B4227B.txt"):
        s = clean_orientation_stream(xsens.read_mtmanager(folder / name))
        assert len(s) == 3369
        assert 1 / joint_angles.nominal_step(s.time) == pytest.approx(100.0)
        assert s.info["orientation"] == "Mat[i][j]"
    sit = clean_orientation_stream(xsens.read_mtmanager(folder / "MT_012005D6-000_sit_to_stand-000_00B421ED.txt"))
    assert 1 / joint_angles.nominal_step(sit.time) == pytest.approx(40.0)
    gaps = joint_angles.find_gaps(sit, -np.inf, np.inf)
    assert gaps and gaps[0].place == "line 9"  # PacketCounter 35168, then 35170
    with pytest.raises(InputError, match="no orientation columns"):
        xsens.read_mtmanager(folder / "MT2022_ACC_00B42D4B.txt")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for f in sorted(folder.glob("*.txt")):
            if "ACC_00B" not in f.name:
                s = xsens.read_mtmanager(f)
                assert np.allclose(np.linalg.norm(s.quat, axis=1), 1.0, atol=1e-4)


# ----------------------------------------------------------------------------- MVNX


def test_mvnx_normal_frames_only(tmp_path, rots):
    q = rots.as_quat()[:30].reshape(10, 3, 4)
    p = H.write_mvnx(tmp_path / "a.mvnx", ["Pelvis", "T8", "Head"], q, rate=60.0)
    assert detect_format(p) == "mvnx"
    streams = mvnx.read_mvnx(p)
    assert [s.name for s in streams] == ["Pelvis", "T8", "Head"]
    for k, s in enumerate(streams):
        assert len(s) == 10
        assert np.max(angle_between(s.quat, q[:, k])) < 1e-12
        np.testing.assert_allclose(s.time, np.arange(10) / 60.0)
    assert streams[0].info["skipped_frames"] == "identity:1,tpose:1"
    only = mvnx.read_mvnx(p, select=lambda lab: lab == "Head")
    assert [s.name for s in only] == ["Head"]


def test_mvnx_errors(tmp_path, rots):
    q = rots.as_quat()[:30].reshape(10, 3, 4)
    p = H.write_mvnx(tmp_path / "a.mvnx", ["Pelvis", "T8", "Head"], q)
    text = p.read_text()
    cut = tmp_path / "cut.mvnx"
    cut.write_text(text[: len(text) // 2])
    with pytest.raises(InputError, match=r"cut.mvnx, line \d+, column \d+: XML error.*truncated"):
        mvnx.read_mvnx(cut)
    short = tmp_path / "short.mvnx"
    first = ' type="normal">\n        <orientation>'
    short.write_text(text.replace(first, first + "0.5 ", 1))
    with pytest.raises(InputError, match="frame 0: 13 orientation values for 3 segments"):
        mvnx.read_mvnx(short)
    none = tmp_path / "none.mvnx"
    none.write_text(text.replace('type="normal"', 'type="tpose"'))
    with pytest.raises(InputError, match="no 'normal' frame"):
        mvnx.read_mvnx(none)
    other = tmp_path / "other.mvnx"
    other.write_text("<?xml version='1.0'?><robot name='x'/>")
    with pytest.raises(InputError, match="not MVNX"):
        mvnx.read_mvnx(other)


def test_real_mvnx(realdata):
    path = realdata / "mvnx" / "Meri-020.mvnx"
    streams = mvnx.read_mvnx(path)
    assert len(streams) == 23
    labels = [s.name for s in streams]
    assert labels == mvnx.segment_labels(path)
    for label in H.MVN_LABELS.values():
        assert label in labels
    pelvis = streams[0]
    assert len(pelvis) == 4  # 4 normal frames; the npose and tpose frames are skipped
    assert pelvis.info["skipped_frames"] == "npose:1,tpose:1"
    assert pelvis.info["frame_rate_hz"] == 240.0
    np.testing.assert_allclose(pelvis.quat[0], [0.000878, -0.073481, 0.004489, 0.997286])
    np.testing.assert_allclose(np.diff(pelvis.time), 1 / 240.0)


# ----------------------------------------------------------------------------- ROS bags


@pytest.mark.parametrize("ros2,storage", [(False, ""), (True, "sqlite3"), (True, "mcap")])
def test_bag_imu_streams(tmp_path, rots, ros2, storage):
    t = np.arange(50) / 50.0
    q2 = Rotation.random(50, random_state=8).as_quat()
    path = tmp_path / ("b.bag" if not ros2 else "b2")
    H.write_imu_bag(path, {"/imu/a": (t, rots.as_quat()), "/imu/b": (t + 0.005, q2)}, ros2=ros2,
                    storage=storage)
    assert detect_format(path) == "rosbag"
    streams = {s.name: s for s in rosbag.read_imu_streams(path)}
    assert set(streams) == {"/imu/a", "/imu/b"}
    np.testing.assert_allclose(streams["/imu/a"].quat, rots.as_quat(), atol=0)
    np.testing.assert_allclose(streams["/imu/b"].quat, q2, atol=0)
    np.testing.assert_allclose(streams["/imu/b"].time, t + 0.005, atol=1e-9)
    assert streams["/imu/a"].aliases == ("imu_a",)
    assert streams["/imu/a"].info["time_source"] == "header.stamp"
    assert not streams["/imu/a"].info["no_orientation"]


@pytest.mark.parametrize("ros2", [False, True])
def test_raw_imu_decoder_matches_rosbags(ros2):
    """The vectorised decoder on one batch of every frame_id length (CDR alignment of the float64)."""
    from gesturecli.ingest.imuraw import decode_imu

    ts = H._typestore(ros2)
    raws, want = [], []
    for n in range(0, 12):
        frame = "f" * n
        msg = H.imu_message(ts, 12 + n, 345, frame, [0.1, -0.2, 0.3, 0.9], cov0=-1.0)
        raws.append(bytes(ts.serialize_cdr(msg, rosbag.IMU_TYPE) if ros2 else ts.serialize_ros1(msg, rosbag.IMU_TYPE)))
        want.append(((12 + n) * 10**9 + 345, frame.encode(), (0.1, -0.2, 0.3, 0.9, -1.0)))
    raws.append(raws[3] + b"\x00")  # not the fixed layout: left to rosbags
    size = np.array([len(r) for r in raws])
    block = decode_imu(np.frombuffer(b"".join(raws), dtype=np.uint8), np.r_[0, np.cumsum(size)[:-1]], size, ros2)
    assert block.ok.tolist() == [True] * 12 + [False]
    got = [(int(block.header_ns[i]), block.frames[block.frame[i]], tuple(block.values[i].tolist()))
           for i in range(12)]
    assert got == want


def test_bag_one_topic_several_frame_ids(tmp_path, rots):
    path = tmp_path / "multi"
    bag = H.BagWriter(path)
    for k in range(20):
        for frame, q in (("left_hand", rots[k].as_quat()), ("right_hand", rots[k + 20].as_quat())):
            ns = 10**9 + k * 10**7
            bag.write("/imus", rosbag.IMU_TYPE, H.imu_message(bag.ts, 1, k * 10**7, frame, q), ns)
    bag.close()
    streams = {s.name: s for s in rosbag.read_imu_streams(path)}
    assert set(streams) == {"/imus:left_hand", "/imus:right_hand"}
    assert np.max(angle_between(streams["/imus:right_hand"].quat, rots[20:40].as_quat())) < 1e-12


def test_bag_without_orientation_and_zero_stamps(tmp_path, rots):
    t = np.arange(30) / 100.0
    zero = np.zeros((30, 4))
    path = tmp_path / "zero.bag"
    H.write_imu_bag(path, {"/imu/data_raw": (t, zero)}, ros2=False)
    (s,) = rosbag.read_imu_streams(path)
    assert s.info["no_orientation"] and s.info["no_orientation_reason"] == "all-zero quaternions"
    with pytest.raises(NoOrientationError, match="carries no orientation"):
        clean_orientation_stream(s)
    flagged = tmp_path / "flag"
    H.write_imu_bag(flagged, {"/imu": (t, rots.as_quat()[:30])}, cov0=-1.0)
    (s,) = rosbag.read_imu_streams(flagged)
    assert s.info["no_orientation_reason"] == "orientation_covariance[0] = -1"
    stamps = tmp_path / "stamps"
    H.write_imu_bag(stamps, {"/imu": (t, rots.as_quat()[:30])}, t0=0.0)  # header.stamp starts at 0
    bag = H.BagWriter(tmp_path / "nostamp")
    for k in range(30):
        bag.write("/imu", rosbag.IMU_TYPE, H.imu_message(bag.ts, 0, 0, "imu", rots[k].as_quat()),
                  5 * 10**9 + k * 10**7)
    bag.close()
    (s,) = rosbag.read_imu_streams(tmp_path / "nostamp")
    assert s.info["time_source"].startswith("bag record time")
    np.testing.assert_allclose(s.time, t, atol=1e-9)


def test_bag_joint_states(tmp_path):
    t = np.arange(0, 0.5, 0.001)
    angles = {"l_elbow_flexion": np.sin(t), "LSP": np.cos(t)}
    path = H.write_joint_bag(tmp_path / "j", t, angles)
    streams = {s.name: s for s in rosbag.read_joint_states(path)}
    assert set(streams) == {"l_elbow_flexion", "LSP"}
    np.testing.assert_allclose(streams["LSP"].position, np.cos(t))
    np.testing.assert_allclose(streams["LSP"].time, t, atol=1e-9)
    with pytest.raises(InputError, match="no sensor_msgs/Imu topic"):
        rosbag.read_imu_streams(path)


def test_bag_corrupt(tmp_path, rots):
    path = H.write_imu_bag(tmp_path / "ok.bag", {"/imu": (np.arange(50) / 50, rots.as_quat())}, ros2=False)
    data = path.read_bytes()
    cut = tmp_path / "cut.bag"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="cut.bag"):
        rosbag.read_imu_streams(cut)
    junk = tmp_path / "junk.bag"
    junk.write_bytes(b"#ROSBAG V2.0\n" + bytes(range(256)) * 4)
    with pytest.raises(InputError, match="junk.bag"):
        rosbag.read_imu_streams(junk)
    with pytest.raises(InputError, match="missing.bag does not exist"):
        rosbag.read_imu_streams(tmp_path / "missing.bag")


def test_real_ros1_imu_bag_at_50_hz(realdata):
    streams = rosbag.read_imu_streams(realdata / "rosbag1" / "test2.bag")
    assert [s.name for s in streams] == ["/imu/data", "/jackal_velocity_controller/odom"]  # Imu, then odometry
    s = clean_orientation_stream(streams[0])
    assert len(s) == 3061
    assert 1 / joint_angles.nominal_step(s.time) == pytest.approx(50.0, rel=1e-6)
    assert s.aliases == ("base_link",)
    np.testing.assert_allclose(np.linalg.norm(s.quat, axis=1), 1.0, atol=1e-9)


def test_real_zero_orientation_bag(realdata):
    (s,) = rosbag.read_imu_streams(realdata / "rosbag1" / "phidgets_imu_upside_down.bag")
    assert s.name == "/imu/data_raw"
    assert s.info["no_orientation"]
    with pytest.raises(NoOrientationError, match="phidgets_imu_upside_down.bag.*carries no orientation"):
        clean_orientation_stream(s)


# ----------------------------------------------------------------------------- CSV


@pytest.mark.parametrize("style", ["q", "r"])
def test_orientation_csv(tmp_path, rots, style):
    t = np.arange(50) / 100.0
    p = H.write_orientation_csv(tmp_path / "o.csv", t, {"torso": rots, "head": rots.inv()}, style=style)
    assert detect_format(p) == "csv"
    streams = {s.name: s for s in csvfmt.read_orientation_csv(p)}
    assert np.max(angle_between(streams["head"].quat, rots.inv().as_quat())) < 1e-9
    np.testing.assert_allclose(streams["torso"].time, t)


def test_orientation_csv_incomplete_group(tmp_path):
    p = tmp_path / "o.csv"
    p.write_text("time,torso.qw,torso.qx,torso.qy\n0,1,0,0\n")
    with pytest.raises(InputError, match=r"'torso' lack \['qz'\]"):
        csvfmt.read_orientation_csv(p)


def test_joint_csv(tmp_path):
    p = tmp_path / "k.csv"
    p.write_text("# units: deg\ntime_ms,l_elbow_flexion,head_pan,r_hand\n0,10,,\n10,20,,\n20,,,\n30,40,,\n")
    assert detect_format(p) == "joint-csv"
    streams = {s.name: s for s in csvfmt.read_joint_csv(p)}
    assert set(streams) == {"l_elbow_flexion"}  # empty columns are not recorded
    np.testing.assert_allclose(streams["l_elbow_flexion"].position[[0, 1, 3]], np.radians([10, 20, 40]))
    np.testing.assert_allclose(streams["l_elbow_flexion"].time, [0, 0.01, 0.02, 0.03])


def test_real_apdm_orientation_csv(realdata):
    path = realdata / "xsens-mtmanager" / "imuData01.csv"
    streams = csvfmt.read_orientation_csv(path)
    assert [s.name for s in streams] == ["Static", "Upper", "Middle", "Lower"]
    for s in streams:
        s = clean_orientation_stream(s)
        assert 1 / joint_angles.nominal_step(s.time) == pytest.approx(128.0, rel=1e-3)
    with pytest.raises(InputError, match="no orientation columns"):
        csvfmt.read_orientation_csv(realdata / "xsens-mtmanager" / "apdm_format7.csv")


def test_time_going_backwards_is_refused(tmp_path):
    p = tmp_path / "o.csv"
    p.write_text("time,a.qw,a.qx,a.qy,a.qz\n0,1,0,0,0\n0.02,1,0,0,0\n0.01,1,0,0,0\n")
    (s,) = csvfmt.read_orientation_csv(p)
    with pytest.raises(DataError, match=r"a \(.*o.csv\): time goes backwards at line 4"):
        clean_orientation_stream(s)
