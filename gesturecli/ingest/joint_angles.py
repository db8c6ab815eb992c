"""Joint angles from segment orientations, and back (paper 3.1). Pure maths, no file I/O.

The paper records the absolute orientation of 8 body segments; for each
joint the rotation of the distal segment in the frame of the proximal one,
``R12 = R01^T R02``, is decomposed into Cardan angles (XYZ order) and the
angles matching the robot's degrees of freedom are kept. This module holds
one function per step:

* :func:`align_streams` - resample sensor streams on one clock by Slerp,
  reporting and bridging short gaps and refusing long ones;
* :func:`neutral_orientations`, :func:`heading_from_neutral`,
  :func:`mounting_offsets`, :func:`calibrate` - cancel the sensor mounting
  offsets with a neutral pose;
* :func:`heading_from_hinges` - which way the demonstrator faced, from the
  flexion of the hinge-like joints (elbows, knees);
* :func:`functional_hinge_axes`, :func:`functional_frames` - a hinge's flexion
  axis identified from the motion in both segments' frames (after Seel, Raisch
  and Schauer, Sensors 2014);
* :func:`relative_rotation`, :func:`cardan_angles`, :func:`unwrap_angles`,
  :func:`gimbal_lock_mask` - the joint angles themselves, assembled by
  :func:`joint_angles_from_segment_orientations`;
* :func:`segment_orientations_from_joint_angles` - the inverse: segment
  orientations that produce given joint angles under a skeleton (used by the
  tests and by the sample-data generator);
* :func:`still_bounds` - the moving part of a trajectory;
* :func:`align_joint_streams` - kinesthetic encoder streams on one clock.

Frames follow ``docs/skeleton.md``: x forward, y left, z up; at the neutral
pose (standing, arms hanging) every segment frame equals the heading frame.
Rotations are scipy ``Rotation`` objects; a "segment orientation" is the
segment-to-world rotation ``R_0i``.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from gesturecli.errors import DataError
from gesturecli.ingest.skeleton import WORLD, HeadingRule, Skeleton
from gesturecli.ingest.streams import JointStream, OrientationStream

if TYPE_CHECKING:  # scipy is imported where it is used: joint logs do without it (start-up)
    from scipy.spatial.transform import Rotation

#: Default longest gap (s) bridged by interpolation.
DEFAULT_MAX_GAP = 0.25
#: Middle Cardan angle within this many radians of +-pi/2 counts as near gimbal lock (5 deg).
GIMBAL_MARGIN = float(np.deg2rad(5.0))
#: Deviation (rad) from the first/last posture that counts as motion when trimming (about 3 deg).
STILL_THRESHOLD = 0.05
#: A step longer than this many nominal sample periods is a gap.
GAP_FACTOR = 1.5
#: Flexion range (rad, 5th to 95th percentile) a hinge joint needs to give the heading or its axis (20 deg).
HINGE_MIN_RANGE = float(np.deg2rad(20.0))
#: Cross-talk (rad RMS) above which the hinges' motion is not hinge-like enough to give the heading (20 deg).
HINGE_MAX_CROSS = float(np.deg2rad(20.0))
#: Multiplies a scalar-last quaternion into its inverse (conjugate).
_CONJUGATE = np.array([-1.0, -1.0, -1.0, 1.0])
#: Frames used to estimate the heading and the functional axes (evenly spread over the recording).
ESTIMATION_FRAMES = 2000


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

    quat = _compose_quat(a.as_quat(), b.as_quat())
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


def _as_rotation_array(rot: Rotation, n: int | None = None) -> Rotation:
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
    lengths = {len(_as_rotation_array(orientations[s])) for s in skeleton.used_segments}
    if len(lengths) != 1:
        raise DataError(f"segment orientations have different lengths {sorted(lengths)}")
    n = lengths.pop()
    world = _as_rotation_array(heading if heading is not None else Rotation.identity(), n)
    columns: dict[str, np.ndarray] = {}
    gimbal: dict[str, int] = {}
    for joint in skeleton.joints:
        prox = world if joint.proximal == WORLD else _as_rotation_array(orientations[joint.proximal])
        dist = _as_rotation_array(orientations[joint.distal])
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
    world = _as_rotation_array(heading if heading is not None else Rotation.identity(), n)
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


# ----------------------------------------------------------------------------- calibration


def neutral_orientations(orientations: Mapping[str, Rotation], frames: int) -> dict[str, Rotation]:
    """Mean orientation of each sensor over its first ``frames`` frames (the neutral pose).

    Parameters
    ----------
    orientations : mapping of str to Rotation (length T)
        Sensor-to-world orientations on a common clock.
    frames : int
        Number of leading frames averaged (``Rotation.mean``); all frames if
        larger than T.

    Returns
    -------
    dict of str to Rotation (single)
    """
    if frames < 1:
        raise DataError(f"calibration needs at least 1 frame, got {frames}")
    return {k: _as_rotation_array(r)[:frames].mean() for k, r in orientations.items()}


def heading_from_neutral(neutral: Mapping[str, Rotation], rule: HeadingRule = HeadingRule(WORLD)) -> Rotation:
    """The heading frame of the neutral pose: z up, x the demonstrator's forward direction.

    Parameters
    ----------
    neutral : mapping of str to Rotation (single)
        Neutral sensor orientations per segment (:func:`neutral_orientations`).
    rule : HeadingRule
        ``world``: the demonstrator faces the world's x axis (identity);
        ``<segment>:<axis>`` (axis x, y, z, -x, -y, -z): forward is the
        horizontal projection of that axis of the segment's sensor.

    Returns
    -------
    Rotation (single)
        A rotation about the world z axis.

    Raises
    ------
    DataError
        When the chosen axis is nearly vertical (no heading), or the segment is unknown.
    """
    from scipy.spatial.transform import Rotation

    if rule.method == WORLD:
        return Rotation.identity()
    if rule.segment not in neutral:
        raise DataError(f"calibration heading '{rule}': no sensor on segment '{rule.segment}'")
    fwd = neutral[rule.segment].apply(np.array(rule.vector))
    horizontal = float(np.hypot(fwd[0], fwd[1]))
    if horizontal < 0.3:
        raise DataError(
            f"calibration heading '{rule}': that sensor axis is within "
            f"{np.degrees(np.arcsin(min(horizontal, 1.0))):.0f} deg of vertical in the neutral "
            "pose, so it gives no forward direction; choose another axis"
        )
    return Rotation.from_euler("z", np.arctan2(fwd[1], fwd[0]))


def mounting_offsets(neutral: Mapping[str, Rotation], heading: Rotation) -> dict[str, Rotation]:
    """Sensor-to-segment rotations from the neutral pose.

    At the neutral pose every segment frame equals the heading frame H, so
    ``R_0S(n) R_SB = H`` gives the mounting offset ``R_SB = R_0S(n)^T H`` of
    each sensor S on its segment B.

    Parameters
    ----------
    neutral : mapping of str to Rotation (single)
    heading : Rotation (single)

    Returns
    -------
    dict of str to Rotation (single)
    """
    return {k: r.inv() * heading for k, r in neutral.items()}


def calibrate(sensor_orientations: Mapping[str, Rotation],
              offsets: Mapping[str, Rotation]) -> dict[str, Rotation]:
    """Segment orientations from sensor orientations: ``R_0B(t) = R_0S(t) R_SB``.

    With offsets from :func:`mounting_offsets` the neutral pose maps to the
    heading frame for every segment, so the joint angles are relative to the
    neutral pose and the sensors' mounting on the body cancels.

    Parameters
    ----------
    sensor_orientations : mapping of str to Rotation (length T)
    offsets : mapping of str to Rotation (single)

    Returns
    -------
    dict of str to Rotation (length T)
    """
    return {k: compose(r, offsets[k]) for k, r in sensor_orientations.items()}


def sensor_orientations_from_segments(segment_orientations: Mapping[str, Rotation],
                                      offsets: Mapping[str, Rotation]) -> dict[str, Rotation]:
    """Sensor orientations of sensors mounted with ``offsets``: ``R_0S = R_0B R_SB^T``.

    The inverse of :func:`calibrate`, to synthesise recordings from segment
    orientations (:func:`segment_orientations_from_joint_angles`).

    Parameters
    ----------
    segment_orientations : mapping of str to Rotation (length T)
    offsets : mapping of str to Rotation (single)
        Sensor-to-segment rotation of the sensor on each segment present.

    Returns
    -------
    dict of str to Rotation (length T), for the segments in ``offsets``
    """
    return {k: segment_orientations[k] * r.inv() for k, r in offsets.items()}


@dataclass(frozen=True)
class Heading:
    """Which way the demonstrator faced, and how it was found.

    Attributes
    ----------
    rotation : Rotation (single)
        The heading frame H, a rotation about the world's z axis.
    method : str
        ``"hinge"``, ``"forward"`` (a ``<segment>:<axis>`` rule), ``"world"``
        or ``"segment frames"`` (the file's own calibrated frames).
    detail : str
        How, for the summary and the metadata.
    """

    rotation: Rotation
    method: str
    detail: str

    @property
    def degrees(self) -> float:
        """The heading angle about z, degrees in (-180, 180]."""
        return float(np.degrees(self.rotation.as_euler("ZYX")[0]))

    def describe(self) -> str:
        """``"hinge 37.2 deg (...)"`` for messages."""
        return f"{self.method} {self.degrees:.1f} deg ({self.detail})"


def _about_z(psi: float) -> Rotation:
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler("z", psi)


def _cross_axis(joint) -> str:
    """The horizontal axis perpendicular to a hinge's flexion axis (the one a hinge never turns about)."""
    return "x" if joint.hinge == "y" else "y"


def hinge_cross_talk(relative: Rotation, joint, psi: float) -> np.ndarray:
    """A hinge's Cardan angle about its cross axis when the heading frame is turned by ``psi``.

    With offsets computed for a heading of 0, the relative rotation of a joint
    is ``R12_0 = H R12 H^T`` for the true heading ``H``; conjugating back by
    ``Rz(psi)`` gives the joint's rotation for the heading ``psi``. A hinge
    (flexion about ``joint.hinge``, rotation about the long axis z) never
    turns about the third, horizontal, axis: that angle is the cross-talk.

    Parameters
    ----------
    relative : Rotation, length T
        ``R12`` computed with a heading of 0.
    joint : JointSpec
        A hinge (``joint.hinge`` set).
    psi : float
        Radians.

    Returns
    -------
    ndarray, shape (T,)
        Radians.
    """
    h = _about_z(psi)
    euler = cardan_angles(compose(compose(h.inv(), relative), h), joint.sequence)
    return euler[:, joint.angle_index(_cross_axis(joint))]


def _compose_quat(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Unit quaternion of the rotation ``p * q`` (scalar-last, broadcast), as scipy composes and normalises."""
    px, py, pz, pw = (p[..., i] for i in range(4))
    qx, qy, qz, qw = (q[..., i] for i in range(4))
    x = pw * qx + qw * px + (py * qz - pz * qy)  # p.w q.v + q.w p.v + p.v x q.v, in scipy's order
    y = pw * qy + qw * py + (pz * qx - px * qz)
    z = pw * qz + qw * pz + (px * qy - py * qx)
    w = pw * qw - px * qx - py * qy - pz * qz
    norm = np.sqrt(x * x + y * y + z * z + w * w)
    return np.stack([x / norm, y / norm, z / norm, w / norm], axis=-1)


def hinge_cross_talk_grid(relative: Rotation, joint, psis: np.ndarray) -> np.ndarray:
    """:func:`hinge_cross_talk` for several headings at once.

    The conjugation ``Rz(psi)^T R12 Rz(psi)`` is composed with numpy by
    scipy's own formula and normalisation, so each row equals
    :func:`hinge_cross_talk` of its ``psi`` bit for bit, without one scipy
    composition per heading.

    Parameters
    ----------
    relative : Rotation, length T
    joint : JointSpec
    psis : ndarray, shape (P,)
        Radians.

    Returns
    -------
    ndarray, shape (P, T)
        Radians.
    """
    from scipy.spatial.transform import Rotation

    rel = relative.as_quat()[None, :, :]
    out = np.empty((len(psis), rel.shape[1]))
    for a in range(0, len(psis), 8):  # 8 headings at a time: a few MB at most
        h = np.stack([_about_z(float(p)).as_quat() for p in psis[a:a + 8]])[:, None, :]
        h_inv = h * np.array([-1.0, -1.0, -1.0, 1.0])
        quat = _compose_quat(_compose_quat(h_inv, rel), h)
        euler = cardan_angles(Rotation(quat.reshape(-1, 4), normalize=False), joint.sequence)
        out[a:a + 8] = euler[:, joint.angle_index(_cross_axis(joint))].reshape(h.shape[0], -1)
    return out


def hinge_flexion(relative: Rotation, joint, psi: float) -> np.ndarray:
    """The robot flexion angle (sign applied, radians) of a hinge for the heading ``psi``; shape (T,)."""
    h = _about_z(psi)
    dof = joint.flexion
    euler = cardan_angles(compose(compose(h.inv(), relative), h), joint.sequence)
    return dof.sign * euler[:, joint.angle_index(dof.axis)] + dof.offset


def _flexion_range(flexion: np.ndarray) -> float:
    lo, hi = np.percentile(flexion, [5, 95])
    return float(hi - lo)


def heading_from_hinges(relatives: Mapping[str, Rotation], skeleton: Skeleton,
                        min_range: float = HINGE_MIN_RANGE,
                        max_cross: float = HINGE_MAX_CROSS) -> tuple[Heading | None, str]:
    """The heading from the flexion of the hinge-like joints (elbows, knees).

    At the neutral pose every segment frame is the heading frame, so a
    hinge's flexion axis, fixed in the proximal segment, points along the
    demonstrator's lateral axis: the heading is the angle ``psi`` about the
    vertical for which the hinges turn least about their cross axis
    (:func:`hinge_cross_talk`, least squares over the frames from a 5 degree
    grid start). ``psi`` and ``psi + pi`` fit equally (flexion changes sign):
    the one whose flexion is positive on average is kept (elbows and knees
    bend one way). Joints whose flexion range (5th to 95th percentile) is
    below ``min_range`` are not used, and a fit whose cross-talk stays above
    ``max_cross`` (RMS) is refused: the motion is not hinge-like.

    The result does not depend on the room: turning every sensor by the same
    rotation about the vertical turns the heading by it.

    Parameters
    ----------
    relatives : mapping of str to Rotation (length T)
        Joint name -> ``R12`` of the skeleton's hinges, computed with a heading of 0.
    skeleton : Skeleton
    min_range, max_cross : float
        Radians.

    Returns
    -------
    heading : Heading or None
        None when no hinge bends enough or the fit is poor.
    reason : str
        Why not, when None ("" otherwise).
    """
    from scipy.optimize import least_squares

    hinges = [j for j in skeleton.hinges if j.name in relatives]
    if not hinges:
        return None, "it declares no hinge joint"
    grid = np.deg2rad(np.arange(-180.0, 180.0, 5.0))

    def residuals(psi: float, joints) -> np.ndarray:
        return np.concatenate([hinge_cross_talk(relatives[j.name], j, psi) for j in joints])

    def fit(joints) -> float:
        cross = np.concatenate([hinge_cross_talk_grid(relatives[j.name], j, grid) for j in joints], axis=1)
        costs = [float(np.sum(row ** 2)) for row in cross]
        start = float(grid[int(np.argmin(costs))])
        psi = float(least_squares(lambda p: residuals(p[0], joints), [start], xtol=1e-15, ftol=1e-15,
                                  gtol=1e-15).x[0])
        flex = np.concatenate([hinge_flexion(relatives[j.name], j, psi) for j in joints])
        return psi + np.pi if np.mean(flex) < 0 else psi

    psi = fit(hinges)
    ranges = {j.name: _flexion_range(hinge_flexion(relatives[j.name], j, psi)) for j in hinges}
    moving = [j for j in hinges if ranges[j.name] >= min_range]
    if not moving:
        return None, (f"its hinge joints ({', '.join(j.name for j in hinges)}) bend less than "
                      f"{np.degrees(min_range):.0f} deg")
    if len(moving) < len(hinges):
        psi = fit(moving)
    psi = float(np.angle(np.exp(1j * psi)))
    cross = float(np.sqrt(np.mean(residuals(psi, moving) ** 2)))
    used = ", ".join(f"{j.name} {np.degrees(ranges[j.name]):.0f} deg" for j in moving)
    if cross > max_cross:
        return None, (f"its hinge joints ({used}) do not move like hinges (cross-talk "
                      f"{np.degrees(cross):.0f} deg RMS at best)")
    return Heading(_about_z(psi), "hinge",
                   f"flexion axis of {used}; cross-talk {np.degrees(cross):.1f} deg RMS"), ""


def _minimal_rotation(a: np.ndarray, b: np.ndarray) -> Rotation:
    """The smallest rotation taking unit vector ``a`` to unit vector ``b``."""
    from scipy.spatial.transform import Rotation

    axis = np.cross(a, b)
    s, c = float(np.linalg.norm(axis)), float(np.dot(a, b))
    if s < 1e-12:
        if c > 0:
            return Rotation.identity()
        perp = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        return Rotation.from_rotvec(np.pi * perp / np.linalg.norm(perp))
    return Rotation.from_rotvec(axis / s * np.arctan2(s, c))


@dataclass(frozen=True)
class FunctionalAxes:
    """A hinge's flexion axis identified from the motion.

    Attributes
    ----------
    proximal, distal : ndarray, shape (3,)
        Unit flexion axis in the proximal and in the distal segment's frame.
    spread : float
        Second singular value over the first (0: the motion is a perfect
        hinge about a well-defined axis; near 1: no axis found).
    tilt_deg : float
        Angle between the identified axis and the segment's axis (degrees).
    """

    proximal: np.ndarray
    distal: np.ndarray
    spread: float
    tilt_deg: float


def functional_hinge_axes(relative: Rotation, axis: str = "y") -> FunctionalAxes:
    """The flexion axis of a hinge, in both segments' frames, from its motion.

    Seel, Raisch and Schauer (Sensors 2014) identify a knee's axis from two
    gyroscopes by asking the joint's angular velocity to lie along one axis
    fixed in both segments. With orientations the same constraint reads
    ``R12(t) j2 = j1`` for every frame: ``j1`` (proximal frame) and ``j2``
    (distal frame) maximise ``sum_t j1^T R12(t) j2``, the leading singular
    vectors of the mean rotation matrix. The sign is the one closer to the
    segment's ``axis``.

    Parameters
    ----------
    relative : Rotation, length T
        The joint's ``R12`` over the motion.
    axis : {"x", "y"}
        The segment axis the flexion is nominally about.

    Returns
    -------
    FunctionalAxes
    """
    mean = np.mean(np.atleast_3d(relative.as_matrix()), axis=0)
    u, sv, vt = np.linalg.svd(mean)
    j1, j2 = u[:, 0], vt[0]
    nominal = np.eye(3)["xyz".index(axis)]
    if np.dot(j1, nominal) < 0:
        j1, j2 = -j1, -j2
    tilt = float(np.degrees(np.arccos(np.clip(np.dot(j1, nominal), -1.0, 1.0))))
    return FunctionalAxes(proximal=j1, distal=j2, spread=float(sv[1] / sv[0]), tilt_deg=tilt)


def functional_frames(found: FunctionalAxes, axis: str = "y") -> tuple[Rotation, Rotation]:
    """The joint frames ``(C1, C2)`` that put a hinge's flexion on the segment axis ``axis``.

    After calibration the two segment frames coincide at the neutral pose
    (``R12 = I``), where the hinge axis is one vector in both: the mean of the
    two identified axes. ``C1 = C2 = C`` is the smallest rotation taking
    ``axis`` to it, so the joint's rotation ``C^T R12 C`` is still the
    identity at the neutral pose and a pure hinge turns about ``axis`` only.
    """
    nominal = np.eye(3)["xyz".index(axis)]
    mean = found.proximal + found.distal
    c = _minimal_rotation(nominal, mean / np.linalg.norm(mean))
    return c, c


def spread_frames(n: int, most: int = ESTIMATION_FRAMES) -> np.ndarray:
    """Indices of at most ``most`` frames evenly spread over ``n`` (for the estimators)."""
    return np.unique(np.linspace(0, n - 1, min(n, most)).round().astype(int))


# ----------------------------------------------------------------------------- clocks and gaps


@dataclass(frozen=True)
class Gap:
    """A stretch of a stream without samples.

    Attributes
    ----------
    stream : str
        Stream label (name and file).
    start, duration : float
        Time of the last sample before the gap, relative to the stream's
        first sample, and the time to the next sample (s).
    place : str
        Place in the file of the sample before the gap.
    """

    stream: str
    start: float
    duration: float
    place: str


def nominal_step(time: np.ndarray) -> float:
    """The stream's sample period (s).

    The median time step, refined to the span divided by the whole number of
    such steps it holds, so that timestamp jitter does not bias the clock.
    The steps are the one temporary of the time's length (the median
    partitions them in place).
    """
    t = np.asarray(time, dtype=float)
    steps = np.diff(t)
    if not steps.size:
        return float("nan")
    med = float(np.median(steps, overwrite_input=True))
    if not med > 0:
        return med
    count = round(float(t[-1] - t[0]) / med)
    return float(t[-1] - t[0]) / count if count > 0 else med


def stream_step(stream: OrientationStream | JointStream) -> float:
    """A stream's native sample period: :func:`nominal_step` of its times, or the one kept
    by a decimating reader (``info["native"]``, :class:`~.streams.NativeRate`)."""
    native = getattr(stream, "info", {}).get("native")
    return native.step if native is not None else nominal_step(stream.time)


def find_gaps(stream: OrientationStream | JointStream, t0: float, t1: float,
              step: float | None = None, factor: float = GAP_FACTOR) -> list[Gap]:
    """Gaps of a stream between times t0 and t1: steps longer than ``factor`` periods.

    Parameters
    ----------
    stream : OrientationStream or JointStream
        With strictly increasing time.
    t0, t1 : float
        Only gaps overlapping [t0, t1] are returned.
    step : float, optional
        Nominal period; default :func:`nominal_step`.
    factor : float

    Returns
    -------
    list of Gap
    """
    t = np.asarray(stream.time, dtype=float)
    native = getattr(stream, "info", {}).get("native")
    if native is not None:  # decimated: the gaps were found at the native rate while reading
        step = native.step if step is None else step
        end = native.gap_time + native.gap_duration
        idx = np.flatnonzero((native.gap_duration > factor * step) & (end > t0) & (native.gap_time < t1))
        return [Gap(stream.label, float(native.gap_time[i] - t[0]), float(native.gap_duration[i]),
                    f"{stream.place_label} {int(native.gap_place[i])}") for i in idx]
    step = nominal_step(t) if step is None else step
    dt = np.diff(t)
    idx = np.flatnonzero((dt > factor * step) & (t[1:] > t0) & (t[:-1] < t1))
    return [Gap(stream.label, float(t[i] - t[0]), float(dt[i]), stream.where(int(i))) for i in idx]


@dataclass(frozen=True)
class Aligned:
    """Streams resampled on one clock.

    Attributes
    ----------
    time : ndarray, shape (T,)
        The common clock (s, on the recordings' clock).
    orientations : dict of str to Rotation
        Stream key -> orientations at ``time``.
    rate : float
        Samples per second of the common clock.
    gaps : list of Gap
        Gaps bridged by interpolation.
    """

    time: np.ndarray
    orientations: dict
    rate: float
    gaps: list


def common_clock(streams: Sequence, rate: float | None = None) -> np.ndarray:
    """Equally spaced times covering the span all streams share.

    Parameters
    ----------
    streams : sequence of OrientationStream or JointStream
    rate : float, optional
        Samples per second; default the fastest stream's nominal rate.

    Returns
    -------
    ndarray, shape (T,)

    Raises
    ------
    DataError
        When the streams do not overlap for at least two samples.
    """
    t0 = max(float(s.time[0]) for s in streams)
    t1 = min(float(s.time[-1]) for s in streams)
    step = 1.0 / rate if rate else min(stream_step(s) for s in streams)
    if not np.isfinite(step) or step <= 0:
        raise DataError("cannot find the streams' sample rate (fewer than two samples)")
    if t1 - t0 < step:
        spans = "; ".join(f"{s.label}: {float(s.time[0]):.6g} to {float(s.time[-1]):.6g} s"
                          for s in streams)
        raise DataError(f"the streams do not overlap in time ({spans}); they must be recorded "
                        "together, on one clock")
    n = int(np.floor((t1 - t0) / step + 1e-3)) + 1  # tolerate clock jitter; ends are clipped
    return t0 + step * np.arange(n)


def _check_gaps(streams: Sequence, t0: float, t1: float, max_gap: float) -> list[Gap]:
    gaps: list[Gap] = []
    for s in streams:
        found = find_gaps(s, t0, t1)
        long = [g for g in found if g.duration > max_gap]
        if long:
            g = max(long, key=lambda g: g.duration)
            raise DataError(
                f"{g.stream}: no data for {g.duration:.3g} s after {g.place} "
                f"({g.start:.6g} s after its start), longer than the longest gap bridged "
                f"(--max-gap {max_gap:g} s); cut the recording or raise --max-gap"
            )
        gaps.extend(found)
    return gaps


def clock_and_gaps(streams: Sequence, *, rate: float | None = None,
                   max_gap: float = DEFAULT_MAX_GAP) -> tuple[np.ndarray, list[Gap]]:
    """The common clock of streams (:func:`common_clock`) and their gaps on it.

    Raises
    ------
    DataError
        When the streams do not overlap or a gap is longer than ``max_gap``.
    """
    grid = common_clock(streams, rate)
    return grid, _check_gaps(streams, float(grid[0]), float(grid[-1]), max_gap)


def slerp_window(t: np.ndarray, times: np.ndarray) -> tuple[np.ndarray, int, int]:
    """``times`` clipped to ``[t[0], t[-1]]``, and the samples ``lo:hi`` of ``t`` that
    :func:`slerp_at` interpolates between: from the last at or before the first time to
    the first at or after the last one (at least two samples when ``t`` has them)."""
    times = np.clip(np.asarray(times, dtype=float), t[0], t[-1])
    lo = max(int(np.searchsorted(t, times[0], side="right")) - 1, 0)
    hi = min(int(np.searchsorted(t, times[-1], side="left")) + 1, t.shape[0])
    if hi - lo < 2:
        lo, hi = max(0, min(lo, t.shape[0] - 2)), min(t.shape[0], max(lo, 0) + 2)
    return times, lo, hi


def slerp_at(stream: OrientationStream, times: np.ndarray) -> Rotation:
    """A stream's orientation at ``times`` by Slerp between its neighbouring samples.

    ``R(t) = R_i exp(alpha log(R_i^T R_{i+1}))``, ``alpha = (t - t_i) / (t_{i+1} - t_i)``:
    scipy's ``Slerp`` on the samples around ``times`` (the first of them at or
    before ``times[0]``), computed only for the intervals the times fall in, with
    scipy's own arithmetic (:func:`compose`, ``as_rotvec``, ``from_rotvec``), so
    the result is the same bits as ``Slerp`` at a fraction of its cost on long
    streams (tests/test_ingest_joint_angles.py keeps ``Slerp`` as the reference).
    Times outside the stream are clipped to its ends.

    Parameters
    ----------
    stream : OrientationStream
        Cleaned (strictly increasing time, unit quaternions).
    times : ndarray, shape (n,)
        Increasing.

    Returns
    -------
    Rotation, length n
    """
    from scipy.spatial.transform import Rotation

    t = stream.time
    times, lo, hi = slerp_window(t, times)
    if hi - lo < 2:
        raise ValueError("`rotations` must be a sequence of at least 2 rotations.")
    ind = np.searchsorted(t[lo:hi], times) - 1  # Slerp's interval rule on the samples lo..hi-1
    ind[times == t[lo]] = 0
    if ind.size and (int(ind.min()) < 0 or int(ind.max()) > hi - lo - 2):
        raise ValueError(f"Interpolation times must be within the range [{t[lo]}, {t[hi - 1]}], both inclusive.")
    ind += lo
    alpha = (times - t[ind]) / (t[ind + 1] - t[ind])
    start = Rotation.from_quat(stream.quat[ind]).as_quat()
    step = _compose_quat(start * _CONJUGATE, Rotation.from_quat(stream.quat[ind + 1]).as_quat())
    rotvec = Rotation(step, normalize=False, copy=False).as_rotvec()
    turn = Rotation.from_rotvec(rotvec * alpha[:, None]).as_quat()
    return Rotation(_compose_quat(start, turn), normalize=False, copy=False)


def align_streams(streams: Mapping[str, OrientationStream], *, rate: float | None = None,
                  max_gap: float = DEFAULT_MAX_GAP) -> Aligned:
    """Resample orientation streams on one clock by spherical linear interpolation.

    The common clock spans the time all streams share (by their timestamps,
    not their row numbers), at ``rate`` or the fastest stream's rate. Each
    stream is interpolated with Slerp (constant angular velocity between
    consecutive samples, :func:`slerp_at`). Gaps (steps longer than 1.5
    sample periods, such as dropped packets or rows without a valid
    orientation) up to ``max_gap`` seconds are bridged and reported; longer
    ones are refused.

    Parameters
    ----------
    streams : mapping of str to OrientationStream
        Cleaned streams (:func:`~gesturecli.ingest.streams.clean_orientation_stream`).
    rate : float, optional
        Samples per second of the common clock.
    max_gap : float
        Longest gap bridged, seconds.

    Returns
    -------
    Aligned

    Raises
    ------
    DataError
        When the streams do not overlap, or a gap is longer than ``max_gap``
        (naming the file, place and duration).
    """
    if not streams:
        raise DataError("no orientation stream to align")
    grid, gaps = clock_and_gaps(list(streams.values()), rate=rate, max_gap=max_gap)
    out = {key: slerp_at(s, grid) for key, s in streams.items()}
    step = float(grid[1] - grid[0]) if grid.size > 1 else float("nan")
    return Aligned(time=grid, orientations=out, rate=1.0 / step, gaps=gaps)


def joint_angles_on_clock(streams: Mapping[str, OrientationStream], grid: np.ndarray, skeleton: Skeleton,
                          offsets: Mapping[str, Rotation], *, heading: Rotation | None = None,
                          gimbal_margin: float = GIMBAL_MARGIN, chunk: int = 4096,
                          axes: Mapping[str, tuple[Rotation, Rotation]] | None = None) -> JointAngles:
    """Joint angles of sensor streams on a clock, computed a window of frames at a time.

    For each window of ``chunk`` frames: :func:`slerp_at` each stream,
    :func:`calibrate` with ``offsets``, then
    :func:`joint_angles_from_segment_orientations`; the windows are unwrapped
    as one series. The result equals aligning everything first, but memory
    holds only the output and one window.

    Parameters
    ----------
    streams : mapping of str to OrientationStream
        Segment -> its cleaned sensor stream.
    grid : ndarray, shape (T,)
        The clock (:func:`clock_and_gaps`).
    skeleton : Skeleton
    offsets : mapping of str to Rotation
        Mounting offsets (:func:`mounting_offsets`).
    heading : Rotation, optional
    gimbal_margin : float
    chunk : int
        Frames per window.
    axes : mapping, optional
        Functional joint frames, see :func:`joint_angles_from_segment_orientations`.

    Returns
    -------
    JointAngles
    """
    names = skeleton.robot_joints
    out = np.empty((grid.shape[0], len(names)))
    gimbal: dict[str, int] = {}
    for a in range(0, grid.shape[0], chunk):
        b = min(a + chunk, grid.shape[0])
        window = {seg: slerp_at(s, grid[a:b]) for seg, s in streams.items()}
        window = calibrate(window, offsets)  # the sensors' orientations let go of once calibrated
        part = joint_angles_from_segment_orientations(window, skeleton, heading=heading,
                                                      unwrap=False, gimbal_margin=gimbal_margin, axes=axes)
        window = None  # nor held while the window is unwrapped
        for joint, count in part.gimbal_frames.items():
            gimbal[joint] = gimbal.get(joint, 0) + count
        if a == 0:
            out[a:b] = unwrap_angles(part.angles)
        else:  # continue the unwrapping from the last frame of the previous window
            out[a:b] = unwrap_angles(np.vstack([out[a - 1:a], part.angles]))[1:]
    return JointAngles(angles=out, joint_names=names, gimbal_frames=gimbal)


def align_joint_streams(streams: Sequence[JointStream], *, rate: float | None = None,
                        max_gap: float = DEFAULT_MAX_GAP) -> tuple[np.ndarray, np.ndarray, list[Gap]]:
    """Resample joint-encoder streams on one clock by linear interpolation.

    Same clock and gap rules as :func:`align_streams`.

    Parameters
    ----------
    streams : sequence of JointStream
    rate : float, optional
    max_gap : float

    Returns
    -------
    time : ndarray, shape (T,)
    positions : ndarray, shape (T, n_streams)
    gaps : list of Gap
    """
    if not streams:
        raise DataError("no joint stream to align")
    grid = common_clock(streams, rate)
    gaps = _check_gaps(streams, float(grid[0]), float(grid[-1]), max_gap)
    pos = np.column_stack([np.interp(grid, s.time, s.position) for s in streams])
    return grid, pos, gaps


# ----------------------------------------------------------------------------- trimming


def still_bounds(angles: np.ndarray, threshold: float = STILL_THRESHOLD,
                 reference_frames: int = 5) -> tuple[int, int]:
    """The moving part of a trajectory: drop still frames at both ends.

    A frame is still at the start while every joint stays within
    ``threshold`` radians of the starting posture (the mean of the first
    ``reference_frames`` frames), and likewise at the end with the final
    posture. One still frame is kept on each side so the motion starts and
    ends at rest.

    Parameters
    ----------
    angles : ndarray, shape (T, n)
        Joint angles; NaN columns (unrecorded joints) are ignored.
    threshold : float
        Radians.
    reference_frames : int

    Returns
    -------
    start, stop : int
        ``angles[start:stop]`` is the kept part; ``(0, T)`` when nothing moves.
    """
    a = np.asarray(angles, dtype=float)
    a = a[:, np.all(np.isfinite(a), axis=0)]
    n = a.shape[0]
    if n < 3 or a.shape[1] == 0:
        return 0, n
    k = max(1, min(reference_frames, n))
    dev_start = np.max(np.abs(a - a[:k].mean(axis=0)), axis=1)
    dev_end = np.max(np.abs(a - a[-k:].mean(axis=0)), axis=1)
    moving_start = np.flatnonzero(dev_start > threshold)
    moving_end = np.flatnonzero(dev_end > threshold)
    if moving_start.size == 0 or moving_end.size == 0:
        return 0, n
    start = max(0, int(moving_start[0]) - 1)
    stop = min(n, int(moving_end[-1]) + 2)
    if stop - start < 2:
        return 0, n
    return start, stop
