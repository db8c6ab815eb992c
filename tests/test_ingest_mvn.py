"""MVNX: the file's own calibration, cross-checked against MVN's ``<jointAngle>`` (issue 11, part 2).

MVN writes, per frame, its own joint angles (degrees, three per joint of ``<joints>``). Read here
with ElementTree, independently of gesturecli's reader, they are the reference:

* spine, neck, hips, knees, ankles: ``jointAngle`` is the rotation of the child segment in the
  parent segment's frame, as Euler angles of sequence Y, X, Z in MVN's segment axes (x forward,
  y left, z up; ISB's Z-X-Y) written in the order (x, z, y);
* arms (shoulder, elbow, wrist): the same decomposition of the rotation between ISB segment
  frames, ``R0B(t) C_B`` with ``C_B = R0B(tpose)^T R0B(tpose-isb)`` from the file's calibration
  frames, written (-x, z, -y) on the right and (x, -z, -y) on the left; ``jointAngleXZY`` is the
  X, Y, Z decomposition (ISB X-Z-Y) of the same rotation.
"""

from __future__ import annotations

import functools
import warnings
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gesturecli.ingest.pipeline import ingest
from gesturecli.ingest.skeleton import skeleton_from_dict

NS = {"m": "http://www.xsens.com/mvn/mvnx"}
#: Joints whose jointAngle is the plain relative rotation (the README's list, plus the neck).
TRUNK_AND_LEGS = ("jL5S1", "jL4L3", "jL1T12", "jT9T8", "jT1C7", "jC1Head", "jRightHip", "jRightKnee",
                  "jRightAnkle", "jLeftHip", "jLeftKnee", "jLeftAnkle")
ARMS = ("jRightShoulder", "jRightElbow", "jRightWrist", "jLeftShoulder", "jLeftElbow", "jLeftWrist")


@functools.lru_cache(maxsize=2)
def _mvn(path):
    """MVN's joints (label, parent, child), normal frames' jointAngle and jointAngleXZY, poses."""
    root = ET.parse(path).getroot()
    segments = [s.get("label") for s in root.find(".//m:segments", NS)]
    joints = [(j.get("label"), j.find("m:connector1", NS).text.split("/")[0],
               j.find("m:connector2", NS).text.split("/")[0]) for j in root.find(".//m:joints", NS)]
    angles, xzy, poses = [], [], {}
    for f in root.find(".//m:frames", NS):
        q = np.array(f.find("m:orientation", NS).text.split(), float).reshape(-1, 4)[:, [1, 2, 3, 0]]
        if f.get("type") != "normal":
            poses[f.get("type")] = {seg: Rotation.from_quat(q[i]) for i, seg in enumerate(segments)}
            continue
        angles.append(np.array(f.find("m:jointAngle", NS).text.split(), float).reshape(-1, 3))
        xzy.append(np.array(f.find("m:jointAngleXZY", NS).text.split(), float).reshape(-1, 3))
    return joints, np.array(angles), np.array(xzy), poses


def _skeleton(joints):
    """A skeleton of MVN's own joints, keeping the three angles in MVN's sequence (YXZ)."""
    segs = sorted({s for _, a, b in joints for s in (a, b)})
    return skeleton_from_dict({
        "name": "mvn-check", "segments": {s: {} for s in segs}, "sensors": {s: s for s in segs},
        "joints": [{"name": lab, "proximal": a, "distal": b, "sequence": "YXZ",
                    "dofs": [{"angle": ax, "robot_joint": f"{lab}_{ax}"} for ax in "xyz"]}
                   for lab, a, b in joints],
    })


def _gesturecli_rotations(path, joints):
    """Each joint's rotation rebuilt from gesturecli's Cardan angles (sequence YXZ), per frame."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        demo = ingest([path], skeleton=_skeleton(joints), steps=0).demonstration
    assert demo.metadata["calibration"].startswith("the recording's own frames")
    col = {n: i for i, n in enumerate(demo.joint_names)}
    return {lab: Rotation.from_euler("YXZ", demo.angles[:, [col[f"{lab}_{a}"] for a in "yxz"]])
            for lab, _, _ in joints}


def _mvn_rotation(angles: np.ndarray, side: str, sequence: str = "YXZ") -> Rotation:
    """MVN's rotation from its three written angles (degrees) and the side's sign convention."""
    x, z, y = angles[:, 0], angles[:, 1], angles[:, 2]
    if side == "right":
        x, y = -x, -y
    elif side == "left":
        z, y = -z, -y
    by_axis = {"X": x, "Y": y, "Z": z}
    return Rotation.from_euler(sequence, np.column_stack([by_axis[a] for a in sequence]), degrees=True)


def _error_deg(a: Rotation, b: Rotation) -> np.ndarray:
    return np.degrees((a.inv() * b).magnitude())


@pytest.fixture
def v4(realdata):
    return realdata / "mvnx" / "test_mocap.mvnx"


def test_trunk_and_legs_equal_mvn_joint_angles(v4):
    joints, angles, _, _ = _mvn(v4)
    used = [j for j in joints if j[0] in TRUNK_AND_LEGS]
    ours = _gesturecli_rotations(v4, used)
    labels = [j[0] for j in joints]
    worst = {}
    for lab, _, _ in used:
        ref = _mvn_rotation(angles[:, labels.index(lab)], "trunk")
        worst[lab] = float(np.max(_error_deg(ours[lab], ref)))
    assert len(ours[used[0][0]]) == angles.shape[0] == 112
    assert max(worst.values()) < 0.5, worst  # measured: under 0.001 deg for every joint


def test_arm_angles_are_mvn_angles_in_the_tpose_isb_frames(v4):
    """gesturecli's arm rotations (file frames) turned into MVN's ISB frames give MVN's arm angles."""
    joints, angles, xzy, poses = _mvn(v4)
    used = [j for j in joints if j[0] in ARMS]
    ours = _gesturecli_rotations(v4, used)
    labels = [j[0] for j in joints]

    def isb(seg):
        return poses["tpose"][seg].inv() * poses["tpose-isb"][seg]

    worst = {}
    for lab, parent, child in used:
        rel = isb(parent).inv() * ours[lab] * isb(child)
        side = "right" if "Right" in lab else "left"
        k = labels.index(lab)
        worst[lab] = (float(np.max(_error_deg(rel, _mvn_rotation(angles[:, k], side)))),
                      float(np.max(_error_deg(rel, _mvn_rotation(xzy[:, k], side, "XYZ")))))
        # without the ISB frames the elbow does not match: the frames are the convention
        if lab.endswith("Elbow"):
            assert np.max(_error_deg(ours[lab], _mvn_rotation(angles[:, k], side))) > 5
    assert max(max(v) for v in worst.values()) < 0.5, worst  # measured: under 0.003 deg


def test_mvnx_default_is_the_files_calibration(v4):
    """The right elbow starts 44 deg from MVN's calibrated zero: file frames keep it, first frames zero it."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        file = ingest([v4], skeleton="mvn", steps=0).demonstration
        first = ingest([v4], skeleton="mvn", steps=0, calibration_mode="first-frames").demonstration
        none = ingest([v4], skeleton="mvn", steps=0, calibration_frames=0).demonstration
    col = list(file.joint_names).index("r_elbow_flexion")
    assert abs(np.degrees(file.angles[0, col])) > 15  # measured 22.4 deg (44 deg in all)
    assert abs(np.degrees(first.angles[0, col])) < 1
    np.testing.assert_array_equal(none.angles, file.angles)
    joints, angles, _, poses = _mvn(v4)
    # in the file's tpose frame the right elbow is nearly straight (2.3 deg)
    bend = (poses["tpose"]["RightUpperArm"].inv() * poses["tpose"]["RightForeArm"]).magnitude()
    assert np.degrees(bend) == pytest.approx(2.3, abs=0.1)


def test_tpose_and_npose_calibration_frames(realdata, v4):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tpose = ingest([v4], skeleton="mvn", steps=0, calibration_mode="tpose")
        npose = ingest([realdata / "mvnx" / "Meri-020.mvnx"], skeleton="mvn", steps=0,
                       calibration_mode="npose")
    assert tpose.calibration == "the file's tpose frame"
    assert npose.calibration == "the file's npose frame"
    from gesturecli.errors import DataError

    with pytest.raises(DataError, match="no 'npose' frame"):
        ingest([v4], skeleton="mvn", steps=0, calibration_mode="npose")


def test_mvn_elbow_flexion_is_the_elbow_bend_from_the_segment_positions(v4):
    """The robot's elbow flexion is the angle between the person's upper arm and forearm.

    The reference is independent of any frame convention: MVN's segment positions (each
    segment's origin is its proximal joint). MVN's own Euler flexion (jointAngleXZY), which the
    skeleton's Cardan tables used to give, is not the bend: 27 deg where the left arm bends 79-117.
    """
    from gesturecli.retarget import check

    joints, _, xzy, _ = _mvn(v4)
    labels = [j[0] for j in joints]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        demo = ingest([v4], skeleton="mvn", steps=0).demonstration
    arms = check.mvnx_arms(v4)
    for side in ("left", "right"):
        ours = np.degrees(demo.angles[:, demo.joint_names.index(f"{side[0]}_elbow_flexion")])
        bend = np.degrees(check.arm_figures(arms[side]).bend)
        assert np.max(np.abs(ours - bend)) < 0.5  # measured: 0.01 deg
    euler = xzy[:, labels.index("jLeftElbow"), 2]
    assert np.min(np.abs(np.degrees(demo.angles[:, demo.joint_names.index("l_elbow_flexion")]) - euler)) > 40


# ----------------------------------------------------------------------------- default skeleton

META = ("Meri-020.mvnx", "test_mocap.mvnx")


def _turned_copy(src, dst, psi_deg: float):
    """``src`` with MVN's whole world turned by ``psi_deg`` about its vertical: the person faces
    another way (every frame's segment orientations and positions, calibration frames too)."""
    turn = Rotation.from_euler("z", psi_deg, degrees=True)
    tree = ET.parse(src)
    ET.register_namespace("", NS["m"])
    for f in tree.getroot().find(".//m:frames", NS):
        q = f.find("m:orientation", NS)
        quat = np.array(q.text.split(), float).reshape(-1, 4)[:, [1, 2, 3, 0]]
        quat = (turn * Rotation.from_quat(quat)).as_quat()[:, [3, 0, 1, 2]]
        q.text = " ".join(f"{v:.9f}" for v in quat.ravel())
        p = f.find("m:position", NS)
        if p is not None:
            p.text = " ".join(f"{v:.9f}" for v in turn.apply(np.array(p.text.split(), float).reshape(-1, 3)).ravel())
    tree.write(dst, xml_declaration=True, encoding="utf-8")
    return dst


def _posture_errors(path, demo) -> dict:
    """95th percentiles (deg) of the robot's arm figures against the person's segment positions."""
    from gesturecli.retarget import check
    from gesturecli.robot.hoap3_model import shipped_path

    robot = check.robot_arms(shipped_path(), demo.angles, demo.joint_names)
    return check.check_take(check.mvnx_arms(path), robot)


@pytest.mark.parametrize("name", META)
def test_the_default_ingest_puts_the_robot_in_the_persons_posture(realdata, tmp_path, name):
    """`gesturecli ingest FILE.mvnx -o out.h5`, no option: the skeleton is the one whose arm frames
    are the file's (version 4, test_mocap: mvn; version 3, Meri-020: the default's), so the robot's
    forward kinematics give the person's elbow bends and arm directions in the chest frame.

    Before the skeleton was chosen from the file, test_mocap with no --skeleton took the default
    skeleton: 90 deg off in every arm direction, elbow bends 12-25 deg off; Meri-020 with the mvn
    skeleton (the advice of the old version-3 warning) 90 deg off too.
    """
    from gesturecli.storage import read_demonstration

    from conftest import run_cli

    src, out = realdata / "mvnx" / name, tmp_path / "out.h5"
    proc = run_cli("ingest", src, "-o", out, "--steps", "0")
    assert proc.returncode == 0, proc.stderr
    assert "do not fit" not in proc.stderr
    demo = read_demonstration(out)
    assert demo.metadata["skeleton"].split()[0] == ("mvn" if name == "test_mocap.mvnx" else "default")
    for side, figures in _posture_errors(src, demo).items():
        assert len(figures) == 5
        for figure, p95 in figures.items():
            assert p95 < 4.0, (side, figure, p95)  # measured: at most 3.1 (Meri-020's right forearm)


@pytest.mark.parametrize("name,wrong,right", [("test_mocap.mvnx", "default", "mvn"),
                                              ("Meri-020.mvnx", "mvn", "default")])
def test_a_skeleton_whose_arm_frames_do_not_fit_the_file_is_warned_about(realdata, name, wrong, right):
    path = realdata / "mvnx" / name
    with pytest.warns(UserWarning, match=rf"do not fit skeleton {wrong}: .*left_upper_arm 90 deg.*"
                                         rf"use --skeleton {right}"):
        ingest([path], skeleton=wrong, steps=0, calibration_mode="file")
    with warnings.catch_warnings():
        warnings.filterwarnings("error", message=".*do not fit")
        ingest([path], skeleton=right, steps=0, calibration_mode="file")
        if name == "Meri-020.mvnx":  # calibrated on its npose frame by default: frame_deg plays no part
            ingest([path], skeleton=wrong, steps=0)


def test_limb_bones_are_the_next_segments_origin_in_the_segments_frame():
    from gesturecli.ingest.mvnx import limb_bones

    labels = ["LeftUpperArm", "LeftForeArm", "T8"]
    turn = Rotation.from_euler("x", 90, degrees=True)  # the segment's y axis is the world's z
    quat = np.vstack([turn.as_quat(), Rotation.identity().as_quat(), Rotation.identity().as_quat()])
    frame = ET.fromstring(
        f'<frame xmlns="{NS["m"]}" type="normal">'
        f'<orientation>{" ".join(map(str, quat[:, [3, 0, 1, 2]].ravel()))}</orientation>'
        '<position>0 0 1  0 0 0.7  0 0 1.2</position></frame>')
    bones = limb_bones(frame, labels)
    assert set(bones) == {"LeftUpperArm"}  # the forearm's far end (LeftHand) is not in the file
    np.testing.assert_allclose(bones["LeftUpperArm"], [0.0, -1.0, 0.0], atol=1e-12)  # down = the segment's -y


@pytest.mark.parametrize("psi", [90.0, 180.0, -135.0])
def test_a_person_facing_another_way_gives_the_same_robot_angles(realdata, tmp_path, psi):
    """test_mocap with its whole world turned about the vertical: the heading (T8's x over the first
    frames) turns with it, so the robot's angles and posture are the person's whatever the facing."""
    src = realdata / "mvnx" / "test_mocap.mvnx"
    turned = _turned_copy(src, tmp_path / "turned.mvnx", psi)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a = ingest([src], steps=0).demonstration
        b = ingest([turned], steps=0).demonstration
    assert b.metadata["skeleton"].split()[0] == "mvn"
    assert abs(b.metadata["heading_deg"] - a.metadata["heading_deg"] - psi + 360 * round((
        b.metadata["heading_deg"] - a.metadata["heading_deg"] - psi) / 360)) < 0.01
    diff = np.degrees(np.abs(np.angle(np.exp(1j * (a.angles - b.angles)))))
    assert diff.max() < 0.01, diff.max(axis=0)  # the file keeps 9 decimals
    for figures in _posture_errors(turned, b).values():
        assert max(figures.values()) < 0.5


@pytest.mark.parametrize("name,mode", [("test_mocap.mvnx", "tpose"), ("Meri-020.mvnx", "npose"),
                                       ("Meri-020.mvnx", "tpose")])
def test_a_calibration_frame_is_taken_with_the_limbs_lowered(realdata, name, mode):
    """MVN's calibration frames hold the arms out (the segment positions of both files' frames put
    the upper arms 90 deg from the chest); taken as the neutral pose with the limbs lowered, the
    robot is in the person's posture. Before (the frames taken as they were): 90 deg off in every
    arm direction."""
    path = realdata / "mvnx" / name
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        demo = ingest([path], steps=0, calibration_mode=mode).demonstration
    assert demo.metadata["calibration"] == f"the file's {mode} frame"
    for side, figures in _posture_errors(path, demo).items():
        for figure, p95 in figures.items():
            assert p95 < 4.0, (side, figure, p95)  # measured: 0.0 (test_mocap), 3.1 at most (Meri-020)


def test_mvnx_3s_isb_frames_are_calibrated_on_the_npose_frame_so_the_wrists_start_from_palms_in(realdata):
    """Meri-020 (MVNX 3): its segment frames are ISB's, whose zero is the anatomical position
    (palms forward); in both of its calibration frames the forearm is turned 90 deg about its bone
    from the upper arm. MVN's own elbow angle (jointAngle, middle value: the forearm's rotation
    about its long axis from the anatomical position) reads 120.7 deg (left) and 112.1 (right);
    from the neutral pose (palms toward the thighs) that is 30.7 and 22.1, the robot's wrist
    rotation. Taken in the file's own frames (before) the wrists read 120.7 and 112.1."""
    path = realdata / "mvnx" / "Meri-020.mvnx"
    joints, angles, _, poses = _mvn(path)
    labels = [j[0] for j in joints]
    for side in ("Left", "Right"):  # the 90-deg turn of the calibration frames, about the bone (z)
        rel = poses["npose"][f"{side}UpperArm"].inv() * poses["npose"][f"{side}ForeArm"]
        assert abs(abs(np.degrees(rel.as_rotvec()[2])) - 90.0) < 1.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        demo = ingest([path], steps=0).demonstration
    assert demo.metadata["calibration"] == "the file's npose frame"
    for side, joint in (("Left", "l_wrist_rotation"), ("Right", "r_wrist_rotation")):
        mvn = angles[:, labels.index(f"j{side}Elbow"), 1] - 90.0
        ours = np.degrees(demo.angles[:, demo.joint_names.index(joint)])
        assert np.max(np.abs(ours - mvn)) < 1.0, (side, ours, mvn)  # measured: under 0.1 deg


def test_a_folder_of_mvnx_files_takes_the_skeleton_of_its_files(realdata, tmp_path):
    """`gesturecli ingest take/ -o out.h5`: the folder's .mvnx file chooses the skeleton as it does
    alone (before: the default skeleton, 90 deg off, for any folder input)."""
    folder = tmp_path / "take"
    folder.mkdir()
    (folder / "take.mvnx").symlink_to(realdata / "mvnx" / "test_mocap.mvnx")
    with warnings.catch_warnings():
        warnings.filterwarnings("error", message=".*do not fit")
        demo = ingest([folder], steps=0).demonstration
    assert demo.metadata["skeleton"].split()[0] == "mvn"
    for figures in _posture_errors(realdata / "mvnx" / "test_mocap.mvnx", demo).values():
        assert max(figures.values()) < 0.5


def test_isb_frames_taken_as_they_are_are_warned_about(realdata):
    """--calibration file on Meri-020 (MVNX 3, ISB frames: zero with the palms forward) keeps the
    wrists 90 deg off the neutral pose (120.7 and 112.1 deg, past the robot's +-90 limit): a
    warning says so and names the file's npose frame. test_mocap (MVNX 4) in its own frames: none."""
    meri = realdata / "mvnx" / "Meri-020.mvnx"
    with pytest.warns(UserWarning, match=r"Meri-020\.mvnx: the file's segment frames are ISB's anatomical frames "
                                         r".*90 deg off .*use --calibration npose \(the default\)"):
        demo = ingest([meri], steps=0, calibration_mode="file").demonstration
    wrists = np.degrees(demo.angles[:, [demo.joint_names.index(j) for j in ("l_wrist_rotation", "r_wrist_rotation")]])
    assert np.all(np.abs(wrists) > 60.0)  # the 90-deg offset the warning is about (before the fix: no warning)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        ingest([realdata / "mvnx" / "test_mocap.mvnx"], steps=0, calibration_mode="file")
    assert not [w for w in seen if "ISB" in str(w.message)], [str(w.message) for w in seen]
