"""Orientation recordings -> joint angles (paper 3.1): constant streams refused, one clock, the
neutral pose (calibration), the heading, functional hinge axes, then retargeting
(:mod:`gesturecli.retarget`) or the skeleton's Cardan angles.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import replace

import numpy as np

from gesturecli.errors import DataError, InputError, SettingError
from gesturecli.ingest import chains, spill
from gesturecli.ingest import joint_angles as kin
from gesturecli.ingest.finish import check_clocks, coarsening, finish_demonstration, warn_gaps, warn_short_overlap
from gesturecli.ingest.inputs import input_formats, read_inputs
from gesturecli.ingest.mapping import segment_streams
from gesturecli.ingest.options import (
    CALIBRATION_MODES,
    CALIBRATION_SPREAD,
    CONSTANT_SPAN,
    CONSTANT_SPREAD,
    DEFAULT_CALIBRATION_FRAMES,
    REST_CALIBRATION,
    IngestOptions,
    IngestResult,
)
from gesturecli.ingest.skeleton import WORLD, HeadingRule, Skeleton


def ingest_orientations(segments: dict, formats, skel: Skeleton, opts: IngestOptions) -> IngestResult:
    """Orientation recordings (segment -> stream, :func:`~.mapping.segment_streams`) -> the demonstration.

    One clock for every stream, calibration, heading, functional axes, then the skeleton's joint
    angles or the robot's (retargeting), finished by :func:`~.finish.finish_demonstration`.
    """
    _check_constant(segments, opts.allow_constant)
    check_clocks(list(segments.values()))
    grid, gaps = kin.clock_and_gaps(list(segments.values()), max_gap=opts.max_gap)
    warn_short_overlap(list(segments.values()), grid)
    _lighten(segments)
    rate = 1.0 / float(grid[1] - grid[0])
    n = grid.shape[0]
    neutral, calibration = _neutral_pose(segments, grid, skel, opts)
    heading = find_heading(segments, grid, skel, neutral, skel.heading)
    from scipy.spatial.transform import Rotation

    at_heading = heading.rotation if calibration != REST_CALIBRATION else Rotation.identity()
    offsets = (kin.mounting_offsets(neutral, at_heading) if neutral is not None
               else file_frames(segments, skel))
    axes, functional = _functional_axes(segments, grid, skel, offsets)
    every = coarsening(segments.values(), n)
    if every > 1:  # decimated streams: angles on a clock as coarse as them
        grid, rate, n = grid[::every], rate / every, -(-n // every)
    from gesturecli.retarget import stage

    for s in segments.values():  # the pages the calibration and the heading read (spilled streams)
        spill.release(s.quat)
    angles, retargeted = stage.joint_angles(segments, grid, skel, offsets, heading.rotation, axes, opts.robot)
    _warn_angles(angles, skel, n)
    warn_gaps(gaps)
    sources = sorted({s.source for s in segments.values()})
    readers = sorted({s.info.get("reader", "") for s in segments.values()})
    meta = {
        "reader": ",".join(readers),
        "skeleton": f"{skel.name} ({skel.source})",
        "calibration": calibration,
        "calibration_heading": str(skel.heading),
        "heading_method": heading.method,
        "heading_deg": heading.degrees,
        "heading": heading.detail,
        "functional_axes": json.dumps(functional, sort_keys=True),
        "sensors": json.dumps({seg: s.label for seg, s in segments.items()}, sort_keys=True),
        "time_source": "; ".join(sorted({str(s.info.get("time_source", "")) for s in segments.values()})),
        "gimbal_lock_frames": json.dumps(angles.gimbal_frames, sort_keys=True),
        "gaps_bridged": len(gaps),
        "longest_gap_s": max((g.duration for g in gaps), default=0.0),
        **retargeted[0],
    }
    recorded = np.ones(len(angles.joint_names), dtype=bool)
    segments.clear()  # the streams' memory is freed before the demonstration is made
    result = finish_demonstration(grid, angles.angles, angles.joint_names, recorded, "sensors", sources,
                     meta, opts, rate, gaps, angles.gimbal_frames, calibration, len(formats),
                     heading=heading.describe())
    return replace(result, retarget=retargeted[1])


def _warn_angles(angles, skel: Skeleton, n: int) -> None:
    """Warn about hinges that flex the wrong way and Cardan angles near gimbal lock (``n`` frames)."""
    chains.warn_wrong_way(angles.angles, angles.joint_names, skel)
    for joint, count in angles.gimbal_frames.items():
        warnings.warn(f"joint {joint}: middle Cardan angle within "
                      f"{np.degrees(kin.GIMBAL_MARGIN):.0f} deg of +-90 deg (gimbal lock) in {count} of "
                      f"{n} frames; its angles there are unreliable", stacklevel=3)


def file_frames(segments: dict, skel: Skeleton) -> dict:
    """Offsets with the file's own segment frames: the skeleton's ``frame_deg`` rotations, else identity."""
    from scipy.spatial.transform import Rotation

    return {seg: Rotation.from_euler("XYZ", skel.frames[seg], degrees=True) if seg in skel.frames
            else Rotation.identity() for seg in segments}


#: Angle (deg) between a limb's bone and its segment frame's -z beyond which the frames do not fit.
MISFIT_DEG = 45.0


def misfit_frames(segments: dict, frames: dict) -> dict:
    """Limb segments whose bone is not along -z of the segment frame turned by ``frame_deg``.

    In the neutral pose every limb hangs along -z of its segment frame (docs/skeleton.md), so
    with the file's own frames (``--calibration file``) the bone ``b`` a stream's ``info["bone"]``
    gives (the limb's direction in the file's segment frame, :func:`~.mvnx.limb_bones`) must be
    ``F^T b = -z``, ``F`` the skeleton's ``frame_deg`` rotation (:func:`file_frames`).

    Parameters
    ----------
    segments : dict of str to OrientationStream
    frames : dict of str to tuple of float
        Segment -> ``frame_deg`` (intrinsic x y z, degrees); missing means none.

    Returns
    -------
    dict of str to float
        Segment -> the angle (degrees) between ``F^T b`` and -z, for those beyond :data:`MISFIT_DEG`.
    """
    from scipy.spatial.transform import Rotation

    out = {}
    for seg, s in segments.items():
        bone = s.info.get("bone")
        if bone is None:
            continue
        turn = Rotation.from_euler("XYZ", frames[seg], degrees=True) if seg in frames else Rotation.identity()
        down = -turn.inv().apply(np.asarray(bone, dtype=float))[2]
        angle = float(np.degrees(np.arccos(np.clip(down, -1.0, 1.0))))
        if angle > MISFIT_DEG:
            out[seg] = angle
    return out


def warn_misfit_frames(segments: dict, skel: Skeleton) -> None:
    """Warn when the file's own segment frames do not fit the skeleton's (:func:`misfit_frames`),
    naming a shipped skeleton whose frames fit them."""
    from gesturecli.ingest.skeleton import load_skeleton

    bad = misfit_frames(segments, skel.frames)
    if not bad:
        return
    fits = [name for name in ("mvn", "default") if name != skel.name
            and not misfit_frames(segments, load_skeleton(name).frames)]
    hint = f"use --skeleton {fits[0]}" if fits else "re-zero with --calibration first-frames or a recording"
    first = segments[next(iter(bad))].source
    listed = ", ".join(f"{seg} {angle:.0f} deg" for seg, angle in bad.items())
    warnings.warn(f"{first}: the file's segment frames do not fit skeleton {skel.name}: the limbs' bones "
                  f"(from the segment positions) lie far from the skeleton's long axis (-z, arms hanging) "
                  f"in {listed}; those joint angles would be wrong: {hint}", stacklevel=3)


def calibration_mode(segments: dict, opts: IngestOptions) -> str:
    """``file``, ``first-frames``, ``tpose``, ``npose`` or ``rest``.

    ``auto`` is ``file`` for MVNX (MVN's calibrated segment frames; the ``npose`` or ``tpose``
    frame for ISB segment frames, :func:`_isb_calibration`), ``rest``
    for streams that carry their neutral pose (BVH: the hierarchy's rest pose
    with the arms lowered) and ``first-frames`` otherwise, unless
    ``--calibration-frames`` is given.
    """
    mode = opts.calibration_mode
    if mode not in CALIBRATION_MODES:
        raise InputError(f"--calibration must be a recording or one of {', '.join(CALIBRATION_MODES)}, "
                         f"got {mode!r}")
    if mode == "auto":
        mvnx = all(s.info.get("reader") == "mvnx" for s in segments.values())
        rest = all("neutral" in s.info for s in segments.values())  # BVH: the hierarchy's rest pose
        if opts.calibration_frames is not None:
            mode = "first-frames"
        else:
            mode = "file" if mvnx else "rest" if rest else "first-frames"
        if mode == "file":
            mode = _isb_calibration(segments)
    if mode == "first-frames" and opts.calibration_frames == 0:
        mode = "file"
    return mode


def _isb_calibration(segments: dict) -> str:
    """``file``, or the MVNX calibration frame (``npose``, else ``tpose``) to calibrate on when the
    file's segment frames are ISB's anatomical frames (:func:`_isb_frames`, MVNX version 3).

    Their zero is the anatomical position, palms forward, 90 degrees of forearm rotation from the
    neutral pose (palms toward the thighs): in the file's calibration frames the forearm is turned
    90 degrees about its bone from the upper arm. The calibration frame with the limbs lowered
    (:func:`_pose_frame`) is the neutral pose.
    """
    if not _isb_frames(segments):
        return "file"
    return next(iter(_calibration_frames(segments)), "file")


def _isb_frames(segments: dict) -> bool:
    """Whether the file's segment frames are ISB's anatomical frames: both upper arms' bones along
    their segment's -z (:func:`~.mvnx.arms_hang`)."""
    from gesturecli.ingest.mvnx import arms_hang

    return arms_hang({s.name: s.info["bone"] for s in segments.values() if s.info.get("bone") is not None})


def _calibration_frames(segments: dict) -> list[str]:
    """The MVNX calibration frames every segment has, ``npose`` first."""
    return [kind for kind in ("npose", "tpose")
            if all(kind in (s.info.get("poses") or {}) for s in segments.values())]


def warn_isb_frames(segments: dict) -> None:
    """Warn when ISB's anatomical segment frames (:func:`_isb_frames`) are taken as they are
    (``--calibration file``, or no calibration frame in the file): their zero has the palms
    forward, so each forearm's rotation and wrist read about 90 degrees off the neutral pose's
    (palms toward the thighs)."""
    if not _isb_frames(segments):
        return
    have = _calibration_frames(segments)
    hint = (f"--calibration {have[0]} (the default)" if have else
            "--calibration first-frames if the take starts in the neutral pose, or a recording of it")
    first = next(iter(segments.values())).source
    warnings.warn(f"{first}: the file's segment frames are ISB's anatomical frames (MVNX 3: zero with the palms "
                  "forward); taken as they are, the forearm rotations and wrists read about 90 deg off the "
                  f"neutral pose (palms toward the thighs): use {hint}", stacklevel=3)


def _neutral_pose(segments: dict, grid: np.ndarray, skel: Skeleton,
                  opts: IngestOptions) -> tuple[dict | None, str]:
    """The neutral orientation of each sensor (None: no re-zeroing) and how it was found."""
    from scipy.spatial.transform import Rotation

    if opts.calibration_frames is not None and opts.calibration_frames < 0:
        raise SettingError("calibration_frames", opts.calibration_frames, "must be 0 (no re-zeroing) or more")
    if opts.calibration:
        cal_formats = input_formats(opts.calibration, opts.fmt)
        cal_streams = read_inputs(cal_formats, rate=opts.rate, skeleton=skel, clock=opts.clock, jobs=opts.jobs)
        cal = kin.align_streams(segment_streams(cal_streams, skel), max_gap=opts.max_gap)
        frames, pose = cal.time.shape[0], cal.orientations
        what = "file " + ", ".join(str(p) for p, _ in cal_formats)
    else:
        mode = calibration_mode(segments, opts)
        if mode == "file":
            warn_misfit_frames(segments, skel)
            warn_isb_frames(segments)
            return None, "the recording's own frames (no re-zeroing)"
        if mode in ("tpose", "npose"):
            return _pose_frame(segments, mode), f"the file's {mode} frame"
        if mode == "rest":
            pose = {seg: Rotation.from_quat([s.info["neutral"]]) for seg, s in segments.items()}
            return kin.neutral_orientations(pose, 1), REST_CALIBRATION
        rate = 1.0 / float(grid[1] - grid[0])
        wanted = DEFAULT_CALIBRATION_FRAMES if opts.calibration_frames is None else opts.calibration_frames
        frames = min(wanted, grid.shape[0])
        pose = {seg: kin.slerp_at(s, grid[:frames]) for seg, s in segments.items()}
        what = f"first {frames} frames ({frames / rate:.3g} s)"
    _check_still(pose, frames, what)
    return kin.neutral_orientations(pose, frames), what


def _pose_frame(segments: dict, kind: str) -> dict:
    """Each segment's orientation in the MVNX calibration frame ``kind``, its limbs lowered.

    A calibration frame is a pose of MVN's body model (``tpose``: the arms out), not the neutral
    pose (arms hanging). So, as a BVH file's rest pose (:func:`~.bvh.neutral_pose`), each limb
    segment whose bone is known (``info["bone"]``, from the segment positions,
    :func:`~.mvnx.limb_bones`) is turned by the shortest rotation ``L`` that points its bone
    straight down, ``N = L P`` (``P`` its orientation in the frame); a hand turns with its forearm.
    """
    from scipy.spatial.transform import Rotation

    out, lowering = {}, {}
    for seg, s in segments.items():
        poses = s.info.get("poses") or {}
        if kind not in poses:
            have = ", ".join(sorted(poses)) or "none"
            raise DataError(f"{s.label} has no '{kind}' frame for --calibration {kind} (calibration frames "
                            f"in the file: {have})")
        out[seg] = Rotation.from_quat(poses[kind])
        if s.info.get("bone") is not None:
            bone = out[seg].apply(np.asarray(s.info["bone"], dtype=float))
            lowering[s.name], _ = Rotation.align_vectors([[0.0, 0.0, -1.0]], [bone])
    for seg, s in segments.items():
        turn = lowering.get(s.name, lowering.get(s.name.replace("Hand", "ForeArm")))
        if turn is not None:
            out[seg] = turn * out[seg]
    return out


def find_heading(segments: dict, grid: np.ndarray, skel: Skeleton, neutral: dict | None,
                 rule: HeadingRule) -> kin.Heading:
    """The heading frame by the rule ``auto``, ``hinge``, ``world`` or ``<segment>:<axis>``.

    ``auto``: from the hinge joints (:func:`~.joint_angles.heading_from_hinges`)
    when they bend enough and like hinges, else the skeleton's ``forward``
    rule. MVN segment frames, and any file's own segment frames (``neutral``
    None, where the hinges cannot give it), are anatomical: ``auto`` takes the
    forward rule, else the x axis of the segment turned by the heading
    frame's joint (the torso).

    Raises
    ------
    DataError
        When no rule applies: the message says what to add to the skeleton.
    """
    from scipy.spatial.transform import Rotation

    if rule.method == WORLD:
        return kin.Heading(Rotation.identity(), "world", "the demonstrator faced the world's x axis")
    if rule.method == "axis":
        return _forward(segments, grid, neutral, rule, "the skeleton's or --heading rule")
    roots = [j.distal for j in skel.joints if j.proximal == WORLD and j.distal in segments]
    mvn = all(s.info.get("reader") == "mvnx" for s in segments.values())
    if neutral is None and rule.method == "hinge":
        raise DataError("--heading hinge needs re-zeroed sensors (--calibration first-frames or a "
                        "recording); with the file's own segment frames use auto, world or "
                        "<segment>:<axis>")
    if rule.method == "auto" and skel.forward and (mvn or neutral is None):
        return _forward(segments, grid, neutral, skel.forward, "the skeleton's forward rule")
    if rule.method == "auto" and roots and (mvn or neutral is None):
        return _forward(segments, grid, neutral, HeadingRule("axis", roots[0], "x"),
                        "MVN segment frames, x forward" if mvn else "the file's segment frames, x forward")
    if neutral is None:
        return kin.Heading(Rotation.identity(), "world", "no joint uses the heading frame")
    relatives = _hinge_rotations(segments, grid, skel, neutral)
    found, why = kin.heading_from_hinges(relatives, skel)
    turned = chains.align_references(segments, neutral, relatives, skel, found)  # chains on different references
    if turned:
        found, why = kin.heading_from_hinges(_hinge_rotations(segments, grid, skel, neutral), skel)
    if found is not None:
        return replace(found, detail=found.detail + turned)
    if rule.method == "auto" and skel.forward:
        return _forward(segments, grid, neutral, skel.forward, f"the skeleton's forward rule ({why})")
    raise DataError(
        f"cannot tell which way the demonstrator faced: skeleton {skel.name}: {why}; mark the elbows or "
        "knees with hinge = \"y\" in the skeleton's [[joints]] and record them bending, or add "
        "[calibration] forward = \"<segment>:<axis>\" (a sensor axis pointing forward), or pass "
        "--heading world if the demonstrator faced the world's x axis"
    )


def _forward(segments: dict, grid: np.ndarray, neutral: dict | None, rule: HeadingRule,
             why: str) -> kin.Heading:
    """The heading by a ``<segment>:<axis>`` rule, from the neutral pose or the first frames.

    Streams that carry their own neutral pose (BVH: the rest pose with the arms turned down, the
    same whichever way the person faced) take the rule on their first frames, turned by it.
    """
    from scipy.spatial.transform import Rotation

    pose = neutral
    rest = all("neutral" in s.info for s in segments.values())
    if pose is None or rule.segment not in pose or rest:
        frames = grid[:min(DEFAULT_CALIBRATION_FRAMES, grid.shape[0])]
        pose = {seg: (kin.slerp_at(s, frames) * (Rotation.from_quat(s.info["neutral"]).inv() if rest
                                                  else Rotation.identity())).mean()
                for seg, s in segments.items()}
    return kin.Heading(kin.heading_from_neutral(pose, rule), "forward", f"{rule}, {why}")


def _segment_window(segments: dict, grid: np.ndarray, wanted: set, offsets: dict) -> dict:
    """Calibrated orientations of the ``wanted`` segments on frames spread over the clock."""
    times = grid[kin.spread_frames(grid.shape[0])]
    picked = {}
    for seg in wanted:
        picked[seg] = kin.slerp_at(segments[seg], times)
        spill.release(segments[seg].quat)  # the pages the spread frames read (a spilled stream's)
    return kin.calibrate(picked, {seg: offsets[seg] for seg in wanted})


def _hinge_rotations(segments: dict, grid: np.ndarray, skel: Skeleton, neutral: dict) -> dict:
    """``R12`` of the skeleton's hinges with a heading of 0, on frames spread over the recording."""
    from scipy.spatial.transform import Rotation

    hinges = [j for j in skel.hinges if j.proximal in segments and j.distal in segments]
    if not hinges:
        return {}
    wanted = {s for j in hinges for s in (j.proximal, j.distal)}
    offsets = kin.mounting_offsets({s: neutral[s] for s in wanted}, Rotation.identity())
    window = _segment_window(segments, grid, wanted, offsets)
    return {j.name: kin.relative_rotation(window[j.proximal], window[j.distal]) for j in hinges}


def _functional_axes(segments: dict, grid: np.ndarray, skel: Skeleton, offsets: dict) -> tuple[dict, dict]:
    """Functional frames of the skeleton's ``functional`` hinges, and what was found (for the metadata)."""
    joints = [j for j in skel.hinges if j.functional]
    if not joints:
        return {}, {}
    wanted = {s for j in joints for s in (j.proximal, j.distal)}
    window = _segment_window(segments, grid, wanted, offsets)
    axes, found = {}, {}
    for j in joints:
        rel = kin.relative_rotation(window[j.proximal], window[j.distal])
        fa = kin.functional_hinge_axes(rel, j.hinge)
        c1, c2 = kin.functional_frames(fa, j.hinge)
        flexion = kin.cardan_angles(c1.inv() * rel * c2, j.sequence)[:, j.angle_index(j.hinge)]
        lo, hi = np.percentile(flexion, [5, 95])
        if hi - lo < kin.HINGE_MIN_RANGE:
            warnings.warn(f"joint {j.name}: bends only {np.degrees(hi - lo):.0f} deg, too little to identify "
                          "its flexion axis; the segments' axes are used", stacklevel=3)
            continue
        axes[j.name] = (c1, c2)
        found[j.name] = {"tilt_deg": round(fa.tilt_deg, 2), "spread": round(fa.spread, 4),
                         "proximal": [round(float(v), 4) for v in fa.proximal],
                         "distal": [round(float(v), 4) for v in fa.distal]}
    return axes, found


def _lighten(segments: dict) -> None:
    """Let go of what the joint angles do not need, in place: the streams' places (only the gaps
    name them), and one time array for streams whose clocks are the same bits (MT Manager or DOT
    files of one station), so memory holds the quaternions, one clock and the output."""
    clocks: list[np.ndarray] = []
    for seg, s in segments.items():
        t = s.time
        same = next((c for c in clocks if c.shape == t.shape and c.dtype == t.dtype
                     and np.array_equal(c.view(np.int64), t.view(np.int64))), None)
        if same is None and t.dtype == np.float64 and t.flags.c_contiguous:
            clocks.append(t)
        segments[seg] = replace(s, time=t if same is None else same, place=None)


#: Samples of a stream turned at a time by the check for constant orientations.
CONSTANT_BLOCK = 4096


def _stream_spread(s) -> float:
    """The largest angle (rad) between a stream's first orientation and the others, a block at a time."""
    from scipy.spatial.transform import Rotation

    first, spread = None, 0.0
    for a in range(0, len(s), CONSTANT_BLOCK):
        rot = Rotation.from_quat(s.quat[a:a + CONSTANT_BLOCK])
        first = rot[0].inv() if first is None else first
        spread = max(spread, float(np.max(kin.compose(first, rot).magnitude())))
    return spread


def _check_constant(segments: dict, allow: bool) -> None:
    """Refuse (or, with ``allow``, warn about) orientation streams that never change."""
    for seg, s in segments.items():
        if len(s) < 2 or float(s.time[-1] - s.time[0]) < CONSTANT_SPAN:
            continue
        spread = _stream_spread(s)
        spill.release(s.quat)  # the pages read through (a spilled stream's)
        if spread < CONSTANT_SPREAD:
            msg = (f"{s.label}, segment '{seg}', {len(s)} samples: orientation is constant over the "
                   "whole recording; is this the raw topic?")
            if not allow:
                raise DataError(msg + " (--allow-constant to ingest it anyway)")
            warnings.warn(msg, stacklevel=3)


def _check_still(orientations, frames: int, what: str) -> None:
    """Warn when the calibration frames are not a still pose."""
    for key, rot in orientations.items():
        part = rot[:frames]
        spread = float(np.max((part.mean().inv() * part).magnitude())) if len(part) > 1 else 0.0
        if spread > CALIBRATION_SPREAD:
            warnings.warn(f"calibration ({what}): sensor on '{key}' turns by {np.degrees(spread):.1f} deg "
                          "during the neutral pose; the demonstration should start still, arms hanging",
                          stacklevel=3)
