"""Forward kinematics of the shipped robot in PyBullet: the sign conventions of docs/robot.md.

Tolerances: the link frames are set from the model's link lengths (metres, 6 significant digits
in the URDF) and PyBullet computes in single precision, so positions agree to about 1e-6 m;
1e-4 m (0.1 mm) is far below the 38 mm of the shortest segment involved.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gesturecli.errors import DataError, InputError
from gesturecli.robot import hoap3_model as hm
from gesturecli.robot.simulation import Simulation
from gesturecli.robot.urdf import urdf_file

TOL = 1e-4  # m


@pytest.fixture(scope="module")
def sim():
    with urdf_file() as path, Simulation(path) as s:
        yield s


def pose(sim, **angles):
    """Set a posture (zero for every joint not given) and return the hand and shoulder positions."""
    values = np.array([angles.get(n, 0.0) for n in sim.joint_names])
    unknown = set(angles) - set(sim.joint_names)
    assert not unknown, unknown
    sim.set_posture(values)
    links = ["l_hand_point", "r_hand_point", "l_shoulder", "r_shoulder", "l_elbow", "r_elbow"]
    return dict(zip(links, sim.link_positions(links)))


def test_zero_posture_hands_hang_below_the_shoulders_by_the_arm_length(sim):
    p = pose(sim)
    for side in "lr":
        hand, shoulder = p[f"{side}_hand_point"], p[f"{side}_shoulder"]
        np.testing.assert_allclose(shoulder - hand, [0.0, 0.0, hm.ARM_LENGTH], atol=TOL)
        assert shoulder[2] == pytest.approx(hm.SHOULDER_HEIGHT, abs=TOL)
    assert p["l_shoulder"][1] == pytest.approx(hm.SHOULDER_HALF_WIDTH, abs=TOL)
    assert p["r_shoulder"][1] == pytest.approx(-hm.SHOULDER_HALF_WIDTH, abs=TOL)


@pytest.mark.parametrize("side", "lr")
def test_shoulder_flexion_90_brings_the_hand_forward_to_shoulder_height(sim, side):
    p = pose(sim, **{f"{side}_shoulder_flexion": math.pi / 2})
    np.testing.assert_allclose(p[f"{side}_hand_point"] - p[f"{side}_shoulder"], [hm.ARM_LENGTH, 0.0, 0.0],
                               atol=TOL)


@pytest.mark.parametrize("side, outward", [("l", 1.0), ("r", -1.0)])
def test_shoulder_abduction_raises_the_arm_sideways_on_both_sides(sim, side, outward):
    p = pose(sim, **{f"{side}_shoulder_abduction": math.pi / 2})
    np.testing.assert_allclose(p[f"{side}_hand_point"] - p[f"{side}_shoulder"],
                               [0.0, outward * hm.ARM_LENGTH, 0.0], atol=TOL)


@pytest.mark.parametrize("side", "lr")
def test_elbow_flexion_brings_the_forearm_forward(sim, side):
    p = pose(sim, **{f"{side}_elbow_flexion": math.pi / 2})
    rel = p[f"{side}_hand_point"] - p[f"{side}_elbow"]
    np.testing.assert_allclose(rel, [hm.FOREARM + hm.HAND_POINT, 0.0, 0.0], atol=TOL)
    assert p[f"{side}_elbow"][2] == pytest.approx(hm.SHOULDER_HEIGHT - hm.UPPER_ARM, abs=TOL)


@pytest.mark.parametrize("side, medial", [("l", -1.0), ("r", 1.0)])
def test_internal_shoulder_rotation_turns_the_forearm_toward_the_body(sim, side, medial):
    # forearm pointing forward, then +90 deg of internal rotation: it points across the body
    p = pose(sim, **{f"{side}_elbow_flexion": math.pi / 2, f"{side}_shoulder_rotation": math.pi / 2})
    rel = p[f"{side}_hand_point"] - p[f"{side}_elbow"]
    np.testing.assert_allclose(rel, [0.0, medial * (hm.FOREARM + hm.HAND_POINT), 0.0], atol=TOL)


@pytest.mark.parametrize("side, medial", [("l", -1.0), ("r", 1.0)])
def test_hand_flexion_and_pronation(sim, side, medial):
    # hanging arm: the palm faces the body, so flexing the hand moves the hand point inwards
    p = pose(sim, **{f"{side}_hand": math.pi / 2})
    wrist = p[f"{side}_shoulder"] - [0.0, 0.0, hm.UPPER_ARM + hm.FOREARM]
    np.testing.assert_allclose(p[f"{side}_hand_point"] - wrist, [0.0, medial * hm.HAND_POINT, 0.0], atol=TOL)
    # forearm forward, pronated by 90 deg: the palm faces down, so flexion moves the hand down
    p = pose(sim, **{f"{side}_elbow_flexion": math.pi / 2, f"{side}_wrist_rotation": math.pi / 2,
                     f"{side}_hand": math.pi / 2})
    wrist = p[f"{side}_elbow"] + [hm.FOREARM, 0.0, 0.0]
    np.testing.assert_allclose(p[f"{side}_hand_point"] - wrist, [0.0, 0.0, -hm.HAND_POINT], atol=TOL)


def test_waist_yaw_turns_the_torso_to_its_left(sim):
    p = pose(sim, waist_yaw=math.pi / 2)
    np.testing.assert_allclose(p["l_shoulder"][:2], [-hm.SHOULDER_HALF_WIDTH, 0.0], atol=TOL)
    np.testing.assert_allclose(p["r_shoulder"][:2], [hm.SHOULDER_HALF_WIDTH, 0.0], atol=TOL)


@pytest.mark.parametrize("joint, axis, expected", [
    ("head_pan", 0, [0.0, 1.0, 0.0]),    # + turns left: the face (x) points to +y
    ("head_tilt", 0, [0.0, 0.0, -1.0]),  # + looks down: the face points down
    ("head_roll", 2, [0.0, 1.0, 0.0]),   # + towards the left shoulder: the top (z) goes to +y
])
def test_head_directions(sim, joint, axis, expected):
    pose(sim, **{joint: math.pi / 2})
    np.testing.assert_allclose(sim.link_rotation("head")[:, axis], expected, atol=1e-5)


def test_forward_kinematics_along_a_trajectory(sim):
    names = ("l_shoulder_flexion",)
    angles = np.linspace(0.0, math.pi / 2, 5)[:, None]
    pos = sim.forward_kinematics(angles, ["l_hand_point"], names)
    assert pos.shape == (5, 1, 3)
    shoulder = np.array([0.0, hm.SHOULDER_HALF_WIDTH, hm.SHOULDER_HEIGHT])
    expected = shoulder + hm.ARM_LENGTH * np.stack(
        [np.sin(angles[:, 0]), np.zeros(5), -np.cos(angles[:, 0])], axis=1)
    np.testing.assert_allclose(pos[:, 0], expected, atol=TOL)


def test_bounds_give_the_robot_height(sim):
    pose(sim)
    lo, hi = sim.bounds()
    assert hi[2] == pytest.approx(hm.ROBOT_HEIGHT, abs=0.005)
    assert lo[2] == pytest.approx(0.0, abs=0.005)  # soles on the floor


def test_two_robots_have_positions_relative_to_their_base():
    with urdf_file() as path, Simulation(path, [(0.0, -0.5, 0.0), (0.0, 0.5, 0.0)]) as two:
        two.set_posture([math.pi / 2], ["l_shoulder_flexion"], robot=1)
        a = two.link_positions(["l_hand_point"], robot=0)[0]
        b = two.link_positions(["l_hand_point"], robot=1)[0]
    np.testing.assert_allclose(a, [0.0, hm.SHOULDER_HALF_WIDTH, hm.SHOULDER_HEIGHT - hm.ARM_LENGTH], atol=TOL)
    np.testing.assert_allclose(b, [hm.ARM_LENGTH, hm.SHOULDER_HALF_WIDTH, hm.SHOULDER_HEIGHT], atol=TOL)


def test_unknown_link_and_bad_urdf(sim, tmp_path):
    with pytest.raises(DataError, match="no link 'wing'"):
        sim.link_positions(["wing"])
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'><visual><geometry><mesh filename='nope.obj'/>"
                   "</geometry></visual></link><joint name='j' type='revolute'/></robot>", encoding="utf-8")
    with pytest.raises(InputError, match="its parent 'None' is not a <link>.*refused before PyBullet"):
        Simulation(bad)  # checked before PyBullet sees it (issue 29)
    bad.write_text("<robot name='x'><link name='a'><visual><geometry><mesh filename='nope.obj'/>"
                   "</geometry></visual></link><link name='b'/><joint name='j' type='revolute'><parent link='a'/>"
                   "<child link='b'/></joint></robot>", encoding="utf-8")
    with pytest.raises(InputError, match="cannot load URDF"):
        Simulation(bad)  # a tree PyBullet refuses (the mesh is missing)


# ----------------------------------------------------------------------------- agreement with the ingest

#: Ingest segment (default skeleton) -> the robot link with that segment's orientation.
SEGMENT_LINKS = {
    "torso": "torso", "head": "head",
    "left_upper_arm": "l_elbow", "left_forearm": "l_wrist", "left_hand": "l_palm",
    "right_upper_arm": "r_elbow", "right_forearm": "r_wrist", "right_hand": "r_palm",
}


def test_robot_takes_the_segment_orientations_the_ingest_measured(sim):
    """Angles the ingest would measure from segment orientations give back those orientations.

    The ingest turns the demonstrator's segment orientations into joint angles by intrinsic XYZ
    Cardan angles of R12 (default skeleton); playing them on the robot must rebuild the same
    orientations, combined DOFs included (e.g. shoulder abduction with flexion).
    """
    from gesturecli.ingest.joint_angles import segment_orientations_from_joint_angles
    from gesturecli.ingest.skeleton import load_skeleton

    skeleton = load_skeleton("default")
    rng = np.random.default_rng(7)
    names = sim.joint_names
    for _ in range(20):
        # +-1 rad keeps the middle Cardan angles (flexion, tilt, elbow) away from +-90 deg, where
        # the decomposition is singular; abduction and elbow flexion within their 0.. limits
        values = np.array([rng.uniform(0.0, 1.2) if n.endswith(("_abduction", "_elbow_flexion"))
                           else rng.uniform(-1.0, 1.0) for n in names])
        segments = segment_orientations_from_joint_angles(values, skeleton, joint_names=names)
        sim.set_posture(values, names)
        for segment, link in SEGMENT_LINKS.items():
            expected = segments[segment].as_matrix()[0]
            np.testing.assert_allclose(sim.link_rotation(link), expected, atol=1e-5, err_msg=segment)


def test_forward_kinematics_does_not_depend_on_the_previous_posture(sim):
    names = ("l_shoulder_flexion",)
    angles = np.linspace(0.0, math.pi / 2, 3)[:, None]
    first = sim.forward_kinematics(angles, ["l_hand_point"], names)
    pose(sim, l_shoulder_abduction=0.8, l_elbow_flexion=1.0)  # left over by an earlier call
    np.testing.assert_array_equal(sim.forward_kinematics(angles, ["l_hand_point"], names), first)
