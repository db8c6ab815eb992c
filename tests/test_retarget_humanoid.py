"""Any humanoid: retargeting to PyBullet's humanoid/humanoid.urdf (y up, spherical shoulders,
hips, chest, neck and ankles, revolute elbows and knees), arms and legs.

References are independent of the code under test: the person's figures come from the synthetic
segments or the files' own geometry (MVNX segment positions, BVH forward kinematics), the
robot's from PyBullet's forward kinematics of the URDF driven by the ingested angles; a
spherical joint's rotation is checked against a product of matrices written out by hand.
"""

from __future__ import annotations

import ingest_helpers as H
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gesturecli.errors import InputError
from gesturecli.ingest.pipeline import ingest
from gesturecli.retarget import check
from gesturecli.robot.chain import read_tree, spherical_names
from gesturecli.robot.hoap3_model import shipped_path
from gesturecli.robot.simulation import Simulation, base_turn
from gesturecli.robot.urdf import read_urdf, urdf_file

HUMANOID = "humanoid/humanoid.urdf"
SIDES = check.SIDES
MVN_BVH = {"left": ("LeftShoulder", "LeftElbow", "LeftWrist"), "right": ("RightShoulder", "RightElbow", "RightWrist")}
MVN_BVH_LEGS = {"left": ("LeftHip", "LeftKnee", "LeftAnkle"), "right": ("RightHip", "RightKnee", "RightAnkle")}
CMU = {"left": ("LeftArm", "LeftForeArm", "LeftHand"), "right": ("RightArm", "RightForeArm", "RightHand")}
CMU_LEGS = {"left": ("LeftUpLeg", "LeftLeg", "LeftFoot"), "right": ("RightUpLeg", "RightLeg", "RightFoot")}


def _path(urdf):
    with urdf_file(urdf) as p:
        return p


def _rot(axis: str, q: float) -> np.ndarray:
    c, s = np.cos(q), np.sin(q)
    return {"x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
            "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]


def _robot_limbs(urdf, demo, legs=False):
    """The robot's arms (or legs) by PyBullet forward kinematics of the ingested angles."""
    if urdf is None:
        return check.robot_arms(shipped_path(), demo.angles, demo.joint_names)
    if legs:
        return check.robot_arms(_path(urdf), demo.angles, demo.joint_names, check.HUMANOID_LEGS,
                                check.HUMANOID_ROOT, check.HUMANOID_HEADING)
    return check.robot_arms(_path(urdf), demo.angles, demo.joint_names, check.HUMANOID_ARMS,
                            check.HUMANOID_CHEST, check.HUMANOID_HEADING)


# ----------------------------------------------------------------------------- the URDF


def test_the_humanoid_urdf_is_read_with_its_nul_padding_and_spherical_joints_have_three_columns():
    path = _path(HUMANOID)
    assert path.read_bytes().endswith(b"\0")  # why the padding is dropped
    tree = read_tree(path)
    assert tree.name == "dumpUrdf" and tree.joints["right_shoulder"].kind == "spherical"
    names = read_urdf(path).joint_names
    assert names.count("right_elbow") == 1 and "right_shoulder" not in names
    for joint in ("chest", "neck", "right_shoulder", "left_hip", "right_ankle"):
        assert all(n in names for n in spherical_names(joint))
    assert len(names) == 8 * 3 + 4  # 8 spherical joints, 2 elbows, 2 knees


def test_a_nul_byte_inside_a_urdf_is_refused_naming_its_offset(tmp_path):
    text = b'<robot name="r"><link name="a"/>\0<link name="b"/></robot>'
    bad = tmp_path / "bad.urdf"
    bad.write_bytes(text)
    for read in (read_tree, read_urdf):
        with pytest.raises(InputError, match=r"NUL byte at offset 32"):
            read(bad)
    padded = tmp_path / "padded.urdf"
    padded.write_bytes(b'<robot name="r"><link name="a"/></robot>\n\0\0')
    assert read_tree(padded).root == "a"


def test_a_spherical_joint_turns_by_rz_rx_ry_of_its_three_columns():
    """PyBullet's spherical joint, driven from the columns, against Rz(q_z) Rx(q_x) Ry(q_y) by hand."""
    rng = np.random.default_rng(3)
    with Simulation(_path(HUMANOID)) as sim:
        for _ in range(20):
            q = rng.uniform(-np.pi, np.pi, 3)
            sim.set_posture(q, spherical_names("left_shoulder"))
            got = sim.link_rotation("chest").T @ sim.link_rotation("left_shoulder")
            want = _rot("z", q[0]) @ _rot("x", q[1]) @ _rot("y", q[2])
            assert np.max(np.abs(got - want)) < 1e-6


def test_render_up_stands_a_y_up_robot_on_the_floor():
    assert np.allclose(Rotation.from_quat(base_turn((0, 1, 0))).apply([[0, 1, 0], [1, 0, 0]]), [[0, 0, 1], [1, 0, 0]])
    assert np.allclose(Rotation.from_quat(base_turn((0, 0, -1))).apply([0, 0, -1]), [0, 0, 1])
    assert np.allclose(base_turn((0, 0, 1)), [0, 0, 0, 1])
    with Simulation(_path(HUMANOID), up=(0, 1, 0)) as sim:
        pos = sim.link_positions(["neck", "chest", "root", "left_ankle", "right_shoulder"])
    assert pos[0, 2] > pos[1, 2] > pos[2, 2] > pos[3, 2]  # head above chest above pelvis above feet
    assert pos[4, 1] < 0  # its right (z) is the world's right (-y): x forward, z up


# ----------------------------------------------------------------------------- synthetic people


def _legs(rng, m: int) -> dict:
    """Random leg postures: the thigh forward 70 deg to back 30, out 35, in 15, twisted +-30; the
    knee bent 15-115 deg backwards with up to 10 deg of varus/valgus and the shank twisted +-30;
    the foot turned up to 20 deg."""
    out = {}
    for side, s in (("left", 1.0), ("right", -1.0)):
        thigh = Rotation.from_euler("XYZ", np.column_stack([s * rng.uniform(-0.26, 0.6, m), rng.uniform(-1.2, 0.5, m),
                                                            rng.uniform(-0.5, 0.5, m)]))
        knee = Rotation.from_euler("YXZ", np.column_stack([rng.uniform(0.26, 2.0, m), rng.uniform(-0.17, 0.17, m),
                                                           rng.uniform(-0.5, 0.5, m)]))
        out[f"{side}_thigh"] = thigh
        out[f"{side}_shank"] = thigh * knee
        out[f"{side}_foot"] = thigh * knee * Rotation.from_euler("XYZ", rng.uniform(-0.35, 0.35, (m, 3)))
    return out


def _person(n: int, seed: int, facing: float, legs: bool = True) -> dict:
    """The arms of tests/test_retarget.py's synthetic person (carrying angles up to 25 deg,
    pronation +-90, the trunk leaning up to 10 deg) and random leg postures; 40 neutral frames."""
    from test_retarget import _person as arms_of

    segs = arms_of(n, seed, facing)
    if legs:
        face = Rotation.from_euler("z", facing)
        for k, v in _legs(np.random.default_rng(seed + 100), n - 40).items():
            segs[k] = face * Rotation.concatenate([Rotation.identity(40), v])
    return segs


def _person_limbs(segs, legs=False) -> dict:
    """The person's figures from the segments: limbs along -z, the chest along +z (legs: from the vertical)."""
    out = {}
    for side in SIDES:
        a, b = (f"{side}_thigh", f"{side}_shank") if legs else (f"{side}_upper_arm", f"{side}_forearm")
        up, low = segs[a].apply([0, 0, -1]), segs[b].apply([0, 0, -1])
        knee = 0.45 * up
        if legs:
            out[side] = check.Arm(np.zeros_like(up), knee, knee + 0.42 * low, np.tile([0.0, 0.0, 1.0], (len(up), 1)))
        else:
            out[side] = check.Arm(np.zeros_like(up), knee, knee + 0.4 * low, segs["torso"].apply([0, 0, 1]),
                                  segs["torso"].as_matrix())
    return out


@pytest.mark.parametrize("urdf", [None, HUMANOID], ids=["hoap3", "humanoid"])
@pytest.mark.parametrize("seed", [0, 1])
def test_synthetic_people_in_random_arm_and_leg_postures_within_1_deg(tmp_path, urdf, seed):
    """Through ingest (a CSV of sensors mounted at random, calibrated on the neutral frames, any
    facing): the elbow bend, the upper arm's and forearm's elevations and directions in the chest
    frame, and on the humanoid the knee bend and the thigh's and shank's elevations, within 1 deg
    on every frame (the legs' streams are ignored by the HOAP-3-like robot, which has none)."""
    n = 240
    rng = np.random.default_rng(seed + 20)
    segs = _person(n, seed, facing=float(rng.uniform(-np.pi, np.pi)))
    demo = H.ingest_mounted_person(tmp_path / "person.csv", segs, rng, robot=urdf)
    parts = [False, True] if urdf is not None else [False]
    for legs in parts:
        person, robot = _person_limbs(segs, legs), _robot_limbs(urdf, demo, legs)
        for side in SIDES:
            errors = check.compare(check.arm_figures(person[side]), check.arm_figures(robot[side]))
            assert len(errors) == (3 if legs else 5)
            for figure, err in errors.items():
                assert np.max(err[40:]) < 1.0, (legs, side, figure, float(np.max(err[40:])))
    if urdf is not None:  # the feet: the ankles have three freedoms, the foot's orientation is followed
        import json

        dropped = json.loads(demo.metadata["retarget_dropped_rms_deg"])
        assert dropped["left_foot"] < 0.1 and dropped["right_foot"] < 0.1 and dropped["torso"] < 0.1


def test_a_recording_of_the_arms_leaves_the_humanoids_legs_at_zero_and_says_so(tmp_path):
    n = 100
    segs = _person(n, 4, facing=0.3, legs=False)
    path = H.write_orientation_csv(tmp_path / "arms.csv", np.arange(n) / 100.0, segs)
    with pytest.warns(UserWarning, match=r"left_thigh.*not recorded: the joints moving .*left_hip.* stay at zero"):
        demo = ingest([path], steps=0, calibration_frames=40, heading="torso:x", robot=HUMANOID).demonstration
    assert "left_knee" not in demo.joint_names and "left_elbow" in demo.joint_names


# ----------------------------------------------------------------------------- shared takes


@pytest.fixture(scope="module")
def takes():
    paths = H.shared_takes()
    mvnx, mvn_bvh, pymo = paths["mvnx"], paths["mvn_bvh"], paths["pymo"]
    return {
        "mvnx": (H.quiet_ingest([mvnx], skeleton="mvn", robot=HUMANOID).demonstration,
                 check.mvnx_arms(mvnx), check.mvnx_arms(mvnx, legs=True)),
        "mvn_bvh": (H.quiet_ingest([mvn_bvh], robot=HUMANOID).demonstration,
                    check.bvh_arms(mvn_bvh, MVN_BVH, ("Chest4", "Neck")), check.bvh_arms(mvn_bvh, MVN_BVH_LEGS, None)),
        "pymo": (H.quiet_ingest([pymo], robot=HUMANOID).demonstration,
                 check.bvh_arms(pymo, CMU, ("Spine", "Head")), check.bvh_arms(pymo, CMU_LEGS, None)),
    }


@pytest.mark.parametrize("take", ["mvnx", "mvn_bvh", "pymo"])
def test_shared_takes_on_the_humanoid_within_5_deg_at_the_95th_percentile(takes, take):
    """Arms (bend, elevations; directions in the chest frame for MVNX) and legs (knee bend, thigh
    and shank elevations from the vertical)."""
    demo, arms, legs = takes[take]
    for person, robot, n in ((arms, _robot_limbs(HUMANOID, demo), 5 if take == "mvnx" else 3),
                             (legs, _robot_limbs(HUMANOID, demo, legs=True), 3)):
        robot = {s: check.Arm(a.shoulder, a.elbow, a.wrist, a.chest_axis,
                              a.chest_frame if person[s].chest_frame is not None else None) for s, a in robot.items()}
        result = check.check_take(person, robot)
        for side in SIDES:
            assert len(result[side]) == n
            for figure, p95 in result[side].items():
                assert p95 < 5.0, (take, side, figure, p95)  # measured: at most 1.44 (PyMO's right shank)


def test_mvnx_and_its_bvh_export_give_the_same_humanoid_angles(takes):
    a = takes["mvnx"][0]
    b = takes["mvn_bvh"][0]
    assert a.joint_names == b.joint_names and a.angles.shape == b.angles.shape
    diff = np.degrees(np.abs(np.angle(np.exp(1j * (a.angles[1:] - b.angles[1:])))))
    assert diff.max() < 2.0  # measured: 0.63 deg (chest_y, the heading from frames 0-9), hips 0.61, else 0.2


def test_render_plays_the_humanoid(tmp_path, realdata):
    from conftest import assert_clean_error, run_cli

    demo = tmp_path / "walk.h5"
    res = run_cli("ingest", str(realdata / "bvh" / "pymo_AV_8Walk_Meredith_HVHA_Rep1.bvh"), "-o", str(demo),
                  "--robot", HUMANOID, "--quiet")
    assert res.returncode == 0, res.stderr
    out = tmp_path / "frames"
    res = run_cli("render", str(demo), "--robot", HUMANOID, "--up", "+y", "-o", str(out), "--frames", "2",
                  "--quiet")
    assert res.returncode == 0, res.stderr
    assert len(list(out.glob("*.png"))) == 2
    res = run_cli("render", str(demo), "--robot", HUMANOID, "--up", "w", "-o", str(tmp_path / "x"), "--quiet")
    assert_clean_error(res, 2)
    assert "--up must be one of" in res.stderr and not (tmp_path / "x").exists()
