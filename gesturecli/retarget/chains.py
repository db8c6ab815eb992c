"""The robot side of retargeting: which joints move which driven link, from the URDF's tree.

A skeleton's ``[retarget]`` table says which robot links each person segment drives (for the
robot named in the URDF). Between a driven link and the nearest driven link above it (or the
robot's root, standing for the heading frame) lies a *group* of joints: the shoulder's three
revolute joints, the elbow's one, the forearm's rotation. This module reads, from the URDF's
zero pose, what the solver (:mod:`.solve`) needs about each group: its joint axes, the fixed
rotations between them, the driven link's orientation at zero, and the direction of the
segment's limb (from the group's first joint to the next segment's first joint).
No file I/O: the tree comes from :func:`gesturecli.robot.chain.read_tree`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from gesturecli.errors import InputError
from gesturecli.robot.chain import HINGE_KINDS, KinematicTree, TreeJoint, spherical_parts

#: Limb vectors shorter than this (m) have no direction.
MIN_LIMB = 1e-6


@dataclass(frozen=True)
class Group:
    """The joints between a driven link and the driven link (or root) above it.

    The group's rotation is ``F R(b_1, q_1) ... R(b_n, q_n)`` (the URDF's origin rotations moved
    to the left, :func:`group_axes`).

    Attributes
    ----------
    segment : str
        The person segment driving ``link``.
    parent, link : str
        The driven link (or root) above, and the driven link.
    joints : tuple of TreeJoint
        The movable joints, root side first.
    fixed : ndarray, shape (3, 3)
        ``F``: the product of the path's origin rotations.
    axes : ndarray, shape (n, 3)
        ``b_i``: each joint's axis moved past the later origin rotations (in ``link``'s frame).
    zero : ndarray, shape (3, 3)
        ``link``'s orientation in the root frame at zero angles.
    limb : ndarray, shape (3,)
        The segment's limb direction in ``link``'s frame (unit; zero when it has none).
    """

    segment: str
    parent: str
    link: str
    joints: tuple[TreeJoint, ...]
    fixed: np.ndarray
    axes: np.ndarray
    zero: np.ndarray
    limb: np.ndarray

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)


@dataclass(frozen=True)
class RobotChains:
    """A robot's groups in solving order (root side first) and the segments' limb directions.

    Attributes
    ----------
    robot : str
    root : str
        The link standing for the heading (``world``) frame.
    groups : tuple of Group
    limbs : dict of str to ndarray (3,)
        Segment -> its limb direction in the root frame at zero (unit).
    heading : ndarray, shape (3, 3)
        ``H``: the heading frame's x (forward), y (left) and z (up) axes as columns, in the root
        link's frame (identity for a robot whose root is x forward, z up).
    """

    robot: str
    root: str
    groups: tuple[Group, ...]
    limbs: dict
    heading: np.ndarray = field(default_factory=lambda: np.eye(3))

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(n for g in self.groups for n in g.names)

    def limits(self) -> dict[str, tuple[float, float]]:
        return {j.name: (j.lower, j.upper) for g in self.groups for j in g.joints}

    @cached_property
    def hinges(self) -> dict[str, Group | None]:
        """Driven link -> the hinge right below it, or None (worked out once: the solver asks per window).

        The hinge of a group is the one-joint group of another segment hanging on its link whose
        axis is not along that segment's limb (an elbow below a shoulder), the one
        :func:`.solve.hinge_reaching_twist` turns the link's twist for.
        """
        def square(g: Group) -> bool:
            return len(g.joints) == 1 and np.linalg.norm(np.cross(g.axes[0], g.limb)) > np.sqrt(0.5)

        return {group.link: next((g for g in self.groups if g.parent == group.link and g.segment != group.segment
                                  and square(g)), None) for group in self.groups}


def group_axes(path: list[TreeJoint]) -> tuple[np.ndarray, np.ndarray, list[TreeJoint]]:
    """``F`` and the axes ``b_i`` of a path of joints, with its movable joints.

    ``O_1 R(a_1) O_2 R(a_2) ... O_m R(a_m) = F R(b_1) ... R(b_n)`` with ``F = O_1 ... O_m`` and
    ``b_i = (O_{i+1} ... O_m)^T a_i``, since ``R(a, q) O = O R(O^T a, q)``. A spherical joint is
    its three revolute joints (:func:`~gesturecli.robot.chain.spherical_parts`).

    Returns
    -------
    fixed : ndarray, shape (3, 3)
    axes : ndarray, shape (n, 3)
    movable : list of TreeJoint
    """
    path = [part for j in path for part in (spherical_parts(j) if j.kind == "spherical" else [j])]
    fixed = np.eye(3)
    for j in path:
        fixed = fixed @ j.rotation
    axes, movable = [], []
    after = np.eye(3)
    for k in range(len(path) - 1, -1, -1):
        j = path[k]
        if j.kind in HINGE_KINDS:
            axes.append(after.T @ j.axis)
            movable.append(j)
        after = j.rotation @ after
    return fixed, np.array(axes[::-1]).reshape(-1, 3), movable[::-1]


def _origin(tree: KinematicTree, root: str, link: str, movable: list[TreeJoint]) -> np.ndarray:
    """Root-frame position at zero of a group's first movable joint (else of its link)."""
    first = movable[0].child if movable else link
    return tree.zero_pose(root, first)[1]


def heading_axes(up, forward) -> np.ndarray:
    """``H``: the heading frame's axes in a root frame with axes ``up`` and ``forward`` (unit, square).

    Columns ``x = forward``, ``y = up x forward`` (left), ``z = up``: a right-handed frame.

    Returns
    -------
    ndarray, shape (3, 3)
    """
    z, x = np.asarray(up, dtype=float), np.asarray(forward, dtype=float)
    return np.column_stack([x, np.cross(z, x), z])


def build_chains(tree: KinematicTree, robot: str, root: str, drives: dict[str, tuple[str, ...]],
                 ends: dict[str, str] | None = None, heading: np.ndarray | None = None) -> RobotChains:
    """The groups of a robot for a skeleton's ``[retarget]`` table.

    Parameters
    ----------
    tree : KinematicTree
    robot : str
    root : str
        The robot link standing for the heading frame.
    drives : dict of str to tuple of str
        Segment -> the links it drives (each link once).
    ends : dict of str to str, optional
        Segment -> a link at the far end of its limb, for segments no other segment follows
        (the hands); default the deepest link below the segment's last link.
    heading : ndarray, shape (3, 3), optional
        The heading frame's axes in the root frame (:func:`heading_axes`); default identity.

    Returns
    -------
    RobotChains

    Raises
    ------
    InputError
        Unknown links, a link driven twice, links not in one tree below ``root``.
    """
    owner: dict[str, str] = {}
    for seg, links in drives.items():
        for link in links:
            if link in owner:
                raise InputError(f"robot {robot}: link {link!r} is driven by {owner[link]} and {seg}")
            tree.chain(root, link)  # raises when the link is missing or not below the root
            owner[link] = seg
    depth = {link: len(tree.chain(root, link)) for link in owner}
    order = sorted(owner, key=lambda link: depth[link])
    raw = []
    for link in order:
        path = tree.chain(root, link)
        parent = next((j.parent for j in reversed(path) if j.parent in owner and j.parent != link), root)
        fixed, axes, movable = group_axes(tree.chain(parent, link))
        raw.append((link, parent, fixed, axes, movable))
    starts = {}
    for link, _parent, _f, _a, movable in raw:
        starts.setdefault(owner[link], _origin(tree, root, link, movable))
    limbs = {seg: _limb(tree, root, seg, owner, starts, order, (ends or {}).get(seg)) for seg in drives}
    for link, _parent, _fixed, axes, movable in raw:
        _check_group(robot, link, axes, movable)
    groups = []
    for link, parent, fixed, axes, movable in raw:
        zero = tree.zero_pose(root, link)[0]
        groups.append(Group(segment=owner[link], parent=parent, link=link, joints=tuple(movable), fixed=fixed,
                            axes=axes, zero=zero, limb=zero.T @ limbs[owner[link]]))
    return RobotChains(robot=robot, root=root, groups=tuple(groups), limbs=limbs,
                       heading=np.eye(3) if heading is None else np.asarray(heading, dtype=float))


def _check_group(robot: str, link: str, axes: np.ndarray, movable: list[TreeJoint]) -> None:
    """A group the solver can split: no joint, one, or three whose middle axis is square to the others.

    Raises
    ------
    InputError
        Naming the robot, the link and its joints.
    """
    names = ", ".join(j.name for j in movable)
    if len(movable) not in (0, 1, 3):
        raise InputError(f"robot {robot}: {len(movable)} joints ({names}) move link {link!r}; retargeting "
                         "solves groups of one or three joints: drive a link between them too ([retarget.robots])")
    if len(movable) == 3 and max(abs(float(axes[1] @ axes[0])), abs(float(axes[1] @ axes[2]))) > 1e-6:
        raise InputError(f"robot {robot}: the joints {names} moving link {link!r} are not square "
                         "(the middle axis must be square to the other two)")


def _limb(tree: KinematicTree, root: str, seg: str, owner: dict, starts: dict, order: list,
          end: str | None) -> np.ndarray:
    """A segment's limb direction at zero: from its first joint to the next segment's first joint."""
    last = [link for link in order if owner[link] == seg][-1]
    below = [owner[link] for link in order if owner[link] != seg and last in
             [j.parent for j in tree.chain(root, link)]]
    if below:
        target = starts[below[0]]
    else:
        if end is None:
            leaves = [c for c in tree.joints if last in [k.parent for k in tree.chain(tree.root, c)]]
            end = max(leaves, key=lambda c: len(tree.chain(tree.root, c)), default=last)
        target = tree.zero_pose(root, end)[1]
    vec = target - starts[seg]
    norm = float(np.linalg.norm(vec))
    return vec / norm if norm > MIN_LIMB else np.zeros(3)
