"""Any robot (issue 12, part 2): --robot URDF or PyBullet data robots, framing, joint reports."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from PIL import Image
from realdata_helpers import KUKA_BAG, KUKA_JOINTS, joint_state_demo

from gesturecli import model as gm
from gesturecli import storage
from gesturecli.errors import EXIT_INPUT, InputError, SettingError
from gesturecli.joints import ROBOT_JOINTS
from gesturecli.robot import render as rr
from gesturecli.robot import urdf as ru
from gesturecli.robot.motion import Motion

from conftest import assert_clean_error, run_cli

KUKA_URDF = "kuka_iiwa/model.urdf"
IIWA = tuple(f"lbr_iiwa_joint_{i}" for i in range(1, 8))


def kuka_map(tmp_path):
    path = tmp_path / "kuka.toml"
    path.write_text("[joints]\n" + "".join(f'{a} = "{b}"\n' for a, b in zip(KUKA_JOINTS, IIWA)),
                    encoding="utf-8")
    return path


def test_resolve_urdf_finds_pybullet_data_robots(tmp_path):
    path = ru.resolve_urdf(KUKA_URDF)
    assert path.is_file() and path.parts[-2:] == ("kuka_iiwa", "model.urdf")
    assert ru.read_urdf(path).joint_names == IIWA
    assert ru.resolve_urdf("franka_panda/panda.urdf").is_file()
    own = tmp_path / "own.urdf"
    own.write_text("<robot/>")
    assert ru.resolve_urdf(own) == own
    with pytest.raises(InputError, match="nor a robot of PyBullet's data package"):
        ru.resolve_urdf("no_such/robot.urdf")
    with pytest.raises(InputError, match="is a folder"):
        ru.resolve_urdf(tmp_path)
    assert KUKA_URDF in ru.pybullet_data_robots()


def test_frame_box_keeps_the_box_in_the_image():
    lo, hi = np.array([-0.3, -0.2, 0.0]), np.array([0.4, 0.5, 1.3])
    for yaw, pitch in ((0, 12), (30, 40), (-120, -10)):
        view = rr.frame_box(rr.CameraSpec(yaw=yaw, pitch=pitch), 160, 90, lo, hi)
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        px, front = view.project(corners)
        assert front.all()
        assert np.all((px[:, 0] > 0) & (px[:, 0] < 160) & (px[:, 1] > 0) & (px[:, 1] < 90))
        # ... and fills a fair part of it (the bounding sphere is fitted, not a far-away default)
        assert np.ptp(px[:, 1]) > 0.3 * 90
    with pytest.raises(SettingError, match="camera_pitch 95: must be between -90 and 90"):
        rr.frame_box(rr.CameraSpec(pitch=95), 160, 90, lo, hi)


def test_robot_report_matches_by_name_and_through_a_map(tmp_path):
    with ru.urdf_file() as path:
        report = ru.robot_report(ru.read_urdf(path), ROBOT_JOINTS)
    assert report.ignored == () and report.undriven == ()
    desc = ru.read_urdf(ru.resolve_urdf(KUKA_URDF))
    plain = ru.robot_report(desc, KUKA_JOINTS)
    assert plain.ignored == KUKA_JOINTS and plain.undriven == IIWA
    mapped = ru.robot_report(desc, KUKA_JOINTS[:5], ru.read_joint_map(kuka_map(tmp_path)))
    assert [m.source for m in mapped.matches] == [*KUKA_JOINTS[:5], None, None]
    assert mapped.undriven == IIWA[5:]


def test_check_on_robot_reports_the_share_beyond_the_limits():
    # lbr_iiwa_joint_2 is limited to +-120 deg (2.0944 rad): a ramp 0 .. 3 rad over 301 samples
    # is beyond it (by more than the 0.5 deg tolerance) at the samples above 2.0944 + 0.0087 rad.
    t = np.linspace(0.0, 3.0, 301)
    angles = np.zeros((t.size, 7))
    angles[:, 1] = t
    motion = Motion(t, IIWA, angles, "ramp", "trajectory", "ramp")
    played = rr.check_on_robot(motion, ru.resolve_urdf(KUKA_URDF))
    (c,) = played.clamped
    limit = math.radians(120.0)
    assert c.name == "lbr_iiwa_joint_2"
    assert c.share == pytest.approx(np.mean(t > limit + rr.CLAMP_REPORT_TOLERANCE), abs=1e-12)
    assert c.max_excess == pytest.approx(3.0 - limit, abs=1e-3)
    assert played.ignored == () and played.undriven == ()


def test_robot_command_lists_joints_limits_and_mapping(tmp_path):
    model = gm.fit_model([joint_state_like(seed) for seed in (0, 1)], n_components=2)
    model_path = tmp_path / "arm.h5"
    storage.write_model(model, model_path)
    proc = run_cli("robot", "--robot", KUKA_URDF, "--model", model_path, "--json")
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert [j["name"] for j in data["joints"]] == list(IIWA)
    assert data["joints"][1]["lower"] == pytest.approx(-120.0, abs=0.01)
    assert data["unmatched_model_joints"] == list(KUKA_JOINTS)
    proc = run_cli("robot", "--robot", KUKA_URDF, "--model", model_path, "--joint-map", kuka_map(tmp_path))
    assert proc.returncode == 0, proc.stderr
    assert "every joint of" in proc.stdout and "lwr_arm_6_joint" in proc.stdout
    proc = run_cli("robot", "--robot", KUKA_URDF, "--model", model_path)
    assert 'lwr_arm_0_joint = "lbr_iiwa_joint_1"' in proc.stdout  # the map to start from
    proc = run_cli("robot", "--robot", "nope/robot.urdf")
    assert_clean_error(proc, EXIT_INPUT)
    proc = run_cli("reproduce", model_path, "-o", tmp_path / "t.csv", "--robot", KUKA_URDF,
                   "--joint-map", kuka_map(tmp_path))
    assert proc.returncode == 0, proc.stderr
    assert "within its limits" in proc.stderr


def joint_state_like(seed: int):
    from synthetic import synthetic_demonstration

    return synthetic_demonstration(3, seed=seed, joint_names=KUKA_JOINTS)


def robot_mask(frame: np.ndarray) -> np.ndarray:
    """Pixels of the robot: saturated colours (the floor and the background are greys)."""
    f = frame.astype(int)
    return (f.max(axis=2) - f.min(axis=2)) > 40


def test_kuka_bag_model_rendered_on_pybullet_kuka_iiwa(realdata, tmp_path):
    """The KUKA bag's model on PyBullet's kuka_iiwa through a joint map: visible, whole, moving."""
    demo = joint_state_demo(realdata.joinpath(*KUKA_BAG), gesture="kuka")
    model_path = tmp_path / "kuka.h5"
    storage.write_model(gm.fit_model([demo]), model_path)
    out = tmp_path / "frames"
    proc = run_cli("render", model_path, "-o", out, "--robot", KUKA_URDF, "--joint-map", kuka_map(tmp_path),
                   "--size", "160x120", "--frames", "6")
    assert proc.returncode == 0, proc.stderr
    frames = [np.asarray(Image.open(out / f"frame_{k:05d}.png").convert("RGB")) for k in range(6)]
    body = slice(12, 110)  # rows without the caption and the timeline
    masks = [robot_mask(f[body]) for f in frames]
    for m in masks:
        assert 0.01 < m.mean() < 0.5                     # the arm is there, not the whole image
        assert not m[:, 0].any() and not m[:, -1].any()  # and whole, inside the frame
    moved = [np.mean(masks[k] != masks[k + 1]) for k in range(5)]
    assert max(moved) > 0.005                            # it visibly moves between frames
    assert "ignored" not in proc.stderr                  # every model joint found its robot joint
