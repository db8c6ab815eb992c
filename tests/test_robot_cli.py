"""``gesturecli render`` end to end, as a real process (small frames, few of them)."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from PIL import Image
from synthetic import synthetic_demonstration

from gesturecli import model as gm
from gesturecli import storage
from gesturecli.errors import EXIT_DATA, EXIT_INPUT, EXIT_OUTPUT, EXIT_USAGE
from gesturecli.joints import ROBOT_JOINTS

from conftest import assert_clean_error, run_cli

SMALL = ("--size", "64x48")


@pytest.fixture
def trajectory_csv(tmp_path):
    path = tmp_path / "wave.csv"
    t = np.linspace(0.0, 1.0, 21)
    s = np.sin(np.pi * t)
    a = np.zeros((t.size, len(ROBOT_JOINTS)))
    a[:, ROBOT_JOINTS.index("r_shoulder_abduction")] = 1.4 * s
    a[:, ROBOT_JOINTS.index("r_elbow_flexion")] = 2.4 * s  # beyond the 115 deg elbow limit mid-way
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time", *ROBOT_JOINTS])
        for row in np.column_stack([t, a]):
            w.writerow([repr(float(v)) for v in row])
    return path


def test_render_trajectory_to_gif_reports_clamping(tmp_path, trajectory_csv):
    out = tmp_path / "wave.gif"
    proc = run_cli("render", trajectory_csv, "-o", out, *SMALL, "--frames", "9")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == ""
    with Image.open(out) as im:
        assert im.n_frames == 9 and im.size == (64, 48)
    # 2.4 sin(pi t) > 115 deg = 2.007 rad for |t - 0.5| < 0.18: frames at t = 0.375, 0.5, 0.625
    assert "r_elbow_flexion 33.3% of frames" in proc.stderr
    assert "clamped to the robot's joint limits" in proc.stderr
    assert "wrote " in proc.stderr and "9 frames 64x48" in proc.stderr


def test_render_model_beside_demo_with_hand_paths(tmp_path):
    demos = [synthetic_demonstration(3, seed=s, n_samples=60) for s in (1, 2)]
    model = gm.fit_model(demos, steps=40, n_components=2, seed=0)
    model_path = tmp_path / "g.h5"
    storage.write_model(model, model_path)
    demo_path = tmp_path / "d.h5"
    storage.write_demonstration(demos[0], demo_path)
    out = tmp_path / "frames"
    proc = run_cli("render", model_path, "-o", f"{out}/", *SMALL, "--frames", "4", "--beside", demo_path,
                   "--hand-paths", "--camera-yaw", "20", "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert "wrote" not in proc.stderr  # --quiet: only warnings
    assert sorted(p.name for p in out.iterdir()) == [f"frame_{k:05d}.png" for k in range(4)]
    frames = [np.asarray(Image.open(out / f"frame_{k:05d}.png")) for k in range(4)]
    assert frames[0].shape == (48, 64, 3)
    hand_csv = tmp_path / "frames-hand-paths.csv"
    assert (tmp_path / "frames-hand-paths.png").stat().st_size > 1000
    rows = [r for r in csv.reader(open(hand_csv)) if not r[0].startswith("#")]
    assert len(rows) == 1 + 40  # header + the model's T = 40 reproduction points
    assert rows[0][0] == "time" and "demonstration_r_hand_z" in rows[0]


def test_render_with_another_urdf_and_joint_map(tmp_path, trajectory_csv):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text("""<robot name="one_arm">
  <link name="base"><inertial><mass value="1"/><inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/>
    </inertial><visual><origin xyz="0 0 0.2"/><geometry><box size="0.1 0.1 0.4"/></geometry></visual></link>
  <link name="arm"><inertial><mass value="0.1"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/>
    </inertial><visual><origin xyz="0 0 -0.1"/><geometry><box size="0.03 0.03 0.2"/></geometry></visual></link>
  <link name="tip"><inertial><mass value="0.01"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/>
    </inertial></link>
  <joint name="ArmRoll" type="revolute"><parent link="base"/><child link="arm"/><origin xyz="0 -0.08 0.4"/>
    <axis xyz="-1 0 0"/><limit lower="0" upper="1" effort="1" velocity="1"/></joint>
  <joint name="tip_fixed" type="fixed"><parent link="arm"/><child link="tip"/><origin xyz="0 0 -0.2"/></joint>
</robot>
""", encoding="utf-8")
    jmap = tmp_path / "map.toml"
    jmap.write_text('[joints]\nr_shoulder_abduction = "ArmRoll"\n[hands]\nleft = "tip"\nright = "tip"\n',
                    encoding="utf-8")
    out = tmp_path / "arm.gif"
    proc = run_cli("render", trajectory_csv, "-o", out, *SMALL, "--frames", "3", "--urdf", urdf,
                   "--joint-map", jmap, "--hand-paths")
    assert proc.returncode == 0, proc.stderr
    # 1.4 rad is beyond ArmRoll's 1 rad limit; the other 15 joints are not on this robot
    assert "ArmRoll" in proc.stderr and "joints the robot does not have, ignored" in proc.stderr
    rows = [r for r in csv.reader(open(tmp_path / "arm-hand-paths.csv")) if not r[0].startswith("#")]
    data = np.array(rows[1:], dtype=float)
    # at t = 0.5 the arm is at its 1 rad limit: the tip 0.2 m from the shoulder, towards -y
    mid = data[np.argmin(np.abs(data[:, 0] - 0.5))]
    np.testing.assert_allclose(mid[4:7], [0.0, -0.08 - 0.2 * np.sin(1.0), 0.4 - 0.2 * np.cos(1.0)], atol=1e-4)


def test_render_errors_are_clean_and_leave_nothing(tmp_path, trajectory_csv):
    out = tmp_path / "x.gif"
    assert_clean_error(run_cli("render", tmp_path / "none.h5", "-o", out), EXIT_INPUT)
    assert_clean_error(run_cli("render", trajectory_csv, "-o", out, "--size", "64by48"), EXIT_USAGE)
    assert_clean_error(run_cli("render", trajectory_csv, "-o", out, "--size", "8x8"), EXIT_USAGE)
    assert_clean_error(run_cli("render", trajectory_csv, "-o", tmp_path / "x.avi"), EXIT_OUTPUT)
    assert_clean_error(run_cli("render", trajectory_csv, "-o", tmp_path / "no" / "x.gif"), EXIT_OUTPUT)
    assert_clean_error(run_cli("render", trajectory_csv, "-o", out, "--camera-pitch", "95"), EXIT_USAGE)
    bad_map = tmp_path / "bad.toml"
    bad_map.write_text("[joints]\nr_elbow_flexion = 3\n", encoding="utf-8")
    proc = run_cli("render", trajectory_csv, "-o", out, "--joint-map", bad_map)
    assert_clean_error(proc, EXIT_INPUT)
    assert str(bad_map) in proc.stderr
    other = tmp_path / "other.csv"
    other.write_text("time,foo,bar\n0,0,0\n1,1,1\n", encoding="utf-8")
    assert_clean_error(run_cli("render", other, "-o", out), EXIT_DATA)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["wave.csv", "bad.toml", "other.csv"])


def test_render_partial_input_notes_the_joints_held_at_zero(tmp_path):
    src = tmp_path / "arms.csv"
    src.write_text("time,l_elbow_flexion,r_elbow_flexion\n0,0,0\n0.5,1.0,0.5\n1,0,0\n", encoding="utf-8")
    proc = run_cli("render", src, "-o", tmp_path / "arms.gif", "--size", "32x24", "--frames", "2")
    assert proc.returncode == 0, proc.stderr
    note = next(line for line in proc.stderr.splitlines() if line.startswith("note: arms:"))
    held = note.rsplit(": ", 1)[1].split(", ")
    assert sorted(held) == sorted(set(ROBOT_JOINTS) - {"l_elbow_flexion", "r_elbow_flexion"})
    assert "warning" not in proc.stderr
