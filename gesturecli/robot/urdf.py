"""Robot descriptions: the shipped URDF, joint limits read from any URDF, angles through a joint map.

Nothing here needs PyBullet: URDFs are read with :mod:`xml.etree.ElementTree`; joint-map files
(TOML, format in ``docs/robot.md``) are read by :mod:`gesturecli.jointmap`, re-exported here.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from gesturecli.errors import DataError, InputError
from gesturecli.jointmap import (  # noqa: F401 - re-exported: joint maps are read where robots are
    DEFAULT_HAND_LINKS,
    JointMap,
    JointMapping,
    read_joint_map,
)
from gesturecli.robot.chain import SPHERICAL_AXES, UNIT_AXES, parse_urdf, spherical_names, urdf_bytes
from gesturecli.robot.urdfcheck import MAX_URDF_BYTES, check_urdf

#: The shipped HOAP-3-like model, inside the package.
SHIPPED_URDF = ("data", "robot", "hoap3_upper.urdf")
#: Links whose origins are the hand positions of the shipped model: DEFAULT_HAND_LINKS, from
#: gesturecli.jointmap.

_MOVABLE = ("revolute", "continuous", "prismatic")
#: The axes of a spherical joint's three columns (robot.chain.SPHERICAL_AXES).
_SPHERE = tuple(UNIT_AXES[a] for a in SPHERICAL_AXES)


#: Robots of PyBullet's data package named in messages as examples of ``--robot``.
PYBULLET_DATA_EXAMPLES = ("kuka_iiwa/model.urdf", "franka_panda/panda.urdf")


def pybullet_data_path() -> Path | None:
    """The folder of PyBullet's data package (``pybullet_data``), ``None`` when not installed."""
    try:
        import pybullet_data  # a small package of data files beside pybullet, no C extension
    except ImportError:
        return None
    return Path(pybullet_data.getDataPath())


def resolve_urdf(path: str | Path) -> Path:
    """The URDF file meant by ``--robot``: a file, or a robot of PyBullet's data package.

    A path that exists is taken as it is; a relative path that does not is looked up in
    ``pybullet_data`` (``kuka_iiwa/model.urdf``, ``franka_panda/panda.urdf``, ...).

    Raises
    ------
    InputError
        If neither exists, or the path is a folder.
    """
    p = Path(path)
    if not p.exists() and not p.is_absolute():
        data = pybullet_data_path()
        if data is not None and (data / p).is_file():
            return data / p
    if not p.exists():
        where = "" if p.is_absolute() else " nor a robot of PyBullet's data package"
        raise InputError(
            f"URDF {p} does not exist{where} (e.g. --robot {PYBULLET_DATA_EXAMPLES[0]}; "
            "gesturecli robot --list shows them)"
        )
    if p.is_dir():
        raise InputError(f"URDF {p} is a folder, not a file")
    return p


def pybullet_data_robots() -> tuple[str, ...]:
    """Relative paths of the URDF files shipped in PyBullet's data package, sorted."""
    data = pybullet_data_path()
    if data is None:
        return ()
    return tuple(sorted(str(q.relative_to(data)) for q in data.rglob("*.urdf")))


@contextlib.contextmanager
def urdf_file(path: str | Path | None = None) -> Iterator[Path]:
    """A filesystem path of a URDF: ``path`` (see :func:`resolve_urdf`), or the shipped model when ``None``.

    The shipped file is reached through :mod:`importlib.resources`, so it works from a wheel, a
    source tree or a zip import (extracted for the duration of the ``with`` block).

    Raises
    ------
    InputError
        If ``path`` does not exist (as a file or in PyBullet's data package) or is a folder.
    """
    if path is not None:
        yield resolve_urdf(path)
        return
    ref = resources.files("gesturecli").joinpath(*SHIPPED_URDF)
    with resources.as_file(ref) as p:
        yield Path(p)


@dataclass(frozen=True)
class RobotJoint:
    """A movable joint of a URDF.

    ``lower``/``upper`` are radians (metres for prismatic joints); a continuous joint, or a
    joint without ``<limit>``, has infinite limits. ``velocity`` is ``<limit velocity>`` (rad/s,
    m/s), ``inf`` when absent (a continuous joint's ``<limit>`` may give it too).
    """

    name: str
    kind: str
    parent: str
    child: str
    axis: tuple[float, float, float]
    lower: float
    upper: float
    velocity: float = math.inf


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
        If the file is missing, not XML, not a ``<robot>``, or a joint is malformed; or PyBullet
        would crash or hang on it (:func:`gesturecli.robot.urdfcheck.check_urdf`).
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"URDF {p} does not exist" if not p.exists() else f"URDF {p} is not a file")
    if p.stat().st_size > MAX_URDF_BYTES:
        raise InputError(f"URDF {p} is {p.stat().st_size >> 20} MiB, more than the {MAX_URDF_BYTES >> 20} MiB allowed")
    data = urdf_bytes(p)
    root = parse_urdf(data, p)
    if root.tag != "robot":
        raise InputError(f"{p} is not a URDF (root element <{root.tag}>, expected <robot>)")
    check_urdf(root, p, data, pybullet_data_path())
    links = tuple(el.get("name", "") for el in root.findall("link"))
    joints = []
    for el in root.findall("joint"):
        name = el.get("name")
        kind = el.get("type", "")
        where = f"URDF {p}, joint {name!r}"
        if not name:
            raise InputError(f"URDF {p} has a <joint> without a name")
        if kind not in (*_MOVABLE, "spherical"):
            continue
        parent = el.find("parent")
        child = el.find("child")
        if parent is None or child is None:
            raise InputError(f"{where} has no <parent> or <child>")
        if kind == "spherical":  # three angle columns, unlimited (robot.chain.spherical_parts)
            joints.extend(RobotJoint(n, kind, parent.get("link", ""), child.get("link", ""), axis,
                                     -math.inf, math.inf) for n, axis in zip(spherical_names(name), _SPHERE))
            continue
        axis_el = el.find("axis")
        axis = _floats(axis_el.get("xyz") if axis_el is not None else None, 3, (1.0, 0.0, 0.0), where)
        lower, upper = -math.inf, math.inf
        limit = el.find("limit")
        if kind != "continuous" and limit is not None:
            lower = _floats(limit.get("lower"), 1, (-math.inf,), where + " lower limit")[0]
            upper = _floats(limit.get("upper"), 1, (math.inf,), where + " upper limit")[0]
            if lower > upper:
                raise InputError(f"{where}: lower limit {lower} is above the upper limit {upper}")
        velocity = math.inf
        if limit is not None:
            velocity = _floats(limit.get("velocity"), 1, (math.inf,), where + " velocity limit")[0]
        joints.append(RobotJoint(name, kind, parent.get("link", ""), child.get("link", ""), axis,
                                 lower, upper, velocity))
    if not joints:
        raise InputError(f"URDF {p} has no movable joint")
    return RobotDescription(str(p), root.get("name", ""), tuple(joints), links)


# ----------------------------------------------------------------------------- joint maps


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


def joint_pairs(names, robot_joints, joint_map: JointMap | None = None):
    """Which input joint drives which robot joint through a joint map.

    Parameters
    ----------
    names : sequence of str
        The input's (a model's) joint names.
    robot_joints : sequence of str
        The robot's movable joints.
    joint_map : JointMap, optional
        Identity (same names) when ``None``.

    Returns
    -------
    pairs : dict
        Robot joint -> (input column index, input joint name, :class:`JointMapping`), in input order.
    ignored : tuple of str
        Input joints the robot does not have (or the map drops).

    Raises
    ------
    DataError
        If the map sends two input joints onto one robot joint, or names a robot joint the
        robot does not have.
    """
    jmap = joint_map or JointMap()
    robot_index = set(robot_joints)
    pairs: dict[str, tuple[int, str, JointMapping]] = {}
    ignored = []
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
        if m.target in pairs:
            raise DataError(
                f"joint map {jmap.source or '(identity)'}: both {pairs[m.target][1]!r} and {name!r} "
                f"drive robot joint {m.target!r}"
            )
        pairs[m.target] = (col, name, m)
    return pairs, tuple(ignored)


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
    pairs, ignored = joint_pairs(names, robot_joints, jmap)
    filled = []
    for target, (col, _, m) in pairs.items():
        values = m.sign * angles[:, col] + m.offset
        missing = ~np.isfinite(values)
        if missing.any():
            filled.append(target)
            values = np.where(missing, 0.0, values)
        out[:, robot_index[target]] = values
    if not pairs:
        hint = f" through joint map {jmap.source}" if jmap.source else " (give --joint-map to rename them)"
        raise DataError(
            f"none of the input's joints ({', '.join(list(names)[:8])}"
            f"{', ...' if len(names) > 8 else ''}) is a joint of the robot "
            f"({', '.join(list(robot_joints)[:8])}{', ...' if len(robot_joints) > 8 else ''}){hint}; "
            "gesturecli robot --robot URDF --model MODEL lists both to write the map"
        )
    order = [n for n in robot_joints if n in pairs]
    return MappedAngles(out, tuple(order), ignored, tuple(filled))


@dataclass(frozen=True)
class JointMatch:
    """A robot joint and the input joint that drives it (``None`` when none does)."""

    joint: RobotJoint
    source: str | None = None
    sign: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class RobotReport:
    """How a set of joint names (a model's) lands on a robot: for ``gesturecli robot``.

    Attributes
    ----------
    robot : RobotDescription
    matches : tuple of JointMatch
        One per movable robot joint, in URDF order.
    ignored : tuple of str
        Input joints no robot joint receives (unmatched: the joint map should name them).
    """

    robot: RobotDescription
    matches: tuple[JointMatch, ...]
    ignored: tuple[str, ...] = ()

    @property
    def undriven(self) -> tuple[str, ...]:
        """Robot joints no input joint drives (they stay at zero)."""
        return tuple(m.joint.name for m in self.matches if m.source is None)


def robot_report(desc: RobotDescription, names=(), joint_map: JointMap | None = None) -> RobotReport:
    """Match joint names (a model's) onto a robot's joints by name or through a joint map.

    Raises
    ------
    DataError
        As :func:`joint_pairs` (a map naming a joint the robot lacks, two joints on one).
    """
    pairs, ignored = joint_pairs(tuple(names), desc.joint_names, joint_map)
    matches = []
    for j in desc.joints:
        if j.name in pairs:
            _, name, m = pairs[j.name]
            matches.append(JointMatch(j, name, m.sign, m.offset))
        else:
            matches.append(JointMatch(j))
    return RobotReport(desc, tuple(matches), ignored)
