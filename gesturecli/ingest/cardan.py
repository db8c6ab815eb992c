"""Joint angles from segment orientations, and back: ``R12 = R01^T R02`` in Cardan angles (paper 3.1).

For each joint the rotation of the distal segment in the frame of the proximal one,
``R12 = R01^T R02``, is decomposed into Cardan angles (XYZ order) and the angles matching
the robot's degrees of freedom are kept (:func:`joint_angles_from_segment_orientations`);
:func:`segment_orientations_from_joint_angles` is the inverse. Pure maths, no file I/O;
frames and rotations as in :mod:`gesturecli.ingest.joint_angles`.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from gesturecli.errors import DataError
from gesturecli.ingest.skeleton import WORLD, Skeleton

if TYPE_CHECKING:  # scipy is imported where it is used: joint logs do without it (start-up)
    from scipy.spatial.transform import Rotation

#: Middle Cardan angle within this many radians of +-pi/2 counts as near gimbal lock (5 deg).
GIMBAL_MARGIN = float(np.deg2rad(5.0))
#: Multiplies a scalar-last quaternion into its inverse (conjugate).
CONJUGATE = np.array([-1.0, -1.0, -1.0, 1.0])



# ----------------------------------------------------------------------------- joint angles


def relative_rotation(proximal: Rotation, distal: Rotation) -> Rotation:
    """The distal segment's orientation in the proximal segment's frame.

    Implements the paper's ``R_{1->2} = (R_{0->1})^{-1} R_{0->2}`` (section
    3.1), with ``R_{0->i}`` the orientation of segment i in the world.

    Parameters
    ----------
    proximal : Rotation, length T or single
    distal : Rotation, length T or single

    Returns
    -------
    Rotation, length T
    """
    return compose(proximal.inv(), distal)


def compose(a: Rotation, b: Rotation) -> Rotation:
    """``a * b`` as scipy composes it (same formula and normalisation, the same bits), in numpy.

    scipy's ``Rotation.__mul__`` costs milliseconds per call on arrays of a
    few thousand rotations; this is the same arithmetic without its overhead.

    Parameters
    ----------
    a, b : Rotation, length T or single (broadcast)

    Returns
    -------
    Rotation, length T (single when both are)
    """
    from scipy.spatial.transform import Rotation

    quat = compose_quat(a.as_quat(), b.as_quat())
    return Rotation(quat, normalize=False)


def cardan_angles(rotation: Rotation, sequence: str = "XYZ") -> np.ndarray:
    """Split rotations into intrinsic Cardan angles (the paper's XYZ decomposition).

    ``R = R_a(alpha) R_b(beta) R_c(gamma)`` for the sequence ``abc``, as
    scipy's ``as_euler`` with upper-case (intrinsic) axes; alpha and gamma
    are in (-pi, pi], the middle angle beta in [-pi/2, pi/2]. At gimbal lock
    (beta = +-pi/2) only alpha +- gamma is defined; scipy's warning is
    silenced here, :func:`gimbal_lock_mask` reports it instead.

    Parameters
    ----------
    rotation : Rotation, length T
    sequence : str
        Three distinct upper-case axes, default ``"XYZ"``.

    Returns
    -------
    ndarray, shape (T, 3)
        Angles in radians, in the order of ``sequence``.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        angles = rotation.as_euler(sequence)
    return np.atleast_2d(angles)


def unwrap_angles(angles: np.ndarray) -> np.ndarray:
    """Remove 2 pi jumps along time, column by column.

    A Cardan angle crossing +-pi jumps by 2 pi between frames; unwrapping adds
    the multiple of 2 pi that keeps consecutive frames within pi of each
    other, so angles are continuous over time (``numpy.unwrap``).

    Parameters
    ----------
    angles : ndarray, shape (T, n)

    Returns
    -------
    ndarray, shape (T, n)
    """
    angles = np.asarray(angles, dtype=float)
    if angles.shape[0] < 2:
        return angles.copy()
    return np.unwrap(angles, axis=0)


def gimbal_lock_mask(middle: np.ndarray, margin: float = GIMBAL_MARGIN) -> np.ndarray:
    """Frames whose middle Cardan angle is within ``margin`` of +-pi/2.

    Parameters
    ----------
    middle : ndarray, shape (T,)
        The second angle of a Cardan decomposition (radians).
    margin : float
        Radians.

    Returns
    -------
    ndarray of bool, shape (T,)
    """
    return np.abs(np.asarray(middle, dtype=float)) > (np.pi / 2 - margin)


@dataclass(frozen=True)
class JointAngles:
    """Joint angles computed from segment orientations.

    Attributes
    ----------
    angles : ndarray, shape (T, n_joints)
        Radians, robot sign conventions, unwrapped over time.
    joint_names : tuple of str
        Robot joint names (``Skeleton.robot_joints`` order).
    gimbal_frames : dict of str to int
        Anatomical joint name -> number of frames near gimbal lock (only joints with some).
    """

    angles: np.ndarray
    joint_names: tuple[str, ...]
    gimbal_frames: dict = field(default_factory=dict)


def as_rotation_array(rot: Rotation, n: int | None = None) -> Rotation:
    """``rot`` as a stack of rotations: a single rotation repeated ``n`` times (once by default)."""
    from scipy.spatial.transform import Rotation

    if rot.single:
        quat = np.asarray(rot.as_quat()).reshape(1, 4)
        return Rotation.from_quat(np.repeat(quat, 1 if n is None else n, axis=0))
    return rot


def joint_angles_from_segment_orientations(
    orientations: Mapping[str, Rotation],
    skeleton: Skeleton,
    *,
    heading: Rotation | None = None,
    unwrap: bool = True,
    gimbal_margin: float = GIMBAL_MARGIN,
    axes: Mapping[str, tuple[Rotation, Rotation]] | None = None,
) -> JointAngles:
    """Robot joint angles from segment orientations under a skeleton (paper 3.1).

    For each joint of the skeleton: ``R12 = R01^T R02``
    (:func:`relative_rotation`), Cardan split in the joint's sequence
    (:func:`cardan_angles`), then for each kept angle
    ``robot = sign * angle + offset``; finally :func:`unwrap_angles` over
    time. The proximal segment ``world`` is the heading frame.

    Parameters
    ----------
    orientations : mapping of str to Rotation
        Segment name -> segment-to-world orientation, each of length T (after
        calibration, so that the neutral pose gives the heading frame).
    skeleton : Skeleton
    heading : Rotation, optional
        Orientation of the ``world`` (heading) frame; identity by default.
    unwrap : bool
        Unwrap the angles over time (default True).
    gimbal_margin : float
        See :func:`gimbal_lock_mask`.
    axes : mapping of str to (Rotation, Rotation), optional
        Joint name -> functional frames ``(C1, C2)`` (:func:`functional_frames`):
        that joint's rotation is ``C1^T R12 C2``.

    Returns
    -------
    JointAngles

    Raises
    ------
    DataError
        When a segment the skeleton needs has no orientation.
    """
    from scipy.spatial.transform import Rotation

    missing = [s for s in skeleton.used_segments if s not in orientations]
    if missing:
        raise DataError(f"no orientation for segment(s) {missing} needed by skeleton {skeleton.name}")
    lengths = {len(as_rotation_array(orientations[s])) for s in skeleton.used_segments}
    if len(lengths) != 1:
        raise DataError(f"segment orientations have different lengths {sorted(lengths)}")
    n = lengths.pop()
    world = as_rotation_array(heading if heading is not None else Rotation.identity(), n)
    columns: dict[str, np.ndarray] = {}
    gimbal: dict[str, int] = {}
    for joint in skeleton.joints:
        prox = world if joint.proximal == WORLD else as_rotation_array(orientations[joint.proximal])
        dist = as_rotation_array(orientations[joint.distal])
        rel = relative_rotation(prox, dist)
        if axes and joint.name in axes:
            rel = axes[joint.name][0].inv() * rel * axes[joint.name][1]
        euler = cardan_angles(rel, joint.sequence)
        locked = int(np.sum(gimbal_lock_mask(euler[:, 1], gimbal_margin)))
        if locked:
            gimbal[joint.name] = locked
        for dof in joint.dofs:
            columns[dof.robot_joint] = dof.sign * euler[:, joint.angle_index(dof.axis)] + dof.offset
    names = skeleton.robot_joints
    angles = np.column_stack([columns[name] for name in names])
    if unwrap:
        angles = unwrap_angles(angles)
    return JointAngles(angles=angles, joint_names=names, gimbal_frames=gimbal)


def segment_orientations_from_joint_angles(
    joint_angles: np.ndarray | Mapping[str, np.ndarray],
    skeleton: Skeleton,
    *,
    joint_names: Sequence[str] | None = None,
    heading: Rotation | None = None,
) -> dict[str, Rotation]:
    """Segment orientations that give the joint angles ``joint_angles`` under ``skeleton``.

    The inverse of :func:`joint_angles_from_segment_orientations`: each
    joint's relative rotation is rebuilt from its kept angles
    (``angle = sign * (robot - offset)``; the angles the skeleton does not
    keep are zero) by ``R12 = R_a(alpha) R_b(beta) R_c(gamma)`` in the joint's
    sequence, and chained from the heading frame outwards,
    ``R02 = R01 R12``. Segments that are no joint's distal segment (roots)
    get the heading orientation.

    Joint angles whose middle Cardan angle stays inside (-pi/2, pi/2) come
    back exactly (to rounding) through the forward function.

    To synthesise sensor recordings, apply mounting offsets with
    :func:`sensor_orientations_from_segments`.

    Parameters
    ----------
    joint_angles : ndarray, shape (T, n) or (n,), or mapping of str to ndarray (T,)
        Robot joint angles in radians. Joints of the skeleton not given are 0.
    skeleton : Skeleton
    joint_names : sequence of str, optional
        Column names of an array ``joint_angles``; default ``skeleton.robot_joints``.
    heading : Rotation, optional
        Orientation of the heading (``world``) frame in the world; identity by default.

    Returns
    -------
    dict of str to Rotation
        Every declared segment -> segment-to-world orientation, length T.

    Raises
    ------
    DataError
        On a shape mismatch or joint names the skeleton does not produce.
    """
    from scipy.spatial.transform import Rotation

    if isinstance(joint_angles, Mapping):
        values = {str(k): np.atleast_1d(np.asarray(v, dtype=float)) for k, v in joint_angles.items()}
    else:
        arr = np.asarray(joint_angles, dtype=float)
        if arr.ndim == 1:
            arr = arr[None, :]
        names = tuple(joint_names) if joint_names is not None else skeleton.robot_joints
        if arr.ndim != 2 or arr.shape[1] != len(names):
            raise DataError(f"joint angles of shape {arr.shape} for {len(names)} joint names")
        values = {name: arr[:, i] for i, name in enumerate(names)}
    unknown = sorted(set(values) - set(skeleton.robot_joints))
    if unknown:
        raise DataError(f"joint(s) {unknown} are not produced by skeleton {skeleton.name}")
    lengths = {v.shape[0] for v in values.values()}
    if len(lengths) > 1:
        raise DataError(f"joint angle series have different lengths {sorted(lengths)}")
    n = lengths.pop() if lengths else 1
    world = as_rotation_array(heading if heading is not None else Rotation.identity(), n)
    out: dict[str, Rotation] = {}
    distal = {j.distal for j in skeleton.joints}
    for seg in skeleton.segments:
        if seg not in distal:
            out[seg] = world
    for joint in skeleton.joint_order():
        euler = np.zeros((n, 3))
        for dof in joint.dofs:
            theta = values.get(dof.robot_joint)
            if theta is not None:
                euler[:, joint.angle_index(dof.axis)] = dof.sign * (theta - dof.offset)
        prox = world if joint.proximal == WORLD else out[joint.proximal]
        out[joint.distal] = prox * Rotation.from_euler(joint.sequence, euler)
    return out


def compose_quat(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Unit quaternion of the rotation ``p * q`` (scalar-last, broadcast), as scipy composes and normalises."""
    px, py, pz, pw = (p[..., i] for i in range(4))
    qx, qy, qz, qw = (q[..., i] for i in range(4))
    x = pw * qx + qw * px + (py * qz - pz * qy)  # p.w q.v + q.w p.v + p.v x q.v, in scipy's order
    y = pw * qy + qw * py + (pz * qx - px * qz)
    z = pw * qz + qw * pz + (px * qy - py * qx)
    w = pw * qw - px * qx - py * qy - pz * qz
    norm = np.sqrt(x * x + y * y + z * z + w * w)
    return np.stack([x / norm, y / norm, z / norm, w / norm], axis=-1)
