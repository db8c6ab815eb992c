"""The HOAP-3-like humanoid shipped with gesturecli: dimensions, joint axes, limits, URDF generator.

The paper's robot is a Fujitsu HOAP-3 (about 0.6 m, 8.8 kg, 28 DOFs, of which the 16 upper-body
DOFs play the gestures and the legs hold a standing posture; paper 3.1). This module is the one
home of the numbers of the shipped model and of the code that writes
``gesturecli/data/robot/hoap3_upper.urdf`` from them::

    python -m gesturecli.robot.hoap3_model            # rewrite the shipped URDF
    python -m gesturecli.robot.hoap3_model --check    # exit 1 if the shipped file is stale

Sources (quoted in ``docs/robot.md``):

* Link lengths, joint ranges and masses: the HOAP-3 kinematic description of the RobotToolKit
  simulator (EPFL LASA), published as ``structure.xml`` and ``hoap3.urdf`` in the GitHub
  repository ``chili-epfl/hoap3_description``. The same link lengths (arm 0.111 / 0.111 / 0.171 m,
  leg 0.039 / 0.105 / 0.105 / 0.040 m, body 0.125 / 0.035 m, head 0.103 / 0.015 m, waist
  0.055 / 0.035 m) are quoted from page 6-5 of the HOAP-3 instruction manual in public MATLAB
  models of the robot.
* Overall height 0.6 m, mass 8.8 kg, 28 DOFs: Fujitsu's public specification, as in the paper.

Where no public figure exists (waist yaw range, hand range, hand and wrist masses, the shapes),
the value is an estimate and marked so below.

Frames follow the project conventions: x forward, y left, z up; at zero angles every link frame
is aligned with the torso, the robot stands with its arms hanging along the body. Each joint's
axis is chosen so that the positive directions of ``docs/robot.md`` hold (e.g. shoulder flexion
turns about -y so that +90 deg points the arm forward; abduction turns about +x on the left and
-x on the right so that + raises either arm sideways). Joints sharing a body pair (shoulder,
neck, elbow and wrist rotation) are chained in the order of the intrinsic XYZ Cardan angles the
ingest measures (x first), so the robot takes the demonstrator's segment orientations.
"""

from __future__ import annotations

import math
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

# ----------------------------------------------------------------------------- dimensions (m)

#: HOAP-3 link lengths (RobotToolKit structure.xml; manual p. 6-5).
SHOULDER_HALF_WIDTH = 0.111  # ARM_LINK1: torso centre to shoulder joint, along y
UPPER_ARM = 0.111  # ARM_LINK2: shoulder to elbow
FOREARM = 0.133  # elbow to wrist joint (structure.xml R_EB -> R_WR)
ELBOW_TO_HAND_POINT = 0.171  # ARM_LINK3: elbow to the hand's grip point
HAND_POINT = ELBOW_TO_HAND_POINT - FOREARM  # wrist joint to the grip point, 0.038
NECK_HEIGHT = 0.103  # HEAD_LINK1: shoulder line to the head joints (neck top)
NECK_FORWARD = 0.015  # HEAD_LINK2
WAIST_TO_SHOULDERS = 0.125  # BODY_LINK1
WAIST_TO_HIPS = 0.055  # WAIST_LINK1
HIP_HALF_WIDTH = 0.039  # LEG_LINK1
THIGH = 0.105  # LEG_LINK2
SHIN = 0.105  # LEG_LINK3
ANKLE_TO_SOLE = 0.040  # LEG_LINK4
HEAD_TOP = 0.0725  # head joints to the top of the head (estimate, makes the robot 0.60 m tall)

#: Heights above the floor at the zero posture.
HIP_HEIGHT = ANKLE_TO_SOLE + SHIN + THIGH
PELVIS_HEIGHT = HIP_HEIGHT + WAIST_TO_HIPS
SHOULDER_HEIGHT = PELVIS_HEIGHT + WAIST_TO_SHOULDERS
ROBOT_HEIGHT = SHOULDER_HEIGHT + NECK_HEIGHT + HEAD_TOP
#: Shoulder to the hand's grip point with the arm straight.
ARM_LENGTH = UPPER_ARM + FOREARM + HAND_POINT

#: Link names whose origin is the hand position used for hand paths (paper Fig. 7).
HAND_LINKS = {"left": "l_hand_point", "right": "r_hand_point"}

# ----------------------------------------------------------------------------- joint limits (deg)

#: Joint ranges in the project's sign conventions, degrees, with where each comes from.
#: structure.xml gives each range in its own axis convention; the sign mapping is ours: the
#: larger side of an asymmetric range is the anatomically larger motion (forward flexion, looking
#: down, elbow flexion).
LIMITS_DEG: dict[str, tuple[float, float, str]] = {
    "waist_yaw": (-45.0, 45.0, "estimate: the HOAP-3 waist DOF is a pitch (0..35 deg); the project's "
                               "torso DOF is a yaw"),
    "head_pan": (-60.0, 60.0, "structure.xml H_PAN -60..60"),
    "head_tilt": (-15.0, 45.0, "structure.xml H_TILT -45..15 (sign: + looks down)"),
    "head_roll": (-15.0, 15.0, "structure.xml H_ROLL -15..15"),
    "shoulder_flexion": (-90.0, 140.0, "structure.xml SFE -90..140 (sign: + forward)"),
    "shoulder_abduction": (0.0, 90.0, "structure.xml L_SAA 0..90, R_SAA -90..0 (mirrored)"),
    "shoulder_rotation": (-90.0, 90.0, "structure.xml R_SHR -90..90 (L_SHR -91..91)"),
    "elbow_flexion": (0.0, 115.0, "structure.xml EB -115..0 (sign: + bends)"),
    "wrist_rotation": (-90.0, 90.0, "structure.xml L_WR -90..90 (R_WR listed -60..60)"),
    "hand": (-30.0, 60.0, "estimate: the HOAP-3 1-DOF hand has no public range"),
}

# ----------------------------------------------------------------------------- model description

MATERIALS: dict[str, tuple[float, float, float, float]] = {
    "shell": (0.90, 0.91, 0.93, 1.0),
    "joint": (0.30, 0.32, 0.36, 1.0),
    "accent": (0.22, 0.36, 0.62, 1.0),
    "visor": (0.12, 0.13, 0.16, 1.0),
    "eye": (0.85, 0.85, 0.30, 1.0),
    "left_hand": (0.84, 0.27, 0.20, 1.0),
    "right_hand": (0.16, 0.45, 0.82, 1.0),
}


@dataclass(frozen=True)
class Shape:
    """A primitive visual/collision shape of a link.

    ``size`` is (x, y, z) for a box, (radius, length) for a cylinder (along its local z) and
    (radius,) for a sphere; ``xyz``/``rpy`` place it in the link frame.
    """

    kind: str
    size: tuple[float, ...]
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    material: str = "shell"


@dataclass(frozen=True)
class Link:
    """A rigid link: mass (kg), centre of mass in the link frame, shapes.

    The inertia tensor is that of a solid of the first shape's size and the link's mass, about
    the centre of mass (an approximation: the real distribution is not public).
    """

    name: str
    mass: float
    com: tuple[float, float, float]
    shapes: tuple[Shape, ...] = field(default_factory=tuple)


@dataclass(frozen=True)
class Joint:
    """A joint; ``lower``/``upper`` in radians for revolute joints."""

    name: str
    kind: str  # "revolute" or "fixed"
    parent: str
    child: str
    xyz: tuple[float, float, float]
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    lower: float = 0.0
    upper: float = 0.0


Y_CYLINDER = (math.pi / 2, 0.0, 0.0)  # rpy turning a cylinder's z axis onto y


def _limits(kind: str) -> tuple[float, float]:
    lo, hi, _ = LIMITS_DEG[kind]
    return math.radians(lo), math.radians(hi)


def _leg(side: str, s: float) -> tuple[list[Link], list[Joint]]:
    """A leg with fixed joints (standing posture); masses: structure.xml, hip links summed."""
    p = side[0] + "_"
    links = [
        Link(p + "thigh", 0.0587 + 0.210 + 0.519, (0.0, 0.0, -THIGH / 2), (
            Shape("box", (0.050, 0.052, THIGH - 0.01), (0.0, 0.0, -THIGH / 2)),
            Shape("cylinder", (0.026, 0.056), (0.0, 0.0, 0.0), Y_CYLINDER, "joint"),
        )),
        Link(p + "shin", 0.328, (0.0, 0.0, -SHIN / 2), (
            Shape("box", (0.046, 0.050, SHIN - 0.01), (0.0, 0.0, -SHIN / 2)),
            Shape("cylinder", (0.024, 0.054), (0.0, 0.0, 0.0), Y_CYLINDER, "joint"),
        )),
        Link(p + "foot", 0.195 + 0.154, (0.01, 0.0, -0.03), (
            Shape("box", (0.100, 0.058, 0.020), (0.012, s * 0.005, -ANKLE_TO_SOLE + 0.010), material="accent"),
            Shape("box", (0.040, 0.042, ANKLE_TO_SOLE - 0.020), (0.0, 0.0, -(ANKLE_TO_SOLE - 0.020) / 2),
                  material="joint"),
        )),
    ]
    joints = [
        Joint(p + "hip_fixed", "fixed", "pelvis", p + "thigh", (0.0, s * HIP_HALF_WIDTH, -WAIST_TO_HIPS)),
        Joint(p + "knee_fixed", "fixed", p + "thigh", p + "shin", (0.0, 0.0, -THIGH)),
        Joint(p + "ankle_fixed", "fixed", p + "shin", p + "foot", (0.0, 0.0, -SHIN)),
    ]
    return links, joints


def _arm(side: str, s: float) -> tuple[list[Link], list[Joint]]:
    """An arm: abduction (s x), flexion (-y), rotation at the elbow (-s z), elbow (-y), wrist (-s z), hand (-s x).

    The shoulder's joints come in the order of the project's intrinsic XYZ Cardan angles
    (abduction about x, then flexion about y, then rotation about z: ``R = Rx Ry Rz``), the
    decomposition the ingest uses, so that angles measured on a demonstrator give back the
    same upper-arm orientation; the HOAP-3 has flexion first (the two agree for single-DOF
    motions). As in the HOAP-3, the humeral rotation joint sits at the elbow end of the upper
    arm (the kinematics are those of a rotation at the shoulder). Masses: structure.xml SFE,
    SAA, SHR, EB links; wrist and hand masses are estimates.
    """
    p = side[0] + "_"
    hand_material = "left_hand" if s > 0 else "right_hand"
    links = [
        Link(p + "shoulder", 0.210, (0.0, s * 0.007, 0.0), (
            Shape("cylinder", (0.030, 0.048), (0.0, s * 0.004, 0.0), Y_CYLINDER, "accent"),
        )),
        Link(p + "upper_arm", 0.234, (0.0, 0.0, -0.046), (
            Shape("box", (0.046, 0.046, UPPER_ARM - 0.035), (0.0, 0.0, -UPPER_ARM / 2 - 0.005)),
        )),
        Link(p + "elbow", 0.1965, (0.0, 0.0, 0.0), (
            Shape("cylinder", (0.023, 0.050), (0.0, 0.0, 0.0), Y_CYLINDER, "joint"),
        )),
        Link(p + "forearm", 0.216, (0.0, 0.0, -0.066), (
            Shape("box", (0.042, 0.042, FOREARM - 0.035), (0.0, 0.0, -FOREARM / 2 - 0.004)),
        )),
        Link(p + "wrist", 0.030, (0.0, 0.0, 0.0), (
            Shape("cylinder", (0.018, 0.022), (0.0, 0.0, 0.0), material="joint"),
        )),
        Link(p + "palm", 0.050, (0.0, 0.0, -0.030), (
            Shape("box", (0.044, 0.022, 0.048), (0.0, 0.0, -0.030), material=hand_material),
            Shape("box", (0.012, 0.018, 0.030), (0.026, 0.0, -0.026), material=hand_material),
        )),
        Link(p + "hand_point", 0.001, (0.0, 0.0, 0.0)),
    ]
    joints = [
        Joint(p + "shoulder_abduction", "revolute", "torso", p + "shoulder",
              (0.0, s * SHOULDER_HALF_WIDTH, 0.0), (s, 0.0, 0.0), *_limits("shoulder_abduction")),
        Joint(p + "shoulder_flexion", "revolute", p + "shoulder", p + "upper_arm",
              (0.0, 0.0, 0.0), (0.0, -1.0, 0.0), *_limits("shoulder_flexion")),
        Joint(p + "shoulder_rotation", "revolute", p + "upper_arm", p + "elbow",
              (0.0, 0.0, -UPPER_ARM), (0.0, 0.0, -s), *_limits("shoulder_rotation")),
        Joint(p + "elbow_flexion", "revolute", p + "elbow", p + "forearm",
              (0.0, 0.0, 0.0), (0.0, -1.0, 0.0), *_limits("elbow_flexion")),
        Joint(p + "wrist_rotation", "revolute", p + "forearm", p + "wrist",
              (0.0, 0.0, -FOREARM), (0.0, 0.0, -s), *_limits("wrist_rotation")),
        Joint(p + "hand", "revolute", p + "wrist", p + "palm",
              (0.0, 0.0, 0.0), (-s, 0.0, 0.0), *_limits("hand")),
        Joint(p + "hand_point_fixed", "fixed", p + "palm", p + "hand_point", (0.0, 0.0, -HAND_POINT)),
    ]
    return links, joints


def model() -> tuple[list[Link], list[Joint]]:
    """All links and joints of the shipped model, root (``base_link``, on the floor) first."""
    links = [
        Link("base_link", 0.001, (0.0, 0.0, 0.0)),
        Link("pelvis", 0.417, (0.0, 0.0, -0.02), (
            Shape("box", (0.085, 0.125, 0.060), (0.0, 0.0, -0.026), material="joint"),
        )),
        Link("torso", 3.26, (-0.0495, 0.0009, -0.0408), (
            Shape("box", (0.100, 0.170, 0.150), (-0.005, 0.0, -0.058)),
            Shape("box", (0.050, 0.140, 0.110), (-0.080, 0.0, -0.050), material="accent"),
            Shape("box", (0.010, 0.090, 0.050), (0.048, 0.0, -0.040), material="accent"),
            Shape("cylinder", (0.017, 0.085), (NECK_FORWARD, 0.0, NECK_HEIGHT - 0.0425), material="joint"),
        )),
        Link("neck", 0.071, (0.0, 0.0, 0.0)),
        Link("head_tilt_link", 0.005, (0.0, 0.0, 0.0)),
        Link("head", 0.412, (0.0, 0.0, 0.02), (
            Shape("box", (0.100, 0.106, 0.085), (0.0, 0.0, HEAD_TOP - 0.0425)),
            Shape("box", (0.012, 0.086, 0.034), (0.049, 0.0, 0.030), material="visor"),
            Shape("sphere", (0.010,), (0.055, 0.030, 0.030), material="eye"),
            Shape("sphere", (0.010,), (0.055, -0.030, 0.030), material="eye"),
        )),
    ]
    joints = [
        Joint("base_fixed", "fixed", "base_link", "pelvis", (0.0, 0.0, PELVIS_HEIGHT)),
        Joint("waist_yaw", "revolute", "pelvis", "torso", (0.0, 0.0, WAIST_TO_SHOULDERS), (0.0, 0.0, 1.0),
              *_limits("waist_yaw")),
        # intrinsic XYZ like the ingest's neck angles: roll (x), then tilt (y), then pan (z)
        Joint("head_roll", "revolute", "torso", "neck", (NECK_FORWARD, 0.0, NECK_HEIGHT), (-1.0, 0.0, 0.0),
              *_limits("head_roll")),
        Joint("head_tilt", "revolute", "neck", "head_tilt_link", (0.0, 0.0, 0.0), (0.0, 1.0, 0.0),
              *_limits("head_tilt")),
        Joint("head_pan", "revolute", "head_tilt_link", "head", (0.0, 0.0, 0.0), (0.0, 0.0, 1.0),
              *_limits("head_pan")),
    ]
    for side, s in (("left", 1.0), ("right", -1.0)):
        for part in (_leg, _arm):
            more_links, more_joints = part(side, s)
            links += more_links
            joints += more_joints
    return links, joints


# ----------------------------------------------------------------------------- URDF writer


def _f(x: float) -> str:
    """Fixed, short, platform-independent number formatting."""
    v = float(x)
    return "0" if abs(v) < 1e-12 else f"{v:.6g}"


def _v(values) -> str:
    return " ".join(_f(x) for x in values)


def _inertia(link: Link) -> tuple[float, float, float]:
    """Principal moments (ixx, iyy, izz) of a solid with the first shape's size (a small cube if none)."""
    m = link.mass
    shape = link.shapes[0] if link.shapes else Shape("box", (0.01, 0.01, 0.01))
    if shape.kind == "box":
        x, y, z = shape.size
        moments = (m * (y * y + z * z) / 12, m * (x * x + z * z) / 12, m * (x * x + y * y) / 12)
    elif shape.kind == "cylinder":
        r, h = shape.size
        side = m * (3 * r * r + h * h) / 12
        moments = (side, side, m * r * r / 2)
        if shape.rpy == Y_CYLINDER:
            moments = (side, m * r * r / 2, side)
    else:
        (r,) = shape.size
        moments = (2 * m * r * r / 5,) * 3
    return moments


def _geometry(parent: ET.Element, shape: Shape) -> None:
    geom = ET.SubElement(parent, "geometry")
    if shape.kind == "box":
        ET.SubElement(geom, "box", size=_v(shape.size))
    elif shape.kind == "cylinder":
        ET.SubElement(geom, "cylinder", radius=_f(shape.size[0]), length=_f(shape.size[1]))
    else:
        ET.SubElement(geom, "sphere", radius=_f(shape.size[0]))


def build_urdf() -> str:
    """The shipped URDF as text (deterministic)."""
    links, joints = model()
    robot = ET.Element("robot", name="hoap3_like")
    robot.append(ET.Comment(
        " Generated by `python -m gesturecli.robot.hoap3_model`; edit that module, not this file. "
        "HOAP-3-like humanoid, 16 upper-body DOFs, legs fixed; sources in docs/robot.md. "
    ))
    for name, rgba in MATERIALS.items():
        mat = ET.SubElement(robot, "material", name=name)
        ET.SubElement(mat, "color", rgba=_v(rgba))
    for link in links:
        el = ET.SubElement(robot, "link", name=link.name)
        inertial = ET.SubElement(el, "inertial")
        ET.SubElement(inertial, "origin", xyz=_v(link.com), rpy="0 0 0")
        ET.SubElement(inertial, "mass", value=_f(link.mass))
        ixx, iyy, izz = _inertia(link)
        ET.SubElement(inertial, "inertia", ixx=_f(max(ixx, 1e-7)), ixy="0", ixz="0",
                      iyy=_f(max(iyy, 1e-7)), iyz="0", izz=_f(max(izz, 1e-7)))
        for shape in link.shapes:
            vis = ET.SubElement(el, "visual")
            ET.SubElement(vis, "origin", xyz=_v(shape.xyz), rpy=_v(shape.rpy))
            _geometry(vis, shape)
            ET.SubElement(vis, "material", name=shape.material)
        for shape in link.shapes[:1]:
            col = ET.SubElement(el, "collision")
            ET.SubElement(col, "origin", xyz=_v(shape.xyz), rpy=_v(shape.rpy))
            _geometry(col, shape)
    for joint in joints:
        el = ET.SubElement(robot, "joint", name=joint.name, type=joint.kind)
        ET.SubElement(el, "parent", link=joint.parent)
        ET.SubElement(el, "child", link=joint.child)
        ET.SubElement(el, "origin", xyz=_v(joint.xyz), rpy="0 0 0")
        if joint.kind == "revolute":
            ET.SubElement(el, "axis", xyz=_v(joint.axis))
            ET.SubElement(el, "limit", lower=_f(joint.lower), upper=_f(joint.upper), effort="2",
                          velocity="6")
    ET.indent(robot, space="  ")
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def shipped_path() -> Path:
    """Where the shipped URDF lives in the source tree."""
    return Path(__file__).resolve().parent.parent / "data" / "robot" / "hoap3_upper.urdf"


def main(argv: list[str] | None = None) -> int:
    """Rewrite the shipped URDF (or with ``--check``, report whether it is up to date)."""
    args = sys.argv[1:] if argv is None else argv
    text = build_urdf()
    target = shipped_path()
    if "--check" in args:
        same = target.is_file() and target.read_text(encoding="utf-8") == text
        print(f"{target}: {'up to date' if same else 'STALE: rerun python -m gesturecli.robot.hoap3_model'}")
        return 0 if same else 1
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(text, encoding="utf-8")
    print(f"wrote {target}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
