"""Ingest: recordings -> :class:`~gesturecli.demonstration.Demonstration` (paper 3.1).

:func:`ingest` chains the steps, each a function of its own module:

1. :func:`detect_format` and the readers turn each input into orientation
   streams (MT Manager, MVNX, ROS ``sensor_msgs/Imu`` and poses, Xsens DOT,
   APDM, BVH, orientation CSV) or joint streams (ROS
   ``sensor_msgs/JointState``, joint CSV, named by :mod:`.jointnames`);
2. :func:`map_streams` assigns orientation streams to the skeleton's
   segments; the streams are cleaned and aligned on one clock
   (:func:`~.kinematics.align_streams`);
3. calibration on the neutral pose (first frames, or a calibration
   recording) cancels the sensors' mounting offsets;
4. joint angles (``R12 = R01^T R02``, Cardan split, unwrap), gimbal-lock
   warning;
5. optional trimming of still frames, resampling to ``steps`` points.

Kinesthetic logs skip 2-4: the encoders' angles are renamed, aligned, and
the joints not in the log are marked unrecorded. Warnings go through
:mod:`warnings` (the CLI prints them as ``warning: ...``).
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from gesturecli.demonstration import Demonstration, resample
from gesturecli.errors import DataError, InputError
from gesturecli.ingest import kinematics as kin
from gesturecli.ingest.skeleton import Skeleton, load_skeleton, match_segment
from gesturecli.ingest.streams import (
    JointStream,
    NativeRate,
    NoOrientationError,
    OrientationStream,
    clean_joint_stream,
    clean_orientation_stream,
)
from gesturecli.joints import ROBOT_JOINTS

FORMATS = ("auto", "xsens", "mvnx", "rosbag", "csv", "joint-csv", "bvh", "xsensdot", "apdm")
ORIENTATION_FORMATS = ("xsens", "mvnx", "csv", "rosbag", "bvh", "xsensdot", "apdm")
DEFAULT_CALIBRATION_FRAMES = 10
#: Rotation (rad) within the calibration frames above which they are not a still pose.
CALIBRATION_SPREAD = float(np.deg2rad(5.0))

Progress = Callable[[int, int], None]


@dataclass
class IngestOptions:
    """Settings of :func:`ingest` (the ``gesturecli ingest`` options).

    Attributes
    ----------
    skeleton : str or Path or Skeleton or None
        Shipped name, TOML path or loaded skeleton (default ``"default"``).
    fmt : str
        One of :data:`FORMATS`; ``"auto"`` detects each input's format.
    gesture : str
    modality : str or None
        ``"sensors"``, ``"kinesthetic"`` or ``"other"``; default inferred.
    steps : int
        Resample to this many points; 0 keeps the aligned native rate.
    calibration : list of Path or None
        Recording(s) of the neutral pose; default the first frames.
    calibration_frames : int
    trim_still : bool
    still_threshold : float
        Radians, see :func:`~.kinematics.still_bounds`.
    max_gap : float
        Seconds, longest gap bridged.
    rate : float or None
        MT Manager update rate when the files do not say (Hz).
    mapping : dict of str to str
        Extra stream -> segment entries (``--map``), before the skeleton's.
    progress : callable or None
        ``progress(done, total)`` for long inputs.
    capacity : int or None
        Most samples kept per bag Imu stream when ``steps`` > 0 (bounded
        decimation, :class:`~.streams.DecimatingAccumulator`); default
        :func:`stream_capacity`. Ignored with ``steps=0``: the native-rate
        output is as long as the recording, and so is its memory.
    rename : JointRename or None
        ``--rename`` / ``--joint-map`` renaming of logged joints
        (:func:`~.jointnames.joint_rename`).
    topics : list of str or None
        Bag topics to read (``--topic``); default every topic of a readable type.
    sensor_map : str or Path or None
        ``--sensor-map``: OpenSense XML or TOML ``[sensors]`` file
        (:mod:`.opensense`), entries put before the skeleton's ``[sensors]``.
    """

    skeleton: object = None
    fmt: str = "auto"
    gesture: str = ""
    modality: str | None = None
    steps: int = 100
    calibration: list | None = None
    calibration_frames: int = DEFAULT_CALIBRATION_FRAMES
    trim_still: bool = False
    still_threshold: float = kin.STILL_THRESHOLD
    max_gap: float = kin.DEFAULT_MAX_GAP
    rate: float | None = None
    mapping: dict = field(default_factory=dict)
    progress: Progress | None = None
    capacity: int | None = None
    rename: object = None
    topics: list | None = None
    sensor_map: object = None


def stream_capacity(steps: int) -> int | None:
    """Samples kept per bag Imu stream for an output of ``steps`` points (None: all, ``steps=0``).

    ``max(20000, 100 * steps)``: 20000 samples of a 100 Hz stream are 200 s
    kept whole; an hour is kept at 2.8 Hz or more (C/2 samples), far finer than 100 points.
    """
    return max(20000, 100 * steps) if steps > 0 else None


# ----------------------------------------------------------------------------- inputs


def detect_format(path: Path) -> str:
    """The reader for a file or folder, from its content then its extension.

    Returns
    -------
    str
        ``"rosbag"``, ``"mvnx"``, ``"xsens"``, ``"csv"`` (orientation columns)
        or ``"joint-csv"``.

    Raises
    ------
    InputError
        Missing path, or a file none of the readers recognises.
    """
    from gesturecli.ingest import bvh, csvfmt, mvnx, rosbag, xsens

    if not path.exists():
        raise InputError(f"{path} does not exist")
    if rosbag.is_rosbag(path):
        return "rosbag"
    if path.is_dir():
        raise InputError(f"{path} is a folder but not a ROS 2 bag (no metadata.yaml)")
    try:
        with open(path, "rb") as fh:
            head = fh.read(8192)
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc.strerror or exc}") from None
    if path.suffix.lower() == ".mvnx" or mvnx.looks_like_mvnx(head):
        return "mvnx"
    if path.suffix.lower() == ".bvh" or bvh.looks_like_bvh(head):
        return "bvh"
    if b"\x00" in head:
        raise InputError(f"{path}: binary file of unknown format (not a ROS bag, MVNX or text export)")
    text = head.decode("utf-8", errors="replace")
    from gesturecli.ingest import apdm, xsensdot

    if xsensdot.looks_like_xsensdot(text):
        return "xsensdot"
    if apdm.looks_like_apdm(text):
        return "apdm"
    if xsens.looks_like_mtmanager(text):
        return "xsens"
    header = csvfmt.peek_header(path)
    if header is not None:
        return "csv" if csvfmt.orientation_groups(header) else "joint-csv"
    if path.suffix.lower() in (".csv", ".tsv"):
        raise InputError(f"{path}: no header line starting with a time column "
                         f"({', '.join(sorted(csvfmt.TIME_UNITS))})")
    raise InputError(f"{path}: unknown format (expected an MT Manager, Xsens DOT or APDM export, .mvnx, .bvh, "
                     "ROS bag or CSV); "
                     "use --format")


def expand_inputs(inputs: Sequence[str | Path]) -> list[tuple[Path, bool]]:
    """Input paths with folders expanded; a ROS 2 bag folder stays one input.

    Returns
    -------
    list of (Path, bool)
        Each path, and whether it came from expanding a folder (such files
        are skipped when no reader recognises them).
    """
    from gesturecli.ingest import rosbag

    out: list[tuple[Path, bool]] = []
    for raw in inputs:
        p = Path(raw)
        if not p.exists():
            raise InputError(f"input {p} does not exist")
        if p.is_dir() and not rosbag.is_rosbag(p):
            files = sorted(f for f in p.iterdir() if not f.name.startswith("."))
            if not files:
                raise InputError(f"input folder {p} is empty")
            out.extend((f, True) for f in files)
        else:
            out.append((p, False))
    return out


def _formats(inputs: Sequence[str | Path], fmt: str) -> list[tuple[Path, str]]:
    if fmt not in FORMATS:
        raise InputError(f"--format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    resolved = []
    skipped = []
    for path, from_folder in expand_inputs(inputs):
        if fmt != "auto":
            resolved.append((path, fmt))
            continue
        try:
            resolved.append((path, detect_format(path)))
        except InputError:
            if not from_folder:
                raise
            skipped.append(path.name)
    if skipped:
        warnings.warn(f"skipped {len(skipped)} file(s) of unknown format: {', '.join(skipped[:5])}"
                      + (" ..." if len(skipped) > 5 else ""), stacklevel=3)
    if not resolved:
        raise InputError("no input file of a known format")
    return resolved


def read_inputs(formats: list[tuple[Path, str]], *, modality: str | None = None, rate: float | None = None,
                skeleton: Skeleton | None = None, progress: Progress | None = None,
                capacity: int | None = None, topics: list[str] | None = None) -> list:
    """Read every input with the reader of its format.

    capacity : int, optional
        Bounded bag Imu streams (see :func:`~.rosbag.read_imu_streams`).
    topics : list of str, optional
        Bag topics to read (``--topic``).

    Returns
    -------
    list of OrientationStream or list of JointStream
        Orientation streams (MT Manager, MVNX, orientation CSV, Imu topics) or
        joint streams (joint CSV, JointState topics; Imu-less bags, or any bag
        with ``modality="kinesthetic"``); same-named streams from consecutive
        files are joined.

    Raises
    ------
    InputError
        When the inputs mix orientations and joint angles, or a reader fails.
    """
    from gesturecli.ingest import csvfmt, mvnx, rosbag, xsens

    streams: list = []
    for path, fmt in formats:
        if fmt == "xsens":
            streams.append(xsens.read_mtmanager(path, rate=rate))
        elif fmt == "mvnx":
            select = None
            if skeleton is not None:
                def select(label, _s=skeleton):
                    return match_segment(_s, [label]) is not None
            streams.extend(mvnx.read_mvnx(path, select=select))
        elif fmt == "rosbag":
            kind = {"kinesthetic": "joints", "sensors": "imu"}.get(modality or "")
            streams.extend(rosbag.read_bag(path, kind=kind, topics=topics, progress=progress,
                                           capacity=capacity))
        elif fmt == "csv":
            streams.extend(csvfmt.read_orientation_csv(path))
        elif fmt == "joint-csv":
            streams.extend(csvfmt.read_joint_csv(path))
        elif fmt == "bvh":
            from gesturecli.ingest import bvh

            streams.extend(bvh.read_bvh(path))
        elif fmt == "xsensdot":
            from gesturecli.ingest import xsensdot

            streams.append(xsensdot.read_xsensdot(path))
        elif fmt == "apdm":
            from gesturecli.ingest import apdm

            streams.extend(apdm.read_apdm(path))
        else:
            raise InputError(f"{path}: unknown format {fmt}")
    if len({type(s) for s in streams}) > 1:
        raise InputError("inputs mix orientation recordings and joint-angle logs; ingest them separately")
    if any(fmt == "xsensdot" for _, fmt in formats):
        from gesturecli.ingest.xsensdot import synchronise

        streams = synchronise(streams)
    return _join_split_recordings(_common_time_origin(streams))


def _common_time_origin(streams: list) -> list:
    """Put streams whose times count from different origins (one per bag) on the earliest origin."""
    origins = {s.time_origin_ns for s in streams} - {None}
    if len(origins) < 2:
        return streams
    ref = min(origins)
    return [s if s.time_origin_ns in (None, ref) else _shift_origin(s, ref) for s in streams]


def _shift_origin(stream, ref: int):
    """The stream with its times counted from ``ref`` (ns), and its native gaps if decimated."""
    shift = (stream.time_origin_ns - ref) / 1e9
    info, native = stream.info, getattr(stream, "info", {}).get("native")
    if native is not None:
        info = {**info, "native": replace(native, gap_time=native.gap_time + shift)}
    return replace(stream, time=stream.time + shift, time_origin_ns=ref, info=info)


def _join_split_recordings(streams: list) -> list:
    """Concatenate streams of the same name read from consecutive files (split bags, exports)."""
    by_name: dict[str, list] = {}
    for s in streams:
        by_name.setdefault(s.name, []).append(s)
    out = []
    for name, group in by_name.items():
        if len(group) == 1 or len({s.source for s in group}) < len(group):
            out.extend(group)
            continue
        group.sort(key=lambda s: float(np.nanmin(s.time)) if len(s) else 0.0)
        for a, b in zip(group, group[1:]):
            if np.nanmax(a.time) >= np.nanmin(b.time):
                raise InputError(f"stream {name} is in both {a.source} and {b.source} with "
                                 "overlapping times; give only one of them")
        first = group[0]
        if any(s.info.get("native") is not None for s in group):
            first = replace(first, info={**first.info, "native": _join_native(group)})
        out.append(replace(
            first, time=np.concatenate([s.time for s in group]),
            quat=np.concatenate([s.quat for s in group]),
            place=None if any(s.place is None for s in group) else np.concatenate([s.place for s in group]),
            source=", ".join(s.source for s in group)))
    return out


def _join_native(group: list) -> NativeRate:
    """The :class:`NativeRate` of consecutive streams joined, some of them decimated.

    The step is the smallest of the parts'; gaps are the parts' own and the
    joins longer than :data:`~.kinematics.GAP_FACTOR` steps; dropped samples
    are summed (first place of the first part with some) and the first time
    going backwards is kept.
    """
    parts = []
    for s in group:
        native = s.info.get("native")
        if native is None:
            t = np.asarray(s.time, dtype=float)
            dt = np.diff(t)
            native = NativeRate(step=kin.nominal_step(t), gap_time=t[:-1], gap_duration=dt,
                                gap_place=np.arange(1, t.size), samples=t.size)
        parts.append(native)
    step = min(p.step for p in parts)
    gap_time = [p.gap_time for p in parts]
    gap_duration = [p.gap_duration for p in parts]
    gap_place = [p.gap_place for p in parts]
    for a, b in zip(group, group[1:]):
        gap_time.append(np.array([float(a.time[-1])]))
        gap_duration.append(np.array([float(b.time[0] - a.time[-1])]))
        gap_place.append(np.array([len(a)]))
    gap_time, gap_duration, gap_place = (np.concatenate(x) for x in (gap_time, gap_duration, gap_place))
    order = np.argsort(gap_time, kind="stable")
    big = order[gap_duration[order] > kin.GAP_FACTOR * step]
    invalid = next((p.invalid for p in parts if p.invalid[0]), parts[0].invalid)
    repeated = next((p.repeated for p in parts if p.repeated[0]), parts[0].repeated)
    return NativeRate(step=step, gap_time=gap_time[big], gap_duration=gap_duration[big],
                      gap_place=gap_place[big],
                      invalid=(sum(p.invalid[0] for p in parts), *invalid[1:]),
                      repeated=(sum(p.repeated[0] for p in parts), repeated[1]),
                      backwards=next((p.backwards for p in parts if p.backwards is not None), None),
                      samples=sum(p.samples for p in parts))


# ----------------------------------------------------------------------------- mapping


def with_mapping(skeleton: Skeleton, mapping: dict[str, str] | None) -> Skeleton:
    """The skeleton with ``--map`` entries put before its ``[sensors]`` table.

    Raises
    ------
    InputError
        When an entry names a segment the skeleton does not declare.
    """
    if not mapping:
        return skeleton
    for k, v in mapping.items():
        if v not in skeleton.segments:
            raise InputError(f"--map {k}={v}: '{v}' is not a segment of skeleton {skeleton.name} "
                             f"({', '.join(skeleton.segments)})")
    return replace(skeleton, sensors={**skeleton.sensors, **mapping})


def map_streams(streams: list[OrientationStream], skeleton: Skeleton,
                mapping: dict[str, str] | None = None) -> dict[str, OrientationStream]:
    """Assign orientation streams to the skeleton's segments.

    A stream is matched by its name and aliases (:func:`.skeleton.match_segment`):
    ``mapping`` first, then the skeleton's ``[sensors]`` table, then segment
    aliases. Unmatched streams are ignored (with a warning, except for MVN
    segments the skeleton does not use).

    Returns
    -------
    dict of str to OrientationStream
        Segment -> its stream, for every segment the skeleton uses.

    Raises
    ------
    NoOrientationError
        When every stream carries no orientation, or a matched one does not.
    InputError
        Two streams on one segment, or segments without a stream.
    """
    skeleton = with_mapping(skeleton, mapping)
    if streams and all(s.info.get("no_orientation") for s in streams):
        raise NoOrientationError(_no_orientation_message(streams))
    found: dict[str, OrientationStream] = {}
    ignored: list[str] = []
    for s in streams:
        seg = match_segment(skeleton, [s.name, *s.aliases])
        if seg is None:
            if s.info.get("no_orientation"):
                warnings.warn(f"{s.label}: carries no orientation; ignored", stacklevel=2)
            elif s.info.get("reader") not in ("mvnx", "bvh"):  # files of every segment or joint
                ignored.append(s.label)
            continue
        if s.info.get("no_orientation"):
            raise NoOrientationError(_no_orientation_message([s], seg))
        if seg in found and found[seg].source == s.source and _explicit(skeleton, found[seg]) != _explicit(skeleton, s):
            # in one file, a [sensors] entry beats a name that merely contains an alias (BVH LeftHand,
            # LeftHandThumb1)
            loser = found[seg] if _explicit(skeleton, s) else s
            if loser.info.get("reader") not in ("mvnx", "bvh"):
                ignored.append(loser.label)
            if loser is not s:
                found[seg] = replace(s, segment=seg)
            continue
        if seg in found:
            raise InputError(f"streams {found[seg].label} and {s.label} both map to segment '{seg}'; "
                             "map them explicitly (skeleton [sensors] or --map ID=SEGMENT)")
        found[seg] = replace(s, segment=seg)
    missing = [seg for seg in skeleton.used_segments if seg not in found]
    if ignored and not missing:
        warnings.warn(f"stream(s) matching no segment of skeleton {skeleton.name}, ignored: "
                      + ", ".join(ignored[:6]) + (" ..." if len(ignored) > 6 else ""), stacklevel=2)
    if missing:
        names = ", ".join(s.label for s in streams[:8]) + (" ..." if len(streams) > 8 else "")
        raise InputError(
            f"no sensor stream for segment(s) {', '.join(missing)} of skeleton {skeleton.name}; "
            f"streams found: {names or 'none'}; map them in the skeleton's [sensors] table or with "
            "--map ID=SEGMENT"
        )
    return found


def _explicit(skeleton: Skeleton, stream: OrientationStream) -> bool:
    """Whether a stream is named in the skeleton's ``[sensors]`` table (or ``--map``)."""
    lowered = {k.lower() for k in skeleton.sensors}
    return any(n in skeleton.sensors or n.lower() in lowered for n in (stream.name, *stream.aliases))


def _no_orientation_message(streams: list[OrientationStream], segment: str = "") -> str:
    s = streams[0]
    why = s.info.get("no_orientation_reason", "no orientation")
    on = f" (segment '{segment}')" if segment else ""
    more = f" and {len(streams) - 1} other stream(s)" if len(streams) > 1 else ""
    return (f"{s.label}{on}{more}: the IMU stream carries no orientation ({why}); this is raw "
            "accelerometer/gyroscope data. Record a fused orientation (for example run "
            "imu_filter_madgwick) or choose another topic")


# ----------------------------------------------------------------------------- ingest


@dataclass(frozen=True)
class IngestResult:
    """The demonstration and what happened on the way (for the CLI's summary)."""

    demonstration: Demonstration
    reader: str
    n_inputs: int
    native_rate: float
    native_samples: int
    gaps: list
    gimbal_frames: dict
    calibration: str
    trimmed: tuple[int, int] | None


def ingest(inputs: Sequence[str | Path], options: IngestOptions | None = None, **kwargs) -> IngestResult:
    """Turn recordings into one demonstration.

    Parameters
    ----------
    inputs : sequence of str or Path
        Files or folders (a folder means every file in it, a ROS 2 bag
        folder is one input). MT Manager exports are one file per sensor,
        so several files make one demonstration.
    options : IngestOptions, optional
    **kwargs
        Overrides of :class:`IngestOptions` fields.

    Returns
    -------
    IngestResult

    Raises
    ------
    InputError, DataError
        With a message naming the file and the place.
    """
    opts = replace(options or IngestOptions(), **kwargs)
    if not inputs:
        raise InputError("no input given")
    skel = opts.skeleton if isinstance(opts.skeleton, Skeleton) else load_skeleton(opts.skeleton)
    sensor_map = None
    if opts.sensor_map is not None:  # OpenSense XML or TOML [sensors]; --map entries win over it
        from gesturecli.ingest import opensense

        sensor_map = opensense.read_sensor_map(opts.sensor_map)
        skel = with_mapping(skel, opensense.sensor_mapping(sensor_map, skel))
    skel = with_mapping(skel, opts.mapping)
    if opts.steps < 0 or opts.steps == 1:
        raise DataError(f"--steps must be 0 (keep the native rate) or at least 2, got {opts.steps}")
    if opts.max_gap < 0:
        raise DataError(f"--max-gap must be positive, got {opts.max_gap}")
    formats = _formats(inputs, opts.fmt)
    if sensor_map is not None:
        formats = opensense.select_trial(formats, sensor_map.trial_prefix)
    capacity = (opts.capacity or stream_capacity(opts.steps)) if opts.steps else None
    streams = read_inputs(formats, modality=opts.modality, rate=opts.rate, skeleton=skel,
                          progress=opts.progress, capacity=capacity, topics=opts.topics)
    if opts.topics and not any(fmt == "rosbag" for _, fmt in formats):
        warnings.warn("--topic applies to ROS bags only; no input is a bag", stacklevel=2)
    if streams and isinstance(streams[0], JointStream):
        return _ingest_joints(streams, formats, skel, opts)
    if opts.rename:
        warnings.warn(f"{opts.rename.source}: renaming applies to joint logs; the inputs are orientation recordings, "
                      "ignored", stacklevel=2)
    return _ingest_orientations(_segment_streams(streams, skel), formats, skel, opts)


def _segment_streams(streams: list, skel: Skeleton) -> dict[str, OrientationStream]:
    if streams and not isinstance(streams[0], OrientationStream):
        raise InputError("the calibration recording holds joint angles, not sensor orientations")
    mapped = map_streams(streams, skel)
    return {seg: clean_orientation_stream(s) for seg, s in mapped.items()}


def _ingest_orientations(segments: dict, formats, skel: Skeleton, opts: IngestOptions) -> IngestResult:
    grid, gaps = kin.clock_and_gaps(list(segments.values()), max_gap=opts.max_gap)
    _warn_short_overlap(list(segments.values()), grid)
    rate = 1.0 / float(grid[1] - grid[0])
    n = grid.shape[0]
    if opts.calibration:
        cal_formats = _formats(opts.calibration, opts.fmt)
        cal_streams = read_inputs(cal_formats, rate=opts.rate, skeleton=skel)
        cal = kin.align_streams(_segment_streams(cal_streams, skel), max_gap=opts.max_gap)
        frames, neutral_pose = cal.time.shape[0], cal.orientations
        calibration = "file " + ", ".join(str(p) for p, _ in cal_formats)
    elif all("neutral" in s.info for s in segments.values()):  # BVH: the rest pose, arms lowered
        from scipy.spatial.transform import Rotation

        frames, calibration = 1, "rest pose, arms lowered (BVH hierarchy)"
        neutral_pose = {seg: Rotation.from_quat([s.info["neutral"]]) for seg, s in segments.items()}
    else:
        frames = min(opts.calibration_frames, n)
        neutral_pose = {seg: kin.slerp_at(s, grid[:frames]) for seg, s in segments.items()}
        calibration = f"first {frames} frames ({frames / rate:.3g} s)"
    neutral = kin.neutral_orientations(neutral_pose, frames)
    if frames > 1:
        _check_still(neutral_pose, frames, calibration)
    heading = kin.heading_from_neutral(neutral, skel.heading)
    decimated = [len(s) for s in segments.values() if s.info.get("native") is not None]
    if decimated and n > max(decimated):  # decimated streams: angles on a clock as coarse as them
        every = -(-n // max(decimated))
        grid, rate, n = grid[::every], rate / every, -(-n // every)
    angles = kin.joint_angles_on_clock(segments, grid, skel, kin.mounting_offsets(neutral, heading),
                                       heading=heading)
    for joint, count in angles.gimbal_frames.items():
        warnings.warn(f"joint {joint}: middle Cardan angle within "
                      f"{np.degrees(kin.GIMBAL_MARGIN):.0f} deg of +-90 deg (gimbal lock) in {count} of "
                      f"{n} frames; its angles there are unreliable", stacklevel=2)
    if gaps:
        longest = max(gaps, key=lambda g: g.duration)
        warnings.warn(f"bridged {len(gaps)} gap(s) by interpolation; longest "
                      f"{longest.duration:.3g} s in {longest.stream} after {longest.place}", stacklevel=2)
    sources = sorted({s.source for s in segments.values()})
    readers = sorted({s.info.get("reader", "") for s in segments.values()})
    meta = {
        "reader": ",".join(readers),
        "skeleton": f"{skel.name} ({skel.source})",
        "calibration": calibration,
        "calibration_heading": skel.heading,
        "sensors": json.dumps({seg: s.label for seg, s in segments.items()}, sort_keys=True),
        "gimbal_lock_frames": json.dumps(angles.gimbal_frames, sort_keys=True),
        "gaps_bridged": len(gaps),
        "longest_gap_s": max((g.duration for g in gaps), default=0.0),
    }
    recorded = np.ones(len(angles.joint_names), dtype=bool)
    return _finish(grid, angles.angles, angles.joint_names, recorded, "sensors", sources,
                   meta, opts, rate, gaps, angles.gimbal_frames, calibration, len(formats))


def _warn_short_overlap(streams: list, grid: np.ndarray) -> None:
    """Warn when the span all streams share is much shorter than the longest stream."""
    longest = max(float(s.time[-1] - s.time[0]) for s in streams)
    kept = float(grid[-1] - grid[0])
    if kept < 0.9 * longest:
        late = max(streams, key=lambda s: float(s.time[0]))
        early = min(streams, key=lambda s: float(s.time[-1]))
        warnings.warn(f"the streams cover different spans: the common clock keeps {kept:.3g} s of the "
                      f"longest stream's {longest:.3g} s ({late.label} starts last, {early.label} ends "
                      "first)", stacklevel=3)


def _check_still(orientations, frames: int, what: str) -> None:
    """Warn when the calibration frames are not a still pose."""
    for key, rot in orientations.items():
        part = rot[:frames]
        spread = float(np.max((part.mean().inv() * part).magnitude())) if len(part) > 1 else 0.0
        if spread > CALIBRATION_SPREAD:
            warnings.warn(f"calibration ({what}): sensor on '{key}' turns by {np.degrees(spread):.1f} deg "
                          "during the neutral pose; the demonstration should start still, arms hanging",
                          stacklevel=3)


def _ingest_joints(streams: list, formats, skel: Skeleton, opts: IngestOptions) -> IngestResult:
    from gesturecli.ingest.jointnames import resolve_joint_names

    plan = resolve_joint_names(streams, skel.robot_joints or ROBOT_JOINTS, skel.rename, opts.rename)
    names = list(plan.names)
    by_joint = {name: clean_joint_stream(s) for name, s in plan.streams.items()}
    if not by_joint:
        raise DataError(f"no joint left to ingest of {', '.join(s.name for s in streams[:8]) or 'none'}")
    order = [j for j in names if j in by_joint]
    time, pos, gaps = kin.align_joint_streams([by_joint[j] for j in order], max_gap=opts.max_gap)
    _warn_short_overlap([by_joint[j] for j in order], time)
    angles = np.full((time.shape[0], len(names)), np.nan)
    for k, j in enumerate(order):
        angles[:, names.index(j)] = pos[:, k]
    recorded = np.array([j in by_joint for j in names])
    rate = 1.0 / float(time[1] - time[0])
    sources = sorted({s.source for s in by_joint.values()})
    meta = {
        "reader": ",".join(sorted({fmt for _, fmt in formats})),
        "skeleton": "none (the recording's joint names)" if plan.native else f"{skel.name} ({skel.source})",
        "calibration": "none (encoder angles)",
        "joints_renamed": json.dumps(plan.renamed, sort_keys=True),
        "gaps_bridged": len(gaps),
    }
    return _finish(time, angles, names, recorded, "kinesthetic", sources, meta, opts, rate, gaps, {},
                   meta["calibration"], len(formats))


def _finish(time, angles, names, recorded, modality, sources, meta, opts: IngestOptions, rate: float,
            gaps, gimbal, calibration, n_inputs) -> IngestResult:
    start = float(time[0])
    trimmed = None
    if opts.trim_still:
        a, b = kin.still_bounds(angles[:, recorded], opts.still_threshold)
        if (a, b) == (0, time.shape[0]):
            warnings.warn("--trim-still: no still frames to trim (or no motion found)", stacklevel=3)
        else:
            meta["trimmed_frames"] = f"kept frames {a}..{b - 1} of {time.shape[0]}"
            trimmed = (a, b)
            time, angles = time[a:b], angles[a:b]
    meta.setdefault("trimmed_frames", "none")
    meta.update({
        "sample_rate_hz": float(rate),
        "native_samples": int(time.shape[0]),
        "start_time_s": float(time[0]),
        "recording_start_s": start,
        "duration_s": float(time[-1] - time[0]),
        "inputs": n_inputs,
    })
    demo = Demonstration(
        time=time - time[0], angles=angles, joint_names=tuple(names), recorded=recorded,
        modality=opts.modality or modality, gesture=opts.gesture, source=", ".join(sources),
        metadata=meta,
    )
    if opts.steps:
        demo = resample(demo, opts.steps)
    return IngestResult(demonstration=demo, reader=meta["reader"], n_inputs=n_inputs,
                        native_rate=float(rate), native_samples=int(meta["native_samples"]),
                        gaps=list(gaps), gimbal_frames=dict(gimbal), calibration=calibration,
                        trimmed=trimmed)
