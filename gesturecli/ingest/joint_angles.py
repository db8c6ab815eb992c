"""Joint angles from segment orientations, and back (paper 3.1). Pure maths, no file I/O.

The paper records the absolute orientation of 8 body segments; for each
joint the rotation of the distal segment in the frame of the proximal one,
``R12 = R01^T R02``, is decomposed into Cardan angles (XYZ order) and the
angles matching the robot's degrees of freedom are kept. One function per
step, each in the module of its part and importable from here too
(:mod:`.cardan` the angles, :mod:`.calibration` calibration and heading,
:mod:`.clocks` clocks and gaps; this module assembles them on a clock and
trims):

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

from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np

from gesturecli.ingest import spill
from gesturecli.ingest.calibration import (  # noqa: F401 - re-exported: joint_angles was their home
    ESTIMATION_FRAMES,
    HINGE_MAX_CROSS,
    HINGE_MIN_RANGE,
    FunctionalAxes,
    Heading,
    calibrate,
    functional_frames,
    functional_hinge_axes,
    heading_from_hinges,
    heading_from_neutral,
    hinge_cross_talk,
    hinge_cross_talk_grid,
    hinge_flexion,
    mounting_offsets,
    neutral_orientations,
    sensor_orientations_from_segments,
    spread_frames,
)
from gesturecli.ingest.cardan import (  # noqa: F401 - re-exported
    GIMBAL_MARGIN,
    JointAngles,
    cardan_angles,
    compose,
    gimbal_lock_mask,
    joint_angles_from_segment_orientations,
    relative_rotation,
    segment_orientations_from_joint_angles,
    unwrap_angles,
)
from gesturecli.ingest.clocks import (  # noqa: F401 - re-exported
    DEFAULT_MAX_GAP,
    GAP_FACTOR,
    Aligned,
    Gap,
    align_joint_streams,
    align_streams,
    clock_and_gaps,
    common_clock,
    find_gaps,
    nominal_step,
    slerp_at,
    slerp_window,
    stream_step,
)
from gesturecli.ingest.skeleton import Skeleton
from gesturecli.ingest.streams import OrientationStream

if TYPE_CHECKING:  # scipy is imported where it is used: joint logs do without it (start-up)
    from scipy.spatial.transform import Rotation

#: Deviation (rad) from the first/last posture that counts as motion when trimming (about 3 deg).
STILL_THRESHOLD = 0.05


# ----------------------------------------------------------------------------- joint angles on a clock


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
        for s in streams.values():  # the samples done with (of spilled streams: their pages)
            spill.release_before(s, grid[b - 1])
        for joint, count in part.gimbal_frames.items():
            gimbal[joint] = gimbal.get(joint, 0) + count
        if a == 0:
            out[a:b] = unwrap_angles(part.angles)
        else:  # continue the unwrapping from the last frame of the previous window
            out[a:b] = unwrap_angles(np.vstack([out[a - 1:a], part.angles]))[1:]
    return JointAngles(angles=out, joint_names=names, gimbal_frames=gimbal)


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
