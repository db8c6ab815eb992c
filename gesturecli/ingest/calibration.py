"""Calibration and heading: mounting offsets from a neutral pose, which way the person faced (paper 3.1).

:func:`neutral_orientations`, :func:`heading_from_neutral`, :func:`mounting_offsets`,
:func:`calibrate` cancel the sensor mounting offsets with a neutral pose;
:func:`heading_from_hinges` finds the heading from the flexion of the hinge-like joints;
:func:`functional_hinge_axes`, :func:`functional_frames` identify a hinge's flexion axis from the
motion in both segments' frames (after Seel, Raisch and Schauer, Sensors 2014). Pure maths, no
file I/O; frames and rotations as in :mod:`gesturecli.ingest.joint_angles`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from gesturecli.errors import DataError
from gesturecli.ingest.cardan import as_rotation_array, cardan_angles, compose, compose_quat
from gesturecli.ingest.skeleton import WORLD, HeadingRule, Skeleton

if TYPE_CHECKING:  # scipy is imported where it is used: joint logs do without it (start-up)
    from scipy.spatial.transform import Rotation

#: Flexion range (rad, 5th to 95th percentile) a hinge joint needs to give the heading or its axis (20 deg).
HINGE_MIN_RANGE = float(np.deg2rad(20.0))
#: Cross-talk (rad RMS) above which the hinges' motion is not hinge-like enough to give the heading (20 deg).
HINGE_MAX_CROSS = float(np.deg2rad(20.0))
#: Frames used to estimate the heading and the functional axes (evenly spread over the recording).
ESTIMATION_FRAMES = 2000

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
    return {k: as_rotation_array(r)[:frames].mean() for k, r in orientations.items()}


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
        quat = compose_quat(compose_quat(h_inv, rel), h)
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
