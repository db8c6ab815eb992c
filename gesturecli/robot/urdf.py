"""Robot descriptions: the shipped URDF, joint limits read from any URDF, joint-map files.

Nothing here needs PyBullet: URDFs are read with :mod:`xml.etree.ElementTree` and joint maps
(TOML, format in ``docs/robot.md``) with :mod:`tomllib`.
"""

from __future__ import annotations

import contextlib
import math
import tomllib
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from gesturecli.errors import DataError, InputError

#: The shipped HOAP-3-like model, inside the package.
SHIPPED_URDF = ("data", "robot", "hoap3_upper.urdf")
#: Links whose origins are the hand positions of the shipped model.
DEFAULT_HAND_LINKS = ("l_hand_point", "r_hand_point")

_MOVABLE = ("revolute", "continuous", "prismatic")


@contextlib.contextmanager
def urdf_file(path: str | Path | None = None) -> Iterator[Path]:
    """A filesystem path of a URDF: ``path`` itself, or the shipped model when ``None``.

    The shipped file is reached through :mod:`importlib.resources`, so it works from a wheel, a
    source tree or a zip import (extracted for the duration of the ``with`` block).

    Raises
    ------
    InputError
        If ``path`` does not exist or is a folder.
    """
    if path is not None:
        p = Path(path)
        if not p.exists():
            raise InputError(f"URDF {p} does not exist")
        if p.is_dir():
            raise InputError(f"URDF {p} is a folder, not a file")
        yield p
        return
    ref = resources.files("gesturecli").joinpath(*SHIPPED_URDF)
    with resources.as_file(ref) as p:
        yield Path(p)


@dataclass(frozen=True)
class RobotJoint:
    """A movable joint of a URDF.

    ``lower``/``upper`` are radians (metres for prismatic joints); a continuous joint, or a
    joint without ``<limit>``, has infinite limits.
    """

    name: str
    kind: str
    parent: str
    child: str
    axis: tuple[float, float, float]
    lower: float
    upper: float


@dataclass(frozen=True)
class RobotDescription:
    """What gesturecli needs from a URDF: its movable joints (file order) and link names."""

    path: str
    name: str
    joints: tuple[RobotJoint, ...]
    links: tuple[str, ...]

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    def limits(self) -> dict[str, tuple[float, float]]:
        """Joint name -> (lower, upper)."""
        return {j.name: (j.lower, j.upper) for j in self.joints}


def _floats(text: str | None, n: int, default: tuple[float, ...], where: str) -> tuple[float, ...]:
    if text is None:
        return default
    try:
        vals = tuple(float(v) for v in text.split())
    except ValueError:
        raise InputError(f"{where}: {text!r} is not {n} numbers") from None
    if len(vals) != n:
        raise InputError(f"{where}: {text!r} is not {n} numbers")
    return vals


def read_urdf(path: str | Path) -> RobotDescription:
    """Parse a URDF's joints, axes, limits and links.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    RobotDescription

    Raises
    ------
    InputError
        If the file is missing, not XML, not a ``<robot>``, or a joint is malformed.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"URDF {p} does not exist" if not p.exists() else f"URDF {p} is not a file")
    try:
        root = ET.parse(p).getroot()
    except ET.ParseError as exc:
        raise InputError(f"URDF {p} is not valid XML: {exc}") from None
    except OSError as exc:
        raise InputError(f"cannot read URDF {p}: {exc.strerror}") from None
    if root.tag != "robot":
        raise InputError(f"{p} is not a URDF (root element <{root.tag}>, expected <robot>)")
    links = tuple(el.get("name", "") for el in root.findall("link"))
    joints = []
    for el in root.findall("joint"):
        name = el.get("name")
        kind = el.get("type", "")
        where = f"URDF {p}, joint {name!r}"
        if not name:
            raise InputError(f"URDF {p} has a <joint> without a name")
        if kind not in _MOVABLE:
            continue
        parent = el.find("parent")
        child = el.find("child")
        if parent is None or child is None:
            raise InputError(f"{where} has no <parent> or <child>")
        axis_el = el.find("axis")
        axis = _floats(axis_el.get("xyz") if axis_el is not None else None, 3, (1.0, 0.0, 0.0), where)
        lower, upper = -math.inf, math.inf
        limit = el.find("limit")
        if kind != "continuous" and limit is not None:
            lower = _floats(limit.get("lower"), 1, (-math.inf,), where + " lower limit")[0]
            upper = _floats(limit.get("upper"), 1, (math.inf,), where + " upper limit")[0]
            if lower > upper:
                raise InputError(f"{where}: lower limit {lower} is above the upper limit {upper}")
        joints.append(RobotJoint(name, kind, parent.get("link", ""), child.get("link", ""), axis,
                                 lower, upper))
    if not joints:
        raise InputError(f"URDF {p} has no movable joint")
    return RobotDescription(str(p), root.get("name", ""), tuple(joints), links)


# ----------------------------------------------------------------------------- joint maps


@dataclass(frozen=True)
class JointMapping:
    """One gesturecli joint played on a robot joint: ``robot = sign * angle + offset`` (rad)."""

    target: str
    sign: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class JointMap:
    """How gesturecli joint names map onto a robot's joints, and which links are the hands.

    Joints not listed in ``mappings`` keep their name; ``dropped`` lists joints not played.
    """

    mappings: dict[str, JointMapping] = field(default_factory=dict)
    dropped: frozenset[str] = frozenset()
    left_hand: str = DEFAULT_HAND_LINKS[0]
    right_hand: str = DEFAULT_HAND_LINKS[1]
    source: str = ""

    def target(self, name: str) -> JointMapping | None:
        """The mapping of gesturecli joint ``name`` (identity when unlisted), ``None`` if dropped."""
        if name in self.dropped:
            return None
        return self.mappings.get(name, JointMapping(name))


def _number(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(f"{where} must be a finite number, got {value!r}")
    return float(value)


def read_joint_map(path: str | Path) -> JointMap:
    """Read a joint-map TOML file (format in ``docs/robot.md``).

    ::

        [joints]
        l_shoulder_flexion = "LShoulderPitch"                  # rename
        l_shoulder_abduction = { joint = "LShoulderRoll", sign = -1, offset = 0.0 }
        head_roll = false                                      # not played
        [hands]
        left = "l_gripper"
        right = "r_gripper"

    Raises
    ------
    InputError
        Missing file, invalid TOML, unknown sections or keys, wrong value types; the message
        names the file and the key.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"joint map {p} does not exist" if not p.exists() else f"joint map {p} is not a file")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"joint map {p} is not valid TOML: {exc}") from None
    except UnicodeDecodeError:
        raise InputError(f"joint map {p} is not a UTF-8 text file") from None
    unknown = sorted(set(data) - {"joints", "hands"})
    if unknown:
        raise InputError(f"joint map {p}: unknown section(s) {unknown}; expected [joints] and [hands]")
    joints = data.get("joints", {})
    hands = data.get("hands", {})
    if not isinstance(joints, dict) or not isinstance(hands, dict):
        raise InputError(f"joint map {p}: [joints] and [hands] must be tables")
    mappings: dict[str, JointMapping] = {}
    dropped = set()
    for name, value in joints.items():
        where = f"joint map {p}, [joints] {name}"
        if value is False:
            dropped.add(name)
        elif isinstance(value, str) and value:
            mappings[name] = JointMapping(value)
        elif isinstance(value, dict):
            bad = sorted(set(value) - {"joint", "sign", "offset"})
            if bad:
                raise InputError(f"{where}: unknown key(s) {bad}; expected joint, sign, offset")
            target = value.get("joint", name)
            if not isinstance(target, str) or not target:
                raise InputError(f"{where}: 'joint' must be a joint name")
            sign = _number(value.get("sign", 1.0), f"{where}: 'sign'")
            offset = _number(value.get("offset", 0.0), f"{where}: 'offset'")
            mappings[name] = JointMapping(target, sign, offset)
        else:
            raise InputError(f"{where}: expected a joint name, a table {{ joint, sign, offset }} or false")
    bad = sorted(set(hands) - {"left", "right"})
    if bad:
        raise InputError(f"joint map {p}, [hands]: unknown key(s) {bad}; expected left, right")
    for key in ("left", "right"):
        if key in hands and (not isinstance(hands[key], str) or not hands[key]):
            raise InputError(f"joint map {p}, [hands] {key}: expected a link name")
    return JointMap(
        mappings=mappings, dropped=frozenset(dropped),
        left_hand=hands.get("left", DEFAULT_HAND_LINKS[0]),
        right_hand=hands.get("right", DEFAULT_HAND_LINKS[1]),
        source=str(p),
    )


@dataclass(frozen=True)
class MappedAngles:
    """Joint angles in a robot's joint order.

    Attributes
    ----------
    angles : ndarray, shape (T, n_robot_joints)
        ``sign * angle + offset`` for the joints the input drives; 0 (the robot's zero posture)
        for the others, and where the input has no value (NaN, an unrecorded joint).
    driven : tuple of str
        Robot joints the input drives.
    ignored : tuple of str
        Input joints the robot does not have (or the map drops).
    filled : tuple of str
        Driven robot joints with missing values in the input, held at zero there.
    """

    angles: np.ndarray
    driven: tuple[str, ...]
    ignored: tuple[str, ...]
    filled: tuple[str, ...]


def map_angles(names, angles: np.ndarray, robot_joints, joint_map: JointMap | None = None) -> MappedAngles:
    """Play gesturecli joint angles on a robot's joints through a joint map.

    Parameters
    ----------
    names : sequence of str, length n
        The input's joint names.
    angles : ndarray, shape (T, n)
        Radians.
    robot_joints : sequence of str, length m
        The robot's movable joints, in the order of the output columns.
    joint_map : JointMap, optional
        Identity (same names) when ``None``.

    Returns
    -------
    MappedAngles
        With ``angles`` of shape (T, m).

    Raises
    ------
    DataError
        If the map sends two input joints onto one robot joint, or no input joint reaches the
        robot.
    """
    jmap = joint_map or JointMap()
    angles = np.asarray(angles, dtype=float)
    robot_index = {n: i for i, n in enumerate(robot_joints)}
    out = np.zeros((angles.shape[0], len(robot_index)))
    driven: dict[str, str] = {}
    ignored, filled = [], []
    for col, name in enumerate(names):
        m = jmap.target(name)
        if m is not None and name in jmap.mappings and m.target not in robot_index:
            raise DataError(
                f"joint map {jmap.source}: {name} -> {m.target!r}, but the robot has no joint "
                f"{m.target!r} (it has {', '.join(list(robot_joints)[:6])}...)"
            )
        if m is None or m.target not in robot_index:
            ignored.append(name)
            continue
        if m.target in driven:
            raise DataError(
                f"joint map {jmap.source or '(identity)'}: both {driven[m.target]!r} and {name!r} "
                f"drive robot joint {m.target!r}"
            )
        driven[m.target] = name
        values = m.sign * angles[:, col] + m.offset
        missing = ~np.isfinite(values)
        if missing.any():
            filled.append(m.target)
            values = np.where(missing, 0.0, values)
        out[:, robot_index[m.target]] = values
    if not driven:
        hint = f" through joint map {jmap.source}" if jmap.source else " (give --joint-map to rename them)"
        raise DataError(
            f"none of the input's joints ({', '.join(list(names)[:4])}...) is a joint of the robot{hint}"
        )
    order = [n for n in robot_joints if n in driven]
    return MappedAngles(out, tuple(order), tuple(ignored), tuple(filled))
