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
