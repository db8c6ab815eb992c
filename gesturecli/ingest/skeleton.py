"""Skeleton files: which sensor is on which body segment, and how joints become robot angles.

A skeleton (TOML, schema in ``docs/skeleton.md``) declares

* the body **segments** (torso, upper arms, ...), each with name aliases used
  to recognise a sensor stream by its name (file name, ROS topic, frame_id,
  MVN segment label, CSV column prefix);
* an explicit **sensor** table mapping sensor ids, topics, frame_ids, MVN
  labels or CSV prefixes to segments;
* the **joints**: proximal and distal segment (``world`` is the calibrated
  neutral heading frame), the Cardan sequence (``XYZ``, the paper's), and for
  each kept angle the robot joint it becomes, with a sign and an offset:
  ``robot = sign * angle + offset``;
* which joints are **hinge-like** (elbows, knees: ``hinge = "y"`` names the
  flexion angle) and whether their flexion axis is identified from the motion
  (``functional = true``);
* the **calibration** heading rule and the **kinesthetic** rename table.

This module reads and validates the file into frozen dataclasses; it does no
numerical work. Shipped skeletons live in ``gesturecli/data/skeletons``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace
from functools import cache
from pathlib import Path

from gesturecli.errors import InputError
from gesturecli.fileio import check_input, load_toml
from gesturecli.joints import ROBOT_JOINTS

#: Reserved proximal name: the neutral heading frame found by calibration.
WORLD = "world"
#: Heading rules: estimated (hinge joints, then the forward rule), from the hinge joints only,
#: or the world's x axis; ``"<segment>:<axis>"`` is the other form.
HEADING_METHODS = ("auto", "hinge", WORLD)
#: The axes a ``"<segment>:<axis>"`` heading rule may name.
HEADING_AXES = ("x", "y", "z", "-x", "-y", "-z")
#: Skeletons shipped with the package, by name.
SHIPPED = ("default", "mvn", "bvh", "leg", "opensim-body", "opensim-lower")

_AXES = ("x", "y", "z")
_TOP_KEYS = {"name", "description", "extends", "segments", "sensors", "joints", "calibration",
             "kinesthetic", "only_joints", "drop_joints", "retarget"}
_JOINT_KEYS = {"name", "proximal", "distal", "sequence", "dofs", "hinge", "functional"}
_DOF_KEYS = {"angle", "robot_joint", "sign", "offset", "offset_deg"}
_SEGMENT_KEYS = {"aliases", "frame_deg"}
_CALIBRATION_KEYS = {"heading", "forward"}
_KINESTHETIC_KEYS = {"rename"}
_RETARGET_KEYS = {"neutral", "robots"}
_ROBOT_KEYS = {"root", "links", "ends", "up", "forward"}
#: Signed axis names of [retarget.neutral] and their directions.
_SIGNED_AXES = {"+x": (1.0, 0.0, 0.0), "-x": (-1.0, 0.0, 0.0), "+y": (0.0, 1.0, 0.0),
                "-y": (0.0, -1.0, 0.0), "+z": (0.0, 0.0, 1.0), "-z": (0.0, 0.0, -1.0)}


@dataclass(frozen=True)
class RobotDrive:
    """Which links of one robot (by the URDF's ``<robot name>``) each segment drives.

    ``root`` is the robot link standing for the heading frame; ``links`` segment -> links;
    ``ends`` segment -> the link at the far end of its limb (segments no other one follows);
    ``up``, ``forward``: the root link's axes pointing up and forward (unit, square; default
    ``+z``, ``+x``; PyBullet's humanoid is y up).
    """

    root: str
    links: dict[str, tuple[str, ...]]
    ends: dict[str, str] = field(default_factory=dict)
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    forward: tuple[float, float, float] = (1.0, 0.0, 0.0)


@dataclass(frozen=True)
class RetargetSpec:
    """A skeleton's ``[retarget]`` table (docs/skeleton.md#retarget).

    ``neutral``: segment -> its limb direction at the neutral pose (heading frame);
    ``robots``: robot name -> :class:`RobotDrive`.
    """

    neutral: dict[str, tuple[float, float, float]]
    robots: dict[str, RobotDrive]


@dataclass(frozen=True)
class DofSpec:
    """One kept Cardan angle of a joint and the robot joint it becomes.

    ``robot_angle = sign * cardan_angle[axis] + offset`` (radians).
    """

    axis: str
    robot_joint: str
    sign: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class JointSpec:
    """An anatomical joint: the distal segment's rotation in the proximal one's frame.

    ``hinge`` names the Cardan angle (``"x"`` or ``"y"``, horizontal at the
    neutral pose) that is the flexion of a hinge-like joint (elbow, knee):
    such joints give the heading (:func:`~.joint_angles.heading_from_hinges`).
    ``functional`` replaces the segments' axes by the flexion axis identified
    from the motion (:func:`~.joint_angles.functional_hinge_axes`).
    """

    name: str
    proximal: str
    distal: str
    sequence: str = "XYZ"
    dofs: tuple[DofSpec, ...] = ()
    hinge: str = ""
    functional: bool = False

    @property
    def flexion(self) -> DofSpec | None:
        """The kept angle that is the hinge's flexion (None when not a hinge or not kept)."""
        return next((d for d in self.dofs if d.axis == self.hinge), None) if self.hinge else None

    def angle_index(self, axis: str) -> int:
        """Position of a rotation axis (``"x"``, ``"y"`` or ``"z"``) in :attr:`sequence`."""
        return self.sequence.lower().index(axis)


@dataclass(frozen=True)
class HeadingRule:
    """A calibration heading rule, parsed once (:func:`parse_heading`): which way the demonstrator faced.

    Attributes
    ----------
    method : str
        ``"auto"`` (from the hinge joints, else the skeleton's forward rule), ``"hinge"`` (the
        hinge joints only), ``"world"`` (the world's x axis) or ``"axis"`` (forward is the
        horizontal projection of one axis of one segment's sensor).
    segment : str
        With ``"axis"``: the segment ("" otherwise).
    axis : str
        With ``"axis"``: one of :data:`HEADING_AXES` ("" otherwise).
    """

    method: str
    segment: str = ""
    axis: str = ""

    def __str__(self) -> str:
        """The rule as written: ``auto``, ``hinge``, ``world`` or ``<segment>:<axis>``."""
        return f"{self.segment}:{self.axis}" if self.method == "axis" else self.method

    @property
    def vector(self) -> tuple[float, float, float]:
        """With ``"axis"``: the unit vector of the sensor axis in the sensor's frame, shape (3,)."""
        v = [0.0, 0.0, 0.0]
        v["xyz".index(self.axis[-1])] = -1.0 if self.axis.startswith("-") else 1.0
        return (v[0], v[1], v[2])


@dataclass(frozen=True)
class Skeleton:
    """A validated skeleton file.

    Attributes
    ----------
    name, description : str
    segments : dict of str to tuple of str
        Segment name -> aliases (lower case) recognised in stream names.
    sensors : dict of str to str
        Explicit stream name (sensor id, topic, frame_id, label, prefix) -> segment.
    joints : tuple of JointSpec
        In file order; a segment is the distal of at most one joint.
    heading : HeadingRule
        Calibration heading rule: ``auto`` (default: from the hinge joints,
        else the ``forward`` rule), ``hinge``, ``world`` or ``<segment>:<axis>``.
    forward : HeadingRule or None
        ``<segment>:<axis>`` rule used by ``auto`` when no hinge joint moves
        enough (None: none).
    frames : dict of str to tuple of float
        Segment -> intrinsic XYZ angles (degrees) of the rotation from a file's
        own segment frame to the skeleton's (used with ``--calibration file``:
        MVN's arm frames are aligned in the T-pose, the skeleton's in the
        neutral pose).
    rename : dict of str to str
        Kinesthetic joint name in a log -> robot joint name.
    source : str
        Where the skeleton was read from.
    """

    name: str
    description: str
    segments: dict[str, tuple[str, ...]]
    sensors: dict[str, str]
    joints: tuple[JointSpec, ...]
    heading: HeadingRule = field(default_factory=lambda: HeadingRule("auto"))
    rename: dict[str, str] = field(default_factory=dict)
    source: str = ""
    forward: HeadingRule | None = None
    frames: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    retarget: RetargetSpec | None = None

    @property
    def hinges(self) -> tuple[JointSpec, ...]:
        """Hinge-like joints between two segments whose flexion angle is kept."""
        return tuple(j for j in self.joints if j.flexion is not None and j.proximal != WORLD)

    @property
    def robot_joints(self) -> tuple[str, ...]:
        """Robot joint names the skeleton produces: canonical order first, then the others."""
        names = [d.robot_joint for j in self.joints for d in j.dofs]
        known = [n for n in ROBOT_JOINTS if n in names]
        return tuple(known + [n for n in names if n not in ROBOT_JOINTS])

    @property
    def used_segments(self) -> tuple[str, ...]:
        """Segments some joint needs (proximal or distal), in declaration order."""
        used = {s for j in self.joints for s in (j.proximal, j.distal)} - {WORLD}
        return tuple(s for s in self.segments if s in used)

    def joint_order(self) -> tuple[JointSpec, ...]:
        """Joints ordered so that each proximal segment is placed before it is used."""
        placed = {WORLD} | (set(self.segments) - {j.distal for j in self.joints})
        order: list[JointSpec] = []
        pending = list(self.joints)
        while pending:
            ready = [j for j in pending if j.proximal in placed]
            if not ready:  # validated away in _build; kept as a guard
                raise InputError(f"skeleton {self.source}: joints form a cycle: "
                                 f"{', '.join(j.name for j in pending)}")
            for j in ready:
                order.append(j)
                placed.add(j.distal)
                pending.remove(j)
        return tuple(order)


# ----------------------------------------------------------------------------- loading


def shipped_path(name: str) -> Path:
    """Path of a shipped skeleton file by name (``default``, ``mvn``)."""
    from importlib.resources import files

    return Path(str(files("gesturecli") / "data" / "skeletons" / f"{name}.toml"))


def load_skeleton(spec: str | Path | None = None) -> Skeleton:
    """Load and validate a skeleton: a shipped name or a TOML file path.

    Parameters
    ----------
    spec : str or Path, optional
        ``"default"`` (the paper's 8-sensor, 16-DOF set-up; also when None),
        ``"mvn"`` (Xsens MVN segment labels), ``"bvh"`` (BVH joint names), or the path
        of a TOML file.

    Returns
    -------
    Skeleton

    Raises
    ------
    InputError
        Missing file, TOML syntax error, unknown key, undeclared segment,
        duplicate robot joint, invalid sequence, sign or axis, naming the
        file and the place.
    """
    return _load(spec, seen=())


def _load(spec: str | Path | None, seen: tuple[str, ...]) -> Skeleton:
    text_spec = "default" if spec is None else str(spec)
    if text_spec in SHIPPED:
        return _shipped(text_spec)
    return _load_file(Path(text_spec), text_spec, seen)


@cache
def _shipped(name: str) -> Skeleton:
    """A shipped skeleton, read once per process (every ingest of the sample bags loads ``default``).

    Package data, which does not change under a running process; the skeleton is frozen, and a
    skeleton made from it (``extends``, ``--map``) copies its tables rather than changing them.
    """
    return _load_file(shipped_path(name), name, seen=())


def _load_file(path: Path, text_spec: str, seen: tuple[str, ...]) -> Skeleton:
    if not path.exists():
        hint = "" if text_spec.endswith(".toml") or "/" in text_spec else \
            f" (shipped skeletons: {', '.join(SHIPPED)})"
        raise InputError(f"skeleton {text_spec} does not exist{hint}")
    if path.is_dir():
        raise InputError(f"skeleton {path} is a folder, not a TOML file")
    check_input(path, "skeleton")
    key = str(path.resolve())
    if key in seen:
        raise InputError(f"skeleton {path}: 'extends' loops back to itself")
    data = load_toml(path, "skeleton")
    base = None
    if "extends" in data:
        parent = data["extends"]
        if not isinstance(parent, str):
            raise InputError(f"skeleton {path}: 'extends' must be a skeleton name or path")
        if parent not in SHIPPED and not Path(parent).is_absolute():
            parent = str(path.parent / parent)
        base = _load(parent, seen + (key,))
    return _build(data, str(path), base)


def skeleton_from_dict(data: dict, source: str = "<dict>") -> Skeleton:
    """Validate a skeleton given as the dictionary a TOML file parses to."""
    return _build(data, source, None)


def _check_keys(table: object, allowed: set[str], where: str) -> dict:
    if not isinstance(table, dict):
        raise InputError(f"{where} must be a table")
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise InputError(f"{where}: unknown key(s) {unknown}; allowed: {sorted(allowed)}")
    return table


def _norm_alias(name: str) -> str:
    return "_".join(tokens(name))


def tokens(name: str) -> tuple[str, ...]:
    """Lower-case alphanumeric tokens of a stream or alias name.

    ``"/imu/left_upper_arm/data"`` -> ``("imu", "left", "upper", "arm", "data")``;
    camel case is split too (``"LeftUpperArm"`` -> ``("left", "upper", "arm")``).
    """
    spaced = re.sub(r"(?<=[a-z])(?=[A-Z])", " ", str(name))
    return tuple(t for t in re.split(r"[^0-9a-z]+", spaced.lower()) if t)


def _build(data: dict, source: str, base: Skeleton | None) -> Skeleton:
    where = f"skeleton {source}"
    _check_keys(data, _TOP_KEYS, where)
    segments, frames = _build_segments(data, where, base)
    sensors = _build_sensors(data, where, base, segments)
    joint_list = _build_joints(data, where, base, segments)
    heading, forward = _build_calibration(data, where, base, segments)
    rename = _build_rename(data, where, base)
    retarget = _build_retarget(data, where, base, segments)
    name = data.get("name", base.name if base else Path(source).stem)
    description = data.get("description", base.description if base else "")
    if not isinstance(name, str) or not isinstance(description, str):
        raise InputError(f"{where}: 'name' and 'description' must be strings")
    skeleton = Skeleton(name=name, description=description, segments=segments, sensors=sensors,
                        joints=joint_list, heading=heading, rename=rename, source=source,
                        forward=forward, frames=frames, retarget=retarget)
    if "only_joints" in data or "drop_joints" in data:
        only, drop = (_name_list(data, key, where) for key in ("only_joints", "drop_joints"))
        skeleton = select_joints(skeleton, only if "only_joints" in data else None, drop, where)
    return skeleton


def _name_list(data: dict, key: str, where: str) -> list[str]:
    names = data.get(key, [])
    if not isinstance(names, list) or not all(isinstance(n, str) and n for n in names):
        raise InputError(f"{where}: '{key}' must be a list of joint names")
    return names


def select_joints(skeleton: Skeleton, only: list[str] | None = None, drop: list[str] | None = None,
                  where: str = "") -> Skeleton:
    """The skeleton with some joints kept (``only``) or left out (``drop``).

    A name is a ``[[joints]]`` name (the whole joint) or an output joint (``robot_joint``: that
    kept angle only; a joint left with none is left out). The segments, sensors and frames of the
    joints left out go with them.

    Raises
    ------
    InputError
        A name that is neither, nothing left, or a heading rule on a segment left out.
    """
    where = where or f"skeleton {skeleton.name}"
    outputs = {d.robot_joint for j in skeleton.joints for d in j.dofs}
    unknown = [n for n in [*(only or []), *(drop or [])] if n not in outputs
               and n not in {j.name for j in skeleton.joints}]
    if unknown:
        raise InputError(f"{where}: only_joints/drop_joints name(s) {unknown} are neither joints "
                         f"({', '.join(j.name for j in skeleton.joints)}) nor output joints")

    def kept(joint_name: str, dof: str) -> bool:
        chosen = only is None or joint_name in only or dof in only
        return chosen and joint_name not in (drop or []) and dof not in (drop or [])

    joints = tuple(replace(j, dofs=dofs) for j in skeleton.joints
                   if (dofs := tuple(d for d in j.dofs if kept(j.name, d.robot_joint))))
    if not joints:
        raise InputError(f"{where}: only_joints/drop_joints leave no joint")
    joints = tuple(replace(j, hinge="", functional=False) if j.hinge and j.flexion is None else j
                   for j in joints)
    used = {s for j in joints for s in (j.proximal, j.distal)} - {WORLD}
    out = replace(skeleton, joints=joints, segments={k: v for k, v in skeleton.segments.items() if k in used},
                  sensors={k: v for k, v in skeleton.sensors.items() if v in used},
                  frames={k: v for k, v in skeleton.frames.items() if k in used},
                  forward=skeleton.forward if skeleton.forward is not None and skeleton.forward.segment in used
                  else None)
    if out.heading.method == "axis" and out.heading.segment not in used:
        raise InputError(f"{where}: [calibration] heading {out.heading!r} names a segment left out")
    return out


def _build_segments(data: dict, where: str, base: Skeleton | None) -> tuple[dict, dict]:
    """The ``[segments]`` table (over the base's): segment -> aliases, and segment -> frame_deg."""
    segments: dict[str, tuple[str, ...]] = dict(base.segments) if base else {}
    frames: dict[str, tuple[float, float, float]] = dict(base.frames) if base else {}
    raw_segments = data.get("segments", {})
    if not isinstance(raw_segments, dict):
        raise InputError(f"{where}: [segments] must be a table of segment tables")
    for seg, spec in raw_segments.items():
        if seg == WORLD:
            raise InputError(f"{where}: [segments]: '{WORLD}' is reserved for the calibrated heading frame")
        spec = _check_keys(spec, _SEGMENT_KEYS, f"{where}: [segments.{seg}]")
        if "frame_deg" in spec:
            frame = spec["frame_deg"]
            if not (isinstance(frame, list) and len(frame) == 3
                    and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in frame)):
                raise InputError(f"{where}: [segments.{seg}] frame_deg must be three numbers (intrinsic "
                                 "x, y, z rotations in degrees)")
            frames[seg] = (float(frame[0]), float(frame[1]), float(frame[2]))
        if "aliases" not in spec and seg in segments:
            continue  # an extending skeleton that only sets the frame keeps the base's aliases
        aliases = spec.get("aliases", [])
        if not isinstance(aliases, list) or not all(isinstance(a, str) and tokens(a) for a in aliases):
            raise InputError(f"{where}: [segments.{seg}] aliases must be a list of non-empty names")
        segments[seg] = tuple(dict.fromkeys([_norm_alias(seg)] + [_norm_alias(a) for a in aliases]))
    if not segments:
        raise InputError(f"{where}: no [segments] declared")
    return segments, frames


def _build_sensors(data: dict, where: str, base: Skeleton | None, segments: dict) -> dict[str, str]:
    """The ``[sensors]`` table (over the base's): sensor -> segment."""
    sensors: dict[str, str] = dict(base.sensors) if base else {}
    raw_sensors = data.get("sensors", {})
    if not isinstance(raw_sensors, dict):
        raise InputError(f"{where}: [sensors] must be a table of 'sensor = \"segment\"'")
    for sensor, seg in raw_sensors.items():
        if not isinstance(seg, str) or seg not in segments:
            raise InputError(f"{where}: [sensors] '{sensor}' maps to {seg!r}, which is not a "
                             f"declared segment ({', '.join(segments)})")
        sensors[str(sensor)] = seg
    return sensors


def _build_joints(data: dict, where: str, base: Skeleton | None, segments: dict) -> tuple[JointSpec, ...]:
    """The ``[[joints]]`` (merged by name with the base's), checked to form a tree."""
    joints: dict[str, JointSpec] = {j.name: j for j in base.joints} if base else {}
    raw_joints = data.get("joints", [])
    if not isinstance(raw_joints, list):
        raise InputError(f"{where}: 'joints' must be an array of tables ([[joints]])")
    for i, raw in enumerate(raw_joints):
        jw = f"{where}: joints[{i}]"
        raw = _check_keys(raw, _JOINT_KEYS, jw)
        joint = _build_joint(raw, jw, segments)
        joints[joint.name] = joint
    if not joints:
        raise InputError(f"{where}: no [[joints]] declared")
    joint_list = tuple(joints.values())
    _check_tree(joint_list, where, segments)
    return joint_list


def _build_calibration(data: dict, where: str, base: Skeleton | None,
                       segments: dict) -> tuple[HeadingRule, HeadingRule | None]:
    """The ``[calibration]`` heading and forward rules (a base's, checked against these segments)."""
    calib = _check_keys(data.get("calibration", {}), _CALIBRATION_KEYS, f"{where}: [calibration]")
    heading = calib.get("heading", base.heading if base else "auto")
    heading = parse_heading(str(heading) if isinstance(heading, HeadingRule) else heading,
                            f"{where}: [calibration] heading", segments)
    forward = calib.get("forward", base.forward if base else None)
    if forward is not None and forward != "":
        forward = parse_heading(str(forward) if isinstance(forward, HeadingRule) else forward,
                                f"{where}: [calibration] forward", segments, methods=())
    return heading, forward or None


def _build_rename(data: dict, where: str, base: Skeleton | None) -> dict[str, str]:
    """The ``[kinesthetic]`` rename table (over the base's)."""
    kin = _check_keys(data.get("kinesthetic", {}), _KINESTHETIC_KEYS, f"{where}: [kinesthetic]")
    rename = dict(base.rename) if base else {}
    raw_rename = kin.get("rename", {})
    if not isinstance(raw_rename, dict) or not all(isinstance(v, str) for v in raw_rename.values()):
        raise InputError(f"{where}: [kinesthetic] rename must be a table of 'log_name = \"robot_joint\"'")
    rename.update({str(k): v for k, v in raw_rename.items()})
    return rename


def _build_retarget(data: dict, where: str, base: Skeleton | None, segments: dict) -> RetargetSpec | None:
    """The ``[retarget]`` table (each robot's entry over the base's)."""
    old = base.retarget if base else None
    if "retarget" not in data:
        return old
    raw = _check_keys(data["retarget"], _RETARGET_KEYS, f"{where}: [retarget]")
    neutral = dict(old.neutral) if old else {}
    for seg, axis in _check_keys(raw.get("neutral", {}), set(segments), f"{where}: [retarget.neutral]").items():
        if axis not in _SIGNED_AXES:
            raise InputError(f"{where}: [retarget.neutral] {seg} must be one of {', '.join(_SIGNED_AXES)}, "
                             f"got {axis!r}")
        neutral[seg] = _SIGNED_AXES[axis]
    robots = dict(old.robots) if old else {}
    for robot, spec in raw.get("robots", {}).items():
        rw = f"{where}: [retarget.robots.{robot}]"
        spec = _check_keys(spec, _ROBOT_KEYS, rw)
        links = _check_keys(spec.get("links", {}), set(segments), f"{rw} links")
        if not links or not all(isinstance(v, list) and v and all(isinstance(x, str) for x in v)
                                for v in links.values()):
            raise InputError(f"{rw}: links must map segments to lists of robot link names")
        ends = _check_keys(spec.get("ends", {}), set(links), f"{rw} ends")
        if not isinstance(spec.get("root"), str) or not all(isinstance(v, str) for v in ends.values()):
            raise InputError(f"{rw}: root (a link name) is missing, or an end is not a link name")
        robots[str(robot)] = RobotDrive(root=spec["root"], links={k: tuple(v) for k, v in links.items()},
                                        ends=dict(ends), **_robot_axes(spec, rw))
    return RetargetSpec(neutral=neutral, robots=robots)


def _robot_axes(spec: dict, rw: str) -> dict:
    """A ``[retarget.robots]`` entry's ``up`` and ``forward`` (signed axes, square to each other)."""
    out = {}
    for key, default in (("up", "+z"), ("forward", "+x")):
        axis = spec.get(key, default)
        if axis not in _SIGNED_AXES:
            raise InputError(f"{rw}: {key} must be one of {', '.join(_SIGNED_AXES)}, got {axis!r}")
        out[key] = _SIGNED_AXES[axis]
    if any(u * f for u, f in zip(out["up"], out["forward"])):
        raise InputError(f"{rw}: up and forward are the same axis ({spec.get('up', '+z')}, "
                         f"{spec.get('forward', '+x')})")
    return out


def _build_joint(raw: dict, jw: str, segments: dict) -> JointSpec:
    name = raw.get("name")
    if not isinstance(name, str) or not name:
        raise InputError(f"{jw}: 'name' is missing")
    jw = f"{jw} ('{name}')"
    for key in ("proximal", "distal"):
        seg = raw.get(key)
        if not isinstance(seg, str):
            raise InputError(f"{jw}: '{key}' is missing")
        if seg not in segments and not (key == "proximal" and seg == WORLD):
            raise InputError(f"{jw}: {key} segment '{seg}' is not declared in [segments]")
    if raw["proximal"] == raw["distal"]:
        raise InputError(f"{jw}: proximal and distal are the same segment '{raw['distal']}'")
    sequence = raw.get("sequence", "XYZ")
    if not (isinstance(sequence, str) and len(sequence) == 3 and sorted(sequence) == ["X", "Y", "Z"]):
        raise InputError(f"{jw}: sequence {sequence!r} must be three distinct intrinsic axes "
                         "in upper case, such as 'XYZ' (the paper's Cardan order)")
    raw_dofs = raw.get("dofs", [])
    if not isinstance(raw_dofs, list) or not raw_dofs:
        raise InputError(f"{jw}: 'dofs' must list at least one kept angle")
    dofs = [_build_dof(rd, f"{jw} dofs[{k}]") for k, rd in enumerate(raw_dofs)]
    axes = [d.axis for d in dofs]
    if len(set(axes)) != len(axes):
        raise InputError(f"{jw}: the same angle is kept twice ({axes})")
    hinge, functional = _build_hinge(raw, jw, axes)
    return JointSpec(name=name, proximal=raw["proximal"], distal=raw["distal"], sequence=sequence,
                     dofs=tuple(dofs), hinge=hinge, functional=functional)


def _build_dof(rd: dict, dw: str) -> DofSpec:
    """One entry of a joint's ``dofs``: the kept angle, its robot joint, sign and offset (radians)."""
    rd = _check_keys(rd, _DOF_KEYS, dw)
    axis = rd.get("angle")
    if axis not in _AXES:
        raise InputError(f"{dw}: 'angle' must be one of 'x', 'y', 'z', got {axis!r}")
    robot = rd.get("robot_joint")
    if not isinstance(robot, str) or not robot:
        raise InputError(f"{dw}: 'robot_joint' is missing")
    sign = rd.get("sign", 1)
    if sign not in (1, -1) or isinstance(sign, bool):
        raise InputError(f"{dw}: sign must be 1 or -1, got {sign!r}")
    if "offset" in rd and "offset_deg" in rd:
        raise InputError(f"{dw}: give 'offset' (rad) or 'offset_deg', not both")
    offset = rd.get("offset", 0.0)
    if "offset_deg" in rd:
        offset = rd["offset_deg"]
        if not isinstance(offset, (int, float)) or isinstance(offset, bool):
            raise InputError(f"{dw}: offset_deg must be a number")
        import math

        offset = math.radians(offset)
    if not isinstance(offset, (int, float)) or isinstance(offset, bool):
        raise InputError(f"{dw}: offset must be a number (radians)")
    return DofSpec(axis=axis, robot_joint=robot, sign=float(sign), offset=float(offset))


def _build_hinge(raw: dict, jw: str, axes: list[str]) -> tuple[str, bool]:
    """A joint's ``hinge`` axis and ``functional`` flag, checked against its kept angles."""
    hinge = raw.get("hinge", "")
    if hinge not in ("", "x", "y"):
        raise InputError(f"{jw}: hinge must be 'x' or 'y' (the flexion angle, about an axis that is "
                         f"horizontal at the neutral pose), got {hinge!r}")
    if hinge and hinge not in axes:
        raise InputError(f"{jw}: hinge = {hinge!r} but that angle is not kept in 'dofs'")
    functional = raw.get("functional", False)
    if not isinstance(functional, bool):
        raise InputError(f"{jw}: functional must be true or false, got {functional!r}")
    if functional and not hinge:
        raise InputError(f"{jw}: functional = true needs hinge = 'x' or 'y' (the flexion angle)")
    if hinge and raw["proximal"] == WORLD:
        raise InputError(f"{jw}: a hinge joint needs two segments, not '{WORLD}'")
    return hinge, functional


def _check_tree(joints: tuple[JointSpec, ...], where: str, segments: dict) -> None:
    robot = [d.robot_joint for j in joints for d in j.dofs]
    dup = sorted({n for n in robot if robot.count(n) > 1})
    if dup:
        raise InputError(f"{where}: robot joint(s) {dup} are produced by more than one joint")
    distal = [j.distal for j in joints]
    dup = sorted({s for s in distal if distal.count(s) > 1})
    if dup:
        raise InputError(f"{where}: segment(s) {dup} are the distal segment of more than one joint")
    placed = {WORLD} | (set(segments) - set(distal))
    pending = list(joints)
    while pending:
        ready = [j for j in pending if j.proximal in placed]
        if not ready:
            raise InputError(f"{where}: joints form a cycle: {', '.join(j.name for j in pending)}")
        for j in ready:
            placed.add(j.distal)
            pending.remove(j)


def parse_heading(text: object, where: str = "--heading", segments: dict | None = None,
                  methods: tuple[str, ...] = HEADING_METHODS) -> HeadingRule:
    """A heading rule's text as a :class:`HeadingRule`, parsed and checked once.

    Parameters
    ----------
    text : str
        ``auto``, ``hinge``, ``world`` (those of ``methods``) or ``<segment>:<axis>``.
    where : str
        Where the text comes from, for the message (``--heading``, a skeleton's
        ``[calibration] heading``).
    segments : dict, optional
        The skeleton's segments; None: any segment name is taken (checked later,
        :func:`with_heading`).
    methods : tuple of str
        The named rules allowed (none for a ``forward`` rule).

    Raises
    ------
    InputError
        When the text is none of those, or names a segment that is not in ``segments``.
    """
    if isinstance(text, str) and text in methods:
        return HeadingRule(text)
    seg, colon, axis = text.partition(":") if isinstance(text, str) else ("", "", "")
    if colon and seg and axis in HEADING_AXES and (segments is None or seg in segments):
        return HeadingRule("axis", seg, axis)
    allowed = "".join(f"'{m}', " for m in methods)
    raise InputError(f"{where} must be {allowed}or '<segment>:<axis>' "
                     f"with axis x, y, z, -x, -y or -z, got {text!r}")


def with_heading(skeleton: Skeleton, rule: HeadingRule | None) -> Skeleton:
    """The skeleton with its heading rule replaced by ``rule`` (``--heading``); None keeps it.

    Raises
    ------
    InputError
        When ``rule`` names a segment the skeleton does not have.
    """
    if rule is None:
        return skeleton
    if rule.method == "axis" and rule.segment not in skeleton.segments:
        parse_heading(str(rule), "--heading", skeleton.segments)  # raises, saying what is allowed
    return replace(skeleton, heading=rule)


# ----------------------------------------------------------------------------- stream matching


def match_segment(skeleton: Skeleton, names: list[str]) -> str | None:
    """The segment a stream belongs to, from its candidate names.

    Parameters
    ----------
    skeleton : Skeleton
    names : list of str
        Names of one stream, most specific first: for example the sensor id
        and the file name, or the topic and the frame_id.

    Returns
    -------
    str or None
        The segment of the first name found in the explicit ``[sensors]``
        table (exact, then case-insensitive); else the segment whose name or
        alias appears as consecutive tokens of a name (the longest match
        wins); None when nothing matches.

    Raises
    ------
    InputError
        When one name matches aliases of two segments equally well.
    """
    lowered = {k.lower(): v for k, v in skeleton.sensors.items()}
    for n in names:
        if n in skeleton.sensors:
            return skeleton.sensors[n]
        if n.lower() in lowered:
            return lowered[n.lower()]
    for n in names:
        toks = tokens(n)
        best: dict[str, int] = {}
        for seg, aliases in skeleton.segments.items():
            for alias in aliases:
                at = tuple(alias.split("_"))
                if _contains(toks, at):
                    best[seg] = max(best.get(seg, 0), len(at))
        if best:
            top = max(best.values())
            winners = sorted(s for s, v in best.items() if v == top)
            if len(winners) > 1:
                raise InputError(f"stream name '{n}' matches segments {winners} equally; map it "
                                 "explicitly in the skeleton's [sensors] table or with --map")
            return winners[0]
    return None


def _contains(haystack: tuple[str, ...], needle: tuple[str, ...]) -> bool:
    n = len(needle)
    return any(haystack[i:i + n] == needle for i in range(len(haystack) - n + 1))
