"""A robot's kinematic tree read from its URDF: every joint's origin, axis, type and limits.

Retargeting (:mod:`gesturecli.retarget`) needs more of a URDF than its movable joints
(:func:`~gesturecli.robot.urdf.read_urdf`): the fixed joints, where each joint sits on its parent
link (``<origin xyz rpy>``) and the path of joints between two links, to know the robot's zero
pose (its links' orientations and the directions of its limbs) and which joints move a limb.
URDF's conventions: a joint's frame is its parent link's frame moved by ``xyz`` and turned by
``rpy`` (extrinsic roll about x, pitch about y, yaw about z); its axis is in the joint's (the
child link's) frame; ``continuous`` joints have no limits; ``spherical`` joints (PyBullet's
extension) turn freely about any axis.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gesturecli.errors import InputError

#: Joint types with one angle.
HINGE_KINDS = ("revolute", "continuous")
#: Joint types retargeting knows.
KNOWN_KINDS = (*HINGE_KINDS, "fixed", "spherical")
#: The axes of the three revolute joints standing for a spherical joint, root side first: the
#: middle one (x) square to the other two, so the group splits (gimbal lock at ``J_x`` = +-90 deg).
SPHERICAL_AXES = ("z", "x", "y")
#: Unit vectors of the axes by name.
UNIT_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


@dataclass(frozen=True)
class TreeJoint:
    """One joint of a URDF.

    Attributes
    ----------
    name, kind, parent, child : str
    xyz : ndarray, shape (3,)
        Origin of the joint (child link) frame in the parent link frame (metres).
    rotation : ndarray, shape (3, 3)
        The origin's ``rpy`` as a matrix: child frame axes in the parent frame at zero.
    axis : ndarray, shape (3,)
        Unit axis in the child frame (hinges).
    lower, upper : float
        Radians; infinite when unlimited.
    """

    name: str
    kind: str
    parent: str
    child: str
    xyz: np.ndarray
    rotation: np.ndarray
    axis: np.ndarray
    lower: float = -math.inf
    upper: float = math.inf


@dataclass(frozen=True)
class KinematicTree:
    """A URDF's links and joints, with the path between two links.

    Attributes
    ----------
    path : str
    joints : dict of str to TreeJoint
        By child link (each link but the root has exactly one parent joint).
    root : str
        The link that is no joint's child.
    name : str
        The ``<robot name>``.
    """

    path: str
    joints: dict
    root: str
    name: str = ""

    def chain(self, start: str, end: str) -> list[TreeJoint]:
        """The joints from link ``start`` down to link ``end`` (root side first).

        Raises
        ------
        InputError
            When either link is missing or ``end`` does not hang below ``start``.
        """
        for link in (start, end):
            if link != self.root and link not in self.joints:
                raise InputError(f"URDF {self.path} has no link {link!r}")
        out: list[TreeJoint] = []
        link = end
        while link != start:
            if link == self.root:
                raise InputError(f"URDF {self.path}: link {end!r} does not hang below link {start!r}")
            joint = self.joints[link]
            out.append(joint)
            link = joint.parent
        return out[::-1]

    def zero_pose(self, start: str, end: str) -> tuple[np.ndarray, np.ndarray]:
        """Orientation (3, 3) and position (3,) of link ``end`` in link ``start`` at zero angles."""
        rot, pos = np.eye(3), np.zeros(3)
        for joint in self.chain(start, end):
            pos = pos + rot @ joint.xyz
            rot = rot @ joint.rotation
        return rot, pos


def spherical_parts(joint: TreeJoint) -> list[TreeJoint]:
    """A spherical joint as three revolute joints ``J_z, J_x, J_y`` (unlimited, no offset between).

    The first keeps the joint's origin; the other two sit on it with identity frames, so the
    chain's rotation is ``O Rz(q_z) Rx(q_x) Ry(q_y)`` (:func:`spherical_rotation`).

    Parameters
    ----------
    joint : TreeJoint
        Of kind ``spherical``.

    Returns
    -------
    list of TreeJoint
        Three, of kind ``continuous``, named ``<name>_<axis>``.
    """
    out = []
    for k, axis in enumerate(SPHERICAL_AXES):
        first = k == 0
        out.append(TreeJoint(name=f"{joint.name}_{axis}", kind="continuous", parent=joint.parent,
                             child=joint.child, xyz=joint.xyz if first else np.zeros(3),
                             rotation=joint.rotation if first else np.eye(3), axis=np.array(UNIT_AXES[axis])))
    return out


def spherical_rotation(angles) -> np.ndarray:
    """The rotation of a spherical joint from its three columns: ``Rz(q_z) Rx(q_x) Ry(q_y)``.

    Intrinsic z, x, y (scipy's ``"ZXY"``), in the joint's frame.

    Parameters
    ----------
    angles : array_like, shape (..., 3)
        ``(q_z, q_x, q_y)``, radians.

    Returns
    -------
    ndarray, shape (..., 4)
        Unit quaternions ``(x, y, z, w)`` (PyBullet's order).
    """
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler("".join(SPHERICAL_AXES).upper(), np.asarray(angles, dtype=float)).as_quat()


def spherical_names(name: str) -> tuple[str, ...]:
    """The three angle columns of spherical joint ``name``: ``name_z``, ``name_x``, ``name_y``."""
    return tuple(f"{name}_{axis}" for axis in SPHERICAL_AXES)


def urdf_bytes(path: Path, what: str = "URDF") -> bytes:
    """A URDF's text, NUL bytes at the end of the file (PyBullet's ``humanoid.urdf``) dropped.

    Raises
    ------
    InputError
        An unreadable file, or a NUL byte inside the text (naming its offset).
    """
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read {what} {path}: {exc.strerror or exc}") from exc
    data = data.rstrip(b"\0\r\n\t ")
    nul = data.find(b"\0")
    if nul >= 0:
        raise InputError(f"{what} {path} has a NUL byte at offset {nul} inside its XML "
                         "(only NUL padding at the end is dropped)")
    return data


def parse_urdf(data: bytes, path: Path, what: str = "URDF") -> ET.Element:
    """The root element of a URDF's text (:func:`urdf_bytes`); invalid XML is an :class:`InputError`."""
    try:
        return ET.fromstring(data)
    except ET.ParseError as exc:
        raise InputError(f"{what} {path} is not valid XML: {exc}") from exc


def urdf_root(path: Path, what: str = "URDF") -> ET.Element:
    """A URDF's root element (:func:`urdf_bytes`, :func:`parse_urdf`)."""
    return parse_urdf(urdf_bytes(path, what), path, what)


def rpy_matrix(rpy) -> np.ndarray:
    """URDF's ``rpy``: ``Rz(yaw) Ry(pitch) Rx(roll)`` (extrinsic x, y, z), shape (3, 3)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler("xyz", rpy).as_matrix()


def _vector(el, attr: str, default: tuple[float, ...], where: str) -> np.ndarray:
    text = el.get(attr) if el is not None else None
    if text is None:
        return np.asarray(default, dtype=float)
    try:
        vals = np.array([float(v) for v in text.split()])
    except ValueError:
        raise InputError(f"{where}: {attr}={text!r} is not {len(default)} numbers") from None
    if vals.shape != (len(default),) or not np.all(np.isfinite(vals)):
        raise InputError(f"{where}: {attr}={text!r} is not {len(default)} finite numbers")
    return vals


def _tree_joint(el, path: Path) -> TreeJoint:
    name = el.get("name", "")
    kind = el.get("type", "")
    where = f"URDF {path}, joint {name!r}"
    if kind not in KNOWN_KINDS:
        raise InputError(f"{where}: type {kind!r} cannot be retargeted (known: {', '.join(KNOWN_KINDS)})")
    parent, child = el.find("parent"), el.find("child")
    if parent is None or child is None or not parent.get("link") or not child.get("link"):
        raise InputError(f"{where} has no <parent link> or <child link>")
    origin = el.find("origin")
    axis = _vector(el.find("axis"), "xyz", (1.0, 0.0, 0.0), where)
    if kind in HINGE_KINDS and not np.linalg.norm(axis) > 0:
        raise InputError(f"{where}: its axis is zero")
    lower, upper = -math.inf, math.inf
    limit = el.find("limit")
    if kind == "revolute" and limit is not None:
        lower = float(_vector(limit, "lower", (-math.inf,), where)[0])
        upper = float(_vector(limit, "upper", (math.inf,), where)[0])
    return TreeJoint(name=name, kind=kind, parent=parent.get("link"), child=child.get("link"),
                     xyz=_vector(origin, "xyz", (0.0, 0.0, 0.0), where),
                     rotation=rpy_matrix(_vector(origin, "rpy", (0.0, 0.0, 0.0), where)),
                     axis=axis / (np.linalg.norm(axis) or 1.0), lower=lower, upper=upper)


def read_tree(path: str | Path) -> KinematicTree:
    """Read a URDF's kinematic tree.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    KinematicTree

    Raises
    ------
    InputError
        A missing or malformed file, a joint of an unknown type, a link with two parents, or
        not exactly one root link.
    """
    p = Path(path)
    root = urdf_root(p)
    if root.tag != "robot":
        raise InputError(f"{p} is not a URDF (root element <{root.tag}>, expected <robot>)")
    joints: dict[str, TreeJoint] = {}
    for el in root.findall("joint"):
        joint = _tree_joint(el, p)
        if joint.child in joints:
            raise InputError(f"URDF {p}: link {joint.child!r} is the child of joints "
                             f"{joints[joint.child].name!r} and {joint.name!r}")
        joints[joint.child] = joint
    links = [el.get("name", "") for el in root.findall("link")]
    roots = [link for link in links if link not in joints]
    if len(roots) != 1:
        raise InputError(f"URDF {p}: {len(roots)} root links ({', '.join(roots) or 'none'}), expected one")
    return KinematicTree(path=str(p), joints=joints, root=roots[0], name=root.get("name", ""))
