"""``gesturecli ingest`` and ``gesturecli skeleton`` through the real command line."""

from __future__ import annotations

import ingest_helpers as H
import numpy as np
import pytest

from gesturecli import storage
from gesturecli.errors import EXIT_DATA, EXIT_INPUT, EXIT_OUTPUT, EXIT_USAGE
from gesturecli.joints import ROBOT_JOINTS

from conftest import assert_clean_error, run_cli


@pytest.fixture(scope="module")
def theta():
    return H.gesture_angles(250, seed=9)


def test_ingest_ros2_bag_end_to_end(tmp_path, theta):
    bag = H.write_segment_bag(tmp_path / "wave-bag", theta)
    out = tmp_path / "wave.h5"
    proc = run_cli("ingest", bag, "-o", out, "--gesture", "wave")
    assert proc.returncode == 0, proc.stderr
    assert "wrote" in proc.stderr and "100 points x 16 joints" in proc.stderr
    demo = storage.read_demonstration(out)
    assert demo.joint_names == ROBOT_JOINTS and demo.n_samples == 100
    assert demo.gesture == "wave" and demo.modality == "sensors"
    assert demo.metadata["calibration"] == "first 10 frames (0.1 s)"
    assert demo.metadata["reader"] == "rosbag"
    expected = np.column_stack([np.interp(demo.time, np.arange(250) / 100.0, theta[:, j]) for j in range(16)])
    np.testing.assert_allclose(demo.angles, expected, atol=1e-9)


def test_ingest_mtmanager_files_end_to_end(tmp_path, theta):
    files = H.write_mtmanager_set(tmp_path / "mt", theta, fmt="%.6f")
    skel = H.mapping_toml(tmp_path / "lab.toml")
    out = tmp_path / "wave.csv"
    proc = run_cli("ingest", *files, "-o", out, "--skeleton", skel, "--steps", "0", "--quiet")
    assert proc.returncode == 0, proc.stderr
    # theta takes r_shoulder_abduction to -34 deg, past the robot's 0 .. 90 in 154 of 250 frames
    assert proc.stderr.startswith("warning: r_shoulder_abduction is past the robot's limits")
    assert len(proc.stderr.splitlines()) == 1
    demo = storage.read_demonstration(out)
    assert demo.n_samples == 250
    assert np.max(np.abs(demo.angles - theta)) < 2e-5
    # the same files mapped on the command line instead of a skeleton file
    maps = [a for seg, sid in H.SENSOR_IDS.items() for a in ("--map", f"{sid}={seg}")]
    out2 = tmp_path / "wave2.csv"
    proc = run_cli("ingest", tmp_path / "mt", "-o", out2, "--steps", "0", *maps)
    assert proc.returncode == 0, proc.stderr
    np.testing.assert_allclose(storage.read_demonstration(out2).angles, demo.angles, atol=1e-12)


def test_ingest_kinesthetic_bag(tmp_path):
    t = np.arange(0, 1.0, 0.001)
    H.write_joint_bag(tmp_path / "k.bag", t, {"r_elbow_flexion": t, "r_hand": 0 * t}, ros2=False)
    out = tmp_path / "k.h5"
    proc = run_cli("ingest", tmp_path / "k.bag", "-o", out)
    assert proc.returncode == 0, proc.stderr
    demo = storage.read_demonstration(out)
    assert demo.modality == "kinesthetic"
    assert demo.recorded.sum() == 2 and "(2 recorded)" in proc.stderr


def test_missing_topic_is_a_clean_error(tmp_path, theta):
    sensors = H.sensor_recording(theta)
    t = np.arange(theta.shape[0]) / 100.0
    H.write_imu_bag(tmp_path / "bag", {f"/imu/{s}": (t, r.as_quat()) for s, r in sensors.items()
                                       if s != "left_hand"})
    out = tmp_path / "x.h5"
    proc = run_cli("ingest", tmp_path / "bag", "-o", out)
    assert_clean_error(proc, EXIT_INPUT)
    assert "no sensor stream for segment(s) left_hand" in proc.stderr
    assert not out.exists() and list(tmp_path.glob(".x.h5*")) == []


def test_zero_orientation_bag_is_refused(tmp_path):
    t = np.arange(100) / 100.0
    H.write_imu_bag(tmp_path / "raw.bag", {"/imu/data_raw": (t, np.zeros((100, 4)))}, ros2=False)
    out = tmp_path / "x.h5"
    proc = run_cli("ingest", tmp_path / "raw.bag", "-o", out)
    assert_clean_error(proc, EXIT_DATA)
    assert "raw.bag" in proc.stderr and "carries no orientation" in proc.stderr
    assert not out.exists()


def test_real_zero_orientation_bag_is_refused(realdata, tmp_path):
    proc = run_cli("ingest", realdata / "rosbag1" / "phidgets_imu_upside_down.bag", "-o", tmp_path / "x.h5")
    assert_clean_error(proc, EXIT_DATA)
    assert "/imu/data_raw" in proc.stderr and "carries no orientation" in proc.stderr


def test_real_mvnx_ingests_with_the_mvn_skeleton(realdata, tmp_path):
    out = tmp_path / "meri.csv"
    proc = run_cli("ingest", realdata / "mvnx" / "Meri-020.mvnx", "-o", out, "--skeleton", "mvn",
                   "--calibration-frames", "4", "--steps", "0")
    assert proc.returncode == 0, proc.stderr
    demo = storage.read_demonstration(out)
    assert demo.n_samples == 4 and demo.recorded.all()
    assert np.max(np.abs(demo.angles)) < 0.01  # four frames of 1/240 s around the calibration pose


@pytest.mark.parametrize("args,code,message", [
    (("nope.bag",), EXIT_INPUT, "does not exist"),
    (("{tmp}/junk.bag",), EXIT_INPUT, "not a readable ROS bag"),
    (("{tmp}/empty.csv",), EXIT_INPUT, "no header line"),
    (("{tmp}/bag", "--skeleton", "nosuch"), EXIT_INPUT, "shipped skeletons"),
    (("{tmp}/bag", "--map", "x"), EXIT_USAGE, "ID=SEGMENT"),
    (("{tmp}/bag", "--map", "/imu/torso=tail"), EXIT_INPUT, "not a segment"),
    (("{tmp}/bag", "--max-gap", "-1"), EXIT_USAGE, "--max-gap"),
])
def test_error_cases(tmp_path, theta, args, code, message):
    H.write_segment_bag(tmp_path / "bag", theta[:40])
    (tmp_path / "junk.bag").write_bytes(b"#ROSBAG V2.0\n" + b"\x01" * 500)
    (tmp_path / "empty.csv").write_text("")
    out = tmp_path / "out.h5"
    proc = run_cli("ingest", *[a.format(tmp=tmp_path) for a in args], "-o", out)
    assert_clean_error(proc, code)
    assert message in proc.stderr
    assert not out.exists()


def test_output_folder_missing(tmp_path, theta):
    H.write_segment_bag(tmp_path / "bag", theta[:40])
    proc = run_cli("ingest", tmp_path / "bag", "-o", tmp_path / "no" / "x.h5")
    assert_clean_error(proc, EXIT_OUTPUT)


def test_skeleton_command():
    proc = run_cli("skeleton")
    assert proc.returncode == 0, proc.stderr
    assert "l_shoulder_flexion" in proc.stdout and "left_upper_arm" in proc.stdout
    proc = run_cli("skeleton", "mvn", "--toml")
    assert proc.returncode == 0 and 'extends = "default"' in proc.stdout
    assert_clean_error(run_cli("skeleton", "nosuch"), EXIT_INPUT)
