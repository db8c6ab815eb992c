"""The retargeting stage of ingest: calibrated segment streams on a clock -> a robot's joint angles.

:func:`robot_chains` reads the robot's kinematic tree from its URDF
(:func:`gesturecli.robot.chain.read_tree`) and the skeleton's ``[retarget]`` entry for that
robot; :func:`retarget_on_clock` interpolates, calibrates and retargets the streams a window of
frames at a time (:func:`.solve.retarget`); :func:`report` says what the robot dropped and which
frames went past its limits, for the demonstration's metadata and ingest's summary.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np

from gesturecli.errors import InputError
from gesturecli.ingest import spill
from gesturecli.retarget import solve
from gesturecli.retarget.chains import RobotChains, build_chains, heading_axes

#: Readers whose segment orientations come from motion capture (a body model fitted to markers or
#: sensors: twists consistent from segment to segment); the others read motion sensors, each with
#: its own noise (:func:`.solve.hinge_reaching_twist`).
MOCAP_READERS = ("mvnx", "bvh", "csv")
#: Frames retargeted at a time (:func:`retarget_on_clock`): each holds about 2.3 KiB of the
#: window's rotations (the segments', the links' targets and what they reach), 2.3 MiB a window.
WINDOW = 1024


@dataclass(frozen=True)
class Robot:
    """A robot to retarget to: its chains and where its URDF is."""

    urdf: str
    chains: RobotChains

    @property
    def name(self) -> str:
        return self.chains.robot


def robot_chains(skeleton, urdf: str | Path | None = None, present=None) -> Robot | None:
    """The robot's chains for a skeleton; None when the skeleton has no ``[retarget]`` table.

    Parameters
    ----------
    skeleton : Skeleton
    urdf : str or Path, optional
        The robot's URDF (``ingest --robot``); default the shipped HOAP-3-like robot.
    present : collection of str, optional
        The segments recorded: the links of the others are not driven (they stay at zero), with
        a warning naming them (a humanoid's legs from a recording of the arms). Default all.

    Raises
    ------
    InputError
        An unreadable URDF, or a skeleton without a ``[retarget.robots.<name>]`` table for it.
    """
    from gesturecli.robot.chain import read_tree
    from gesturecli.robot.urdf import urdf_file

    spec = skeleton.retarget
    if spec is None:
        if urdf is not None:
            raise InputError(f"--robot {urdf}: skeleton {skeleton.name} has no [retarget] table "
                             "(docs/skeleton.md#retarget)")
        return None
    if urdf is None:
        tree = _shipped_tree()
    else:
        with urdf_file(urdf) as path:
            tree = read_tree(path)
    name = tree.name
    urdf = "the shipped robot" if urdf is None else str(urdf)
    drive = spec.robots.get(name)
    if drive is None:
        raise InputError(f"robot {name!r} ({urdf}): skeleton {skeleton.name} has no [retarget.robots.{name}] "
                         f"table saying which links its segments drive (it has: "
                         f"{', '.join(spec.robots) or 'none'}; docs/skeleton.md#retarget)")
    links, ends = _recorded_links(drive, present, name)
    return Robot(urdf=str(urdf), chains=build_chains(tree, name, drive.root, links, ends,
                                                     heading_axes(drive.up, drive.forward)))


@cache
def _shipped_tree():
    """The shipped robot's kinematic tree (``KinematicTree``), read once per process.

    Ingest of motion-sensor recordings retargets onto it by default; the URDF is package data, which
    does not change under a running process, and the tree is frozen: chains only read it.
    """
    from gesturecli.robot.chain import read_tree
    from gesturecli.robot.urdf import urdf_file

    with urdf_file(None) as path:
        return read_tree(path)


def _recorded_links(drive, present, robot: str) -> tuple[dict, dict]:
    """The ``links`` and ``ends`` of the segments recorded; a warning naming the links left undriven."""
    if present is None:
        return drive.links, drive.ends
    links = {seg: v for seg, v in drive.links.items() if seg in present}
    unused = {seg: v for seg, v in drive.links.items() if seg not in present}
    if not links:
        raise InputError(f"robot {robot}: none of the segments its links follow ({', '.join(drive.links)}) "
                         "is recorded")
    if unused:
        import warnings

        warnings.warn(f"robot {robot}: segment(s) {', '.join(unused)} not recorded: the joints moving "
                      f"{', '.join(k for v in unused.values() for k in v)} stay at zero", stacklevel=3)
    return links, {seg: v for seg, v in drive.ends.items() if seg in present}


def retarget_on_clock(streams: dict, grid: np.ndarray, offsets: dict, robot: Robot, neutral: dict, *,
                      heading=None) -> solve.Retargeted:
    """Robot joint angles of sensor streams on a clock, :data:`WINDOW` frames at a time.

    Each window: :func:`~gesturecli.ingest.joint_angles.slerp_at` each stream,
    :func:`~gesturecli.ingest.joint_angles.calibrate` with ``offsets``, into the heading frame
    (``H^T R``), then :func:`.solve.retarget`; the windows are unwrapped as one series. What the
    robot could not follow is summed a window at a time (its RMS, ``dropped_rms``), not kept
    per frame: memory holds the streams, the output and one window.

    Parameters
    ----------
    streams : dict of str to OrientationStream
        Segment -> its cleaned stream (the segments the robot's chains use).
    grid : ndarray, shape (T,)
    offsets : dict of str to Rotation
    robot : Robot
    neutral : dict of str to tuple
        The skeleton's ``[retarget.neutral]`` directions.
    heading : Rotation, optional

    Returns
    -------
    Retargeted
        Angles for the whole clock; ``dropped_rms`` per segment (``dropped`` and ``links`` empty:
        not kept).
    """
    from gesturecli.ingest import joint_angles as kin

    used = sorted({g.segment for g in robot.chains.groups})
    missing = [s for s in used if s not in streams]
    if missing:
        raise InputError(f"robot {robot.name}: no stream for segment(s) {', '.join(missing)} its links follow")
    axes = {k: np.asarray(v, dtype=float) for k, v in neutral.items()}
    names = robot.chains.joint_names
    out = np.empty((grid.shape[0], len(names)))
    squares = dict.fromkeys(used, 0.0)  # sum over frames of the angle not followed, squared (its RMS)
    gimbal: dict[str, int] = {}
    h_inv = heading.inv().as_matrix() if heading is not None else np.eye(3)
    noisy = not all(streams[s].info.get("reader") in MOCAP_READERS for s in used)
    for a in range(0, grid.shape[0], WINDOW):
        b = min(a + WINDOW, grid.shape[0])
        window = kin.calibrate({s: kin.slerp_at(streams[s], grid[a:b]) for s in used}, offsets)
        part = solve.retarget({s: h_inv @ r.as_matrix() for s, r in window.items()}, robot.chains, axes, noisy)
        for s in used:  # the samples done with (of spilled streams: their pages)
            spill.release_before(streams[s], grid[b - 1])
        for s in used:
            squares[s] += float(np.dot(part.dropped[s], part.dropped[s]))
        for seg, count in part.gimbal_frames.items():
            gimbal[seg] = gimbal.get(seg, 0) + count
        out[a:b] = part.angles if a == 0 else np.unwrap(np.vstack([out[a - 1:a], part.angles]), axis=0)[1:]
    n = max(grid.shape[0], 1)
    return solve.Retargeted(angles=out, joint_names=names, gimbal_frames=gimbal, noisy=noisy,
                            dropped_rms={s: float(np.sqrt(squares[s] / n)) for s in used})


#: Share of a take's frames past a joint's limit (by more than :data:`PAST_LIMIT_MARGIN_DEG`)
#: beyond which ingest warns.
PAST_LIMIT_SHARE = 0.5
PAST_LIMIT_MARGIN_DEG = 5.0


def warn_past_limits(angles: np.ndarray, names, limits: dict, past: dict) -> None:
    """Warn about each joint past the robot's limits by more than :data:`PAST_LIMIT_MARGIN_DEG` in
    most frames (:data:`PAST_LIMIT_SHARE`), saying when it turns through more than half a turn (the
    demonstrator turned round). The message gives no frame count (the summary and ``limit_frames``
    do), so that a take read whole and one decimated while read (``--steps``) warn alike.

    Parameters
    ----------
    angles : ndarray, shape (T, n)
        Radians.
    names : sequence of str, length n
    limits : dict of str to (float, float)
    past : dict
        :func:`~.solve.frames_past_limits` of ``angles``.
    """
    n = max(angles.shape[0], 1)
    margin = np.radians(PAST_LIMIT_MARGIN_DEG)
    for name in past:
        k = list(names).index(name)
        lo, hi = limits[name]
        q = solve.wrap_to_limits(angles[:, k:k + 1], np.array([lo]), np.array([hi]))[:, 0]
        count = int(np.sum((q < lo - margin) | (q > hi + margin)))
        if count <= PAST_LIMIT_SHARE * n:
            continue
        col, lo, hi = np.degrees(angles[:, k]), np.degrees(lo), np.degrees(hi)
        low, high = round(float(col.min())), round(float(col.max()))  # whole degrees, no "-0"
        span = float(col.max() - col.min())
        why = (f"; it turns through {span:.0f} deg, more than half a turn: the demonstrator turned round "
               "during the take, while the heading is taken once, from its first frames (keep a part facing "
               "one way with --start/--end)") if span > 180.0 else ""
        warnings.warn(f"{name} is past the robot's limits ({lo:.0f} .. {hi:.0f} deg) by more than "
                      f"{PAST_LIMIT_MARGIN_DEG:.0f} deg in most of the take "
                      f"(from {low} to {high} deg): the robot cannot take that posture; the angles are kept "
                      f"as the person moved{why}", stacklevel=4)


def report(result: solve.Retargeted, robot: Robot) -> tuple[dict, str]:
    """Metadata entries and a summary sentence: what was dropped (RMS), frames past the limits.

    Returns
    -------
    meta : dict
        ``retarget_robot``, ``retarget_dropped_rms_deg`` (segment -> degrees, JSON) and
        ``limit_frames`` (joint -> {"below", "above"} frames, JSON).
    summary : str
    """
    rms = {s: round(float(np.degrees(v)), 3) for s, v in solve.dropped_rotation(result).items()}
    bounds = robot.chains.limits()
    limits = solve.frames_past_limits(result.angles, result.joint_names, bounds)
    warn_past_limits(result.angles, result.joint_names, bounds, limits)
    meta = {"retarget_robot": f"{robot.name} ({robot.urdf})",
            "retarget_twist": ("motion sensors: the hinge's plane where it differs from the segment's twist "
                               "by more than the sensors' noise" if result.noisy else
                               "motion capture: the hinge's plane beyond a 10-degree bend (limb directions exact)"),
            "retarget_dropped_rms_deg": json.dumps(rms, sort_keys=True),
            "limit_frames": json.dumps(limits, sort_keys=True)}
    shown = [f"{s} {v:.1f}" for s, v in sorted(rms.items(), key=lambda kv: -kv[1]) if v >= 0.05]
    past = [f"{j} {c['below'] + c['above']}" for j, c in limits.items()]
    summary = (f"retargeted to {robot.name} (limb directions kept); orientation not followed (deg RMS): "
               f"{', '.join(shown) or 'none'}; frames past a limit (kept as the person moved): "
               f"{', '.join(past) or 'none'}")
    return meta, summary


def joint_angles(segments: dict, grid: np.ndarray, skeleton, offsets: dict, heading, axes: dict,
                 urdf=None) -> tuple:
    """Ingest's joint angles: retargeted to the robot's chain when the skeleton has a
    ``[retarget]`` table, else the skeleton's Cardan angles; and the retargeting's metadata and summary.

    Parameters
    ----------
    segments : dict of str to OrientationStream
    grid : ndarray, shape (T,)
    skeleton : Skeleton
    offsets : dict of str to Rotation
    heading : Rotation
    axes : dict
        Functional joint frames (the Cardan angles only).
    urdf : str or Path, optional
        ``--robot``.

    Returns
    -------
    angles : JointAngles
        Columns in the skeleton's robot-joint order first; gimbal lock named by anatomical joint.
    retargeted : (dict, str)
        :func:`report`, or ``({}, "")`` for the Cardan angles.
    """
    from gesturecli.ingest import joint_angles as kin

    robot = robot_chains(skeleton, urdf, present=set(segments))
    if robot is None:
        return kin.joint_angles_on_clock(segments, grid, skeleton, offsets, heading=heading, axes=axes), ({}, "")
    res = retarget_on_clock(segments, grid, offsets, robot, skeleton.retarget.neutral, heading=heading)
    order = [n for n in skeleton.robot_joints if n in res.joint_names]
    order += [n for n in res.joint_names if n not in order]
    columns = [res.joint_names.index(n) for n in order]
    joint_of = {j.distal: j.name for j in skeleton.joints}  # the gimbal lock named by the anatomical joint
    summary = report(res, robot)  # on the solver's columns, before they are put in order
    angles = kin.JointAngles(angles=_in_column_order(res.angles, columns), joint_names=tuple(order),
                             gimbal_frames={joint_of.get(s, s): n for s, n in res.gimbal_frames.items()})
    return angles, summary


def _in_column_order(angles: np.ndarray, columns: list[int], rows: int = 4096) -> np.ndarray:
    """``angles[:, columns]`` in place, a block of rows at a time (no second (T, n) array beside it)."""
    if columns != list(range(angles.shape[1])):
        for a in range(0, angles.shape[0], rows):
            angles[a:a + rows] = angles[a:a + rows][:, columns]
    return angles
