"""Ingest: recordings -> :class:`~gesturecli.demonstration.Demonstration` (paper 3.1).

:func:`ingest` chains the steps, each a function of its own module:

1. the readers of :mod:`.registry` (:func:`detect_format` finds each input's)
   turn each input into orientation
   streams (MT Manager, MVNX, ROS ``sensor_msgs/Imu`` and poses, Xsens DOT,
   APDM, BVH, orientation CSV) or joint streams (ROS
   ``sensor_msgs/JointState``, joint CSV, named by :mod:`.jointnames`);
2. :func:`map_streams` assigns orientation streams to the skeleton's
   segments; the streams are cleaned and aligned on one clock
   (:func:`~.joint_angles.align_streams`);
3. calibration: the file's own segment frames (MVNX), or the neutral pose
   (first frames, a calibration recording, an MVNX ``tpose``/``npose`` frame)
   cancels the sensors' mounting offsets; the heading (which way the
   demonstrator faced) is estimated from the hinge joints
   (:func:`~.joint_angles.heading_from_hinges`) unless the skeleton or
   ``--heading`` says otherwise;
4. joint angles (``R12 = R01^T R02``, optionally in functional hinge frames,
   Cardan split, unwrap), gimbal-lock warning;
5. optional trimming of still frames, resampling to ``steps`` points.

Kinesthetic logs skip 2-4: the encoders' angles are renamed, aligned, and
the joints not in the log are marked unrecorded. Warnings go through
:mod:`warnings` (the CLI prints them as ``warning: ...``).
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from gesturecli.defaults import ProgressCallback, check_setting
from gesturecli.demonstration import Demonstration, resample, span_frames
from gesturecli.errors import DataError, GestureError, InputError, SettingError
from gesturecli.ingest import chains, datachecks, registry
from gesturecli.ingest import joint_angles as kin
from gesturecli.ingest.skeleton import (
    WORLD,
    HeadingRule,
    Skeleton,
    load_skeleton,
    match_segment,
    parse_heading,
    with_heading,
)
from gesturecli.ingest.streams import (
    JointStream,
    NativeRate,
    NoOrientationError,
    OrientationStream,
    clean_joint_stream,
    clean_orientation_stream,
)
from gesturecli.joints import ROBOT_JOINTS

DEFAULT_CALIBRATION_FRAMES = 10
#: ``--calibration`` keywords: ``auto`` is ``file`` for MVNX and ``first-frames`` otherwise.
CALIBRATION_MODES = ("auto", "file", "first-frames", "tpose", "npose")
#: ``--clock`` choices for bags.
CLOCKS = ("auto", "header", "record")
#: The range of each numeric ingest setting, inclusive (docs/cli.md#limits), checked by
#: :class:`IngestOptions` (:func:`gesturecli.defaults.check_setting`).
INGEST_LIMITS: dict[str, tuple[float, float]] = {
    "steps": (0, 1_000_000),
    "calibration_frames": (0, 1_000_000),
    "max_gap": (0.0, 86_400.0),
    "rate": (0.01, 1e6),
    "jobs": (1, 1_024),
    "start": (-1e7, 1e7),
    "end": (-1e7, 1e7),
}
#: A clock giving more samples per second than this is not plausible for a recording (Hz).
MAX_PLAUSIBLE_RATE = 5000.0
#: Rotation (rad) below which an orientation stream counts as constant (0.01 deg).
CONSTANT_SPREAD = float(np.deg2rad(0.01))
#: Shortest span (s) over which a constant orientation is refused (a fused sensor always drifts).
CONSTANT_SPAN = 1.0
#: Relative difference between a file's stated rate and its timestamps' rate that is warned about.
RATE_TOLERANCE = 0.02
#: Rotation (rad) within the calibration frames above which they are not a still pose.
CALIBRATION_SPREAD = float(np.deg2rad(5.0))

Progress = ProgressCallback  # progress(done, total, what): gesturecli.defaults
#: How a BVH file's neutral pose is found (its hierarchy's rest pose, arms and legs turned to hang):
#: a pose of the file's own frame, whichever way the person faced.
REST_CALIBRATION = "rest pose, arms lowered (BVH hierarchy)"


@dataclass
class IngestOptions:
    """Settings of :func:`ingest` (the ``gesturecli ingest`` options).

    Attributes
    ----------
    skeleton : str or Path or Skeleton or None
        Shipped name, TOML path or loaded skeleton (default ``"default"``).
    fmt : str
        ``"auto"`` (detect each input's format) or a reader's name in :mod:`.registry`.
    gesture : str
    modality : str or None
        ``"sensors"``, ``"kinesthetic"`` or ``"other"``; default inferred.
    steps : int
        Resample to this many points; 0 keeps the aligned native rate.
    calibration : list of Path or None
        Recording(s) of the neutral pose; default the first frames.
    calibration_mode : str
        One of :data:`CALIBRATION_MODES` (without a calibration recording).
    calibration_frames : int or None
        Leading frames of the neutral pose (default
        :data:`DEFAULT_CALIBRATION_FRAMES`; giving it selects ``first-frames``
        for MVNX too); 0 means no re-zeroing (the sensors' own frames, as
        ``calibration_mode="file"``).
    heading : str or HeadingRule or None
        ``auto``, ``hinge``, ``world`` or ``<segment>:<axis>``, parsed once into a
        :class:`~.skeleton.HeadingRule`; default the skeleton's rule.
    clock : str
        Bags: ``auto`` (header stamps, the record time where they are zero),
        ``header`` or ``record``; see :data:`CLOCKS`.
    allow_constant : bool
        Accept orientation streams that never change.
    trim_still : bool
    still_threshold : float
        Radians, see :func:`~.joint_angles.still_bounds`.
    max_gap : float
        Seconds, longest gap bridged.
    rate : float or None
        MT Manager update rate when the files do not say (Hz); for bags, the
        messages are taken as evenly spaced at this rate (their stamps ignored).
    mapping : dict of str to str
        Extra stream -> segment entries (``--map``), before the skeleton's.
    progress : callable or None
        ``progress(done, total, what)`` for long inputs.
    capacity : int or None
        Most samples kept per stream (bag Imu and JointState topics, MT
        Manager, MVNX, orientation CSV and APDM files, decimated while read)
        when ``steps`` > 0 (:class:`~.streams.DecimatingAccumulator`); default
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
    jobs : int
        Input files read at once, each in its own process (``--jobs``;
        :func:`read_inputs`); 1 reads them one after the other.
    start, end : float or None
        ``--start``, ``--end``: the span kept, in seconds from the recording's start (negative:
        from its end), cut before ``trim_still`` and the resampling
        (:func:`gesturecli.demonstration.span_frames`); None: the recording's start, its end.
    robot : str or Path or None
        ``--robot``: the URDF whose joint angles the segments are retargeted to
        (:mod:`gesturecli.retarget`); default the shipped HOAP-3-like robot.

    Raises
    ------
    SettingError
        When a setting is out of its range (:data:`INGEST_LIMITS`) or not one of its choices,
        checked once, here.
    InputError
        When ``heading`` is not a heading rule.
    """

    skeleton: object = None
    fmt: str = "auto"
    gesture: str = ""
    modality: str | None = None
    steps: int = 100
    calibration: list | None = None
    calibration_mode: str = "auto"
    calibration_frames: int | None = None
    heading: str | None = None
    clock: str = "auto"
    allow_constant: bool = False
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
    jobs: int = 1
    robot: object = None
    start: float | None = None
    end: float | None = None

    def __post_init__(self) -> None:
        for name, (lo, hi) in INGEST_LIMITS.items():
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, check_setting(name, value, (lo, hi)))
        if self.steps == 1:
            raise SettingError("steps", 1, "must be 0 (keep the native rate) or at least 2")
        if self.start is not None and self.end is not None and (self.start < 0) == (self.end < 0) \
                and self.end <= self.start:
            raise SettingError("end", f"{self.end:g}", f"the span ends before it starts (--start {self.start:g})")
        formats = ("auto", *registry.names())
        for name, choices in (("fmt", formats), ("clock", CLOCKS), ("calibration_mode", CALIBRATION_MODES)):
            if getattr(self, name) not in choices:
                raise SettingError(name, getattr(self, name), f"must be one of {', '.join(choices)}")
        if isinstance(self.heading, str):
            object.__setattr__(self, "heading", parse_heading(self.heading))


def stream_capacity(steps: int) -> int | None:
    """Samples kept per bag Imu stream for an output of ``steps`` points (None: all, ``steps=0``).

    ``max(20000, 100 * steps)``: 20000 samples of a 100 Hz stream are 200 s
    kept whole; an hour is kept at 2.8 Hz or more (C/2 samples), far finer than 100 points.
    """
    return max(20000, 100 * steps) if steps > 0 else None


# ----------------------------------------------------------------------------- inputs


def detect_format(path: Path) -> str:
    """The reader for a file or folder, from its content then its extension (:func:`.registry.detect`).

    Returns
    -------
    str
        The name of a reader of :mod:`.registry` (``"rosbag"``, ``"mvnx"``, ``"xsens"``, ...).

    Raises
    ------
    InputError
        Missing path, or a file none of the readers recognises.
    """
    return registry.detect(path)


def expand_inputs(inputs: Sequence[str | Path]) -> list[tuple[Path, bool]]:
    """Input paths with folders expanded; a ROS 2 bag folder stays one input.

    Returns
    -------
    list of (Path, bool)
        Each path, and whether it came from expanding a folder (such files
        are skipped when no reader recognises them).
    """
    from gesturecli.fileio import check_input
    from gesturecli.ingest import rosbag

    out: list[tuple[Path, bool]] = []
    for raw in inputs:
        p = check_input(raw, "input", folder_ok=True)
        if p.is_dir() and not rosbag.is_rosbag(p):
            files = sorted(f for f in p.iterdir() if not f.name.startswith("."))
            if not files:
                raise InputError(f"input folder {p} is empty")
            out.extend((f, True) for f in files)
        else:
            out.append((p, False))
    return out


def _formats(inputs: Sequence[str | Path], fmt: str, skip=frozenset()) -> list[tuple[Path, str]]:
    """Each input file and its format; the files of ``skip`` (sensor maps in a folder) left out."""
    resolved = []
    skipped = []
    for path, from_folder in expand_inputs(inputs):
        if path in skip:
            continue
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
                capacity: int | None = None, topics: list[str] | None = None,
                clock: str = "auto", jobs: int = 1) -> list:
    """Read every input with the reader of its format.

    capacity : int, optional
        Bounded bag Imu streams (see :func:`~.rosbag.read_imu_streams`).
    topics : list of str, optional
        Bag topics to read (``--topic``).
    clock : str
        Bag clock, see :data:`CLOCKS`; with ``rate`` bags' messages are evenly spaced.
    jobs : int
        Read up to this many files at once, each in its own process
        (:func:`~.parallel.map_in_order`: the same streams, warnings and
        errors, in input order, as one at a time; no ``progress`` then),
        when the inputs total :data:`~.parallel.MIN_POOL_BYTES` or more.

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
    from gesturecli.ingest import parallel as par

    if len(formats) < 2 or par.input_bytes([p for p, _ in formats]) < par.MIN_POOL_BYTES:
        jobs = 1
    streams = [s for part in par.map_in_order(
        read_input, formats, jobs, modality=modality, rate=rate, skeleton=skeleton,
        progress=None if jobs > 1 else progress, capacity=capacity, topics=topics, clock=clock) for s in part]
    if len({type(s) for s in streams}) > 1:
        raise InputError("inputs mix orientation recordings and joint-angle logs; ingest them separately")
    used = {fmt for _, fmt in formats}
    for reader in registry.readers():  # Xsens DOT: synchronised
        if reader.combine is not None and reader.name in used:
            streams = reader.combine(streams)
    return _join_split_recordings(_common_time_origin(streams))


def last_joint_positions(path: Path, option: str) -> list[tuple[str, float]]:
    """Each joint's last sample in a recording of joint encoders (a JointState bag): where the
    robot is now, for ``reproduce --start`` (:func:`gesturecli.robot.postures.read_posture`).

    Raises
    ------
    InputError
        When the file is no recording, or holds no joint positions; ``option`` names the option.
    """
    from gesturecli.ingest.streams import JointStream

    try:
        streams = read_input(path, detect_format(path))
    except InputError as exc:
        raise InputError(f"{option}: {exc} (a posture is NAME=VALUE,..., a one-row CSV or a JointState bag)") from exc
    joints = [s for s in streams if isinstance(s, JointStream) and s.position.size]
    if not joints:
        raise InputError(f"{option} {path}: no joint positions in it (a JointState bag or a one-row CSV "
                         "is expected)")
    return [(s.name, float(s.position[-1])) for s in joints]


def read_input(path: Path, fmt: str, *, modality: str | None = None, rate: float | None = None,
               skeleton: Skeleton | None = None, progress: Progress | None = None,
               capacity: int | None = None, topics: list[str] | None = None, clock: str = "auto") -> list:
    """The streams of one input read by the reader of ``fmt``; options as :func:`read_inputs`.

    With ``capacity``, the orientation streams of MT Manager, MVNX, orientation
    CSV and APDM files are bounded once read (:func:`~.decimation.bound_stream`),
    as a bag's Imu streams are while read.

    Returns
    -------
    list of OrientationStream or list of JointStream
    """
    reader = registry.get(fmt)
    request = registry.ReadRequest(modality=modality, rate=rate, skeleton=skeleton, progress=progress,
                                   capacity=capacity, topics=topics, clock=clock)
    streams = reader.read(path, request)
    if capacity is not None and reader.bounded:
        from gesturecli.ingest.decimation import bound_stream

        streams = [bound_stream(s, capacity) for s in streams]
    return streams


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
    info = stream.info
    native = info.get("native")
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
        values = ({"quat": np.concatenate([s.quat for s in group])} if isinstance(first, OrientationStream)
                  else {"position": np.concatenate([s.position for s in group])})
        out.append(replace(
            first, time=np.concatenate([s.time for s in group]), **values,
            place=None if any(s.place is None for s in group) else np.concatenate([s.place for s in group]),
            source=", ".join(s.source for s in group)))
    return out


def _join_native(group: list) -> NativeRate:
    """The :class:`NativeRate` of consecutive streams joined, some of them decimated.

    The step is the smallest of the parts'; gaps are the parts' own and the
    joins longer than :data:`~.joint_angles.GAP_FACTOR` steps; dropped samples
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

    An entry replaces the skeleton's entries for the same sensor (case-insensitive) and for the
    same segment, inherited from a base skeleton or not: ``--map B=shank`` over a skeleton mapping
    ``A`` to the shank maps ``B`` alone there.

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
    # the new entries replace the skeleton's (or a base skeleton's) for the same sensor or segment
    keys, targets = {k.lower() for k in mapping}, set(mapping.values())
    kept = {k: v for k, v in skeleton.sensors.items() if k.lower() not in keys and v not in targets}
    return replace(skeleton, sensors={**kept, **mapping})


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
    heading: str = ""
    retarget: str = ""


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
    skel, sensor_map, folder_maps = _skeleton_and_map(inputs, opts)
    skel = with_heading(with_mapping(skel, opts.mapping), opts.heading)
    formats = _formats(inputs, opts.fmt, skip=folder_maps)
    if sensor_map is not None:
        from gesturecli.ingest import opensense

        formats = opensense.select_trial(formats, sensor_map.trial_prefix)
    capacity = (opts.capacity or stream_capacity(opts.steps)) if opts.steps else None
    try:
        streams = read_inputs(formats, modality=opts.modality, rate=opts.rate, skeleton=skel,
                              progress=opts.progress, capacity=capacity, topics=opts.topics,
                              clock=opts.clock, jobs=opts.jobs)
        if opts.topics and not any(registry.get(fmt).topics for _, fmt in formats):
            warnings.warn("--topic applies to ROS bags only; no input is a bag", stacklevel=2)
        if streams and isinstance(streams[0], JointStream):
            return _ingest_joints(streams, formats, skel, opts)
        if opts.rename:
            warnings.warn(f"{opts.rename.source}: renaming applies to joint logs; the inputs are orientation "
                          "recordings, ignored", stacklevel=2)
        segments = _segment_streams(streams, skel)
        streams.clear()  # the streams are the segments' now; _ingest_orientations lets go of them
        return _ingest_orientations(segments, formats, skel, opts)
    except GestureError as exc:
        raise _naming_inputs(exc, inputs, [path for path, _ in formats]) from exc


def _skeleton_and_map(inputs, opts: IngestOptions) -> tuple[Skeleton, object, set]:
    """The skeleton with the sensor map's entries, the map (or None) and the maps found in the input
    folders (skipped as inputs).

    The map is ``--sensor-map``, else the one OpenSense sensor map an input folder holds
    (:func:`~.opensense.maps_in_folders`). Without ``--skeleton``, a map naming OpenSim
    lower-body bodies chooses the OpenSim skeleton (:func:`~.opensense.skeleton_for`).

    Raises
    ------
    InputError
        Input folders holding more than one sensor map and no ``--sensor-map``.
    """
    from gesturecli.ingest import opensense

    folder_maps = opensense.maps_in_folders(inputs)
    path = opts.sensor_map
    if path is None and len(folder_maps) > 1:
        raise InputError(f"the input folders hold {len(folder_maps)} sensor maps "
                         f"({', '.join(str(p) for p in folder_maps[:4])}); choose one with --sensor-map")
    if path is None and folder_maps:
        path = folder_maps[0]
    sensor_map = opensense.read_sensor_map(path) if path is not None else None
    skel = opts.skeleton if isinstance(opts.skeleton, Skeleton) else None
    if skel is None and opts.skeleton is None and sensor_map is not None:
        skel = opensense.skeleton_for(sensor_map)
    skel = skel or load_skeleton(_default_skeleton(inputs, opts))
    if sensor_map is not None:  # OpenSense XML or TOML [sensors]; --map entries win over it
        skel = with_mapping(skel, opensense.sensor_mapping(sensor_map, skel))
    return skel, sensor_map, set(folder_maps)


def _default_skeleton(inputs: Sequence[str | Path], opts: IngestOptions):
    """The skeleton asked for, or the reader's own (``bvh`` for BVH files) when ``--format`` names
    it or every input has one of its extensions (else None: the default)."""
    if opts.skeleton is not None:
        return opts.skeleton
    if opts.fmt != "auto":
        return registry.get(opts.fmt).skeleton
    paths = [Path(p) for p in inputs]
    for reader in registry.readers():
        if reader.skeleton and paths and all(p.suffix.lower() in reader.extensions for p in paths):
            return reader.skeleton
    return None


def _naming_inputs(exc: GestureError, inputs: Sequence[str | Path], paths: Sequence[Path]) -> GestureError:
    """``exc``, or the same kind of error with the inputs in front when its message names none of them.

    Every error about the data of a file names that file: a reader's message usually does, the
    later steps' (calibration, heading, joint angles) and some of the bag library's do not.
    """
    msg = str(exc)
    if any(str(p) in msg for p in [*inputs, *paths]):
        return exc
    names = [str(p) for p in inputs]
    where = names[0] if len(names) == 1 else f"{names[0]} (and {len(names) - 1} more inputs)"
    return type(exc)(f"{where}: {msg}")


def _segment_streams(streams: list, skel: Skeleton) -> dict[str, OrientationStream]:
    if streams and not isinstance(streams[0], OrientationStream):
        raise InputError("the calibration recording holds joint angles, not sensor orientations")
    mapped = map_streams(streams, skel)
    return {seg: clean_orientation_stream(s) for seg, s in mapped.items()}


def _ingest_orientations(segments: dict, formats, skel: Skeleton, opts: IngestOptions) -> IngestResult:
    _check_constant(segments, opts.allow_constant)
    check_clocks(list(segments.values()))
    grid, gaps = kin.clock_and_gaps(list(segments.values()), max_gap=opts.max_gap)
    _warn_short_overlap(list(segments.values()), grid)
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
    every = _coarsening(segments.values(), n)
    if every > 1:  # decimated streams: angles on a clock as coarse as them
        grid, rate, n = grid[::every], rate / every, -(-n // every)
    from gesturecli.retarget import stage

    angles, retargeted = stage.joint_angles(segments, grid, skel, offsets, heading.rotation, axes, opts.robot)
    _warn_angles(angles, skel, n)
    _warn_gaps(gaps)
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
    result = _finish(grid, angles.angles, angles.joint_names, recorded, "sensors", sources,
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


def _calibration_mode(segments: dict, opts: IngestOptions) -> str:
    """``file``, ``first-frames``, ``tpose``, ``npose`` or ``rest``.

    ``auto`` is ``file`` for MVNX (MVN's calibrated segment frames), ``rest``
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
    if mode == "first-frames" and opts.calibration_frames == 0:
        mode = "file"
    return mode


def _neutral_pose(segments: dict, grid: np.ndarray, skel: Skeleton,
                  opts: IngestOptions) -> tuple[dict | None, str]:
    """The neutral orientation of each sensor (None: no re-zeroing) and how it was found."""
    from scipy.spatial.transform import Rotation

    if opts.calibration_frames is not None and opts.calibration_frames < 0:
        raise SettingError("calibration_frames", opts.calibration_frames, "must be 0 (no re-zeroing) or more")
    if opts.calibration:
        cal_formats = _formats(opts.calibration, opts.fmt)
        cal_streams = read_inputs(cal_formats, rate=opts.rate, skeleton=skel, clock=opts.clock, jobs=opts.jobs)
        cal = kin.align_streams(_segment_streams(cal_streams, skel), max_gap=opts.max_gap)
        frames, pose = cal.time.shape[0], cal.orientations
        what = "file " + ", ".join(str(p) for p, _ in cal_formats)
    else:
        mode = _calibration_mode(segments, opts)
        if mode == "file":
            old = sorted({s.source for s in segments.values() if s.info.get("mvnx_version") == "3"})
            if old:
                warnings.warn(f"{old[0]}: MVNX version 3, whose arm segment frames are not those of version 4 "
                              "(its tpose frame puts the upper arms 90 deg from T8); check the arm angles, "
                              "or use --calibration npose or first-frames", stacklevel=3)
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
    """Each segment's orientation in the MVNX calibration frame ``kind``."""
    from scipy.spatial.transform import Rotation

    out = {}
    for seg, s in segments.items():
        poses = s.info.get("poses") or {}
        if kind not in poses:
            have = ", ".join(sorted(poses)) or "none"
            raise DataError(f"{s.label} has no '{kind}' frame for --calibration {kind} (calibration frames "
                            f"in the file: {have})")
        out[seg] = Rotation.from_quat(poses[kind])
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
    return kin.calibrate({seg: kin.slerp_at(segments[seg], times) for seg in wanted},
                         {seg: offsets[seg] for seg in wanted})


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
        if _stream_spread(s) < CONSTANT_SPREAD:
            msg = (f"{s.label}, segment '{seg}', {len(s)} samples: orientation is constant over the "
                   "whole recording; is this the raw topic?")
            if not allow:
                raise DataError(msg + " (--allow-constant to ingest it anyway)")
            warnings.warn(msg, stacklevel=3)


def check_clocks(streams: list) -> None:
    """Say which clock a bag's streams use when it is not their header stamps, and warn when no
    clock is plausible (more than :data:`MAX_PLAUSIBLE_RATE` samples per second)."""
    seen: dict[tuple[str, str], list] = {}
    for s in streams:
        seen.setdefault((s.source, str(s.info.get("time_source", ""))), []).append(s)
    for (source, clock), group in seen.items():
        s = group[0]
        names = s.name if len(group) == 1 else f"{len(group)} streams ({s.name}, ...)"
        if clock.startswith("bag record time (header.stamp is zero)"):
            warnings.warn(f"{source}: header.stamp is zero in every message of {names}; using the bag's "
                          "record time (--clock record to choose it, --rate HZ to give the rate)", stacklevel=3)
        if len(s) < 3:
            continue
        span = float(s.time[-1] - s.time[0])
        rate = (len(s) - 1) / span if span > 0 else float("inf")
        if rate > MAX_PLAUSIBLE_RATE:
            warnings.warn(f"{source}: {len(s)} samples of {names} span {span * 1e3:.3g} ms on the "
                          f"{clock or 'file clock'} ({rate:.4g} Hz): not a plausible clock; give the rate "
                          "with --rate HZ (bags: or --clock header|record)", stacklevel=3)


def _warn_gaps(gaps: list) -> None:
    if gaps:
        longest = max(gaps, key=lambda g: g.duration)
        warnings.warn(f"bridged {len(gaps)} gap(s) by interpolation; longest "
                      f"{longest.duration:.3g} s in {longest.stream} after {longest.place}", stacklevel=3)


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
    check_clocks([by_joint[j] for j in order])
    time, pos, gaps = kin.align_joint_streams([by_joint[j] for j in order], max_gap=opts.max_gap,
                                              rate=_decimated_rate([by_joint[j] for j in order]))
    _warn_short_overlap([by_joint[j] for j in order], time)
    _warn_gaps(gaps)
    datachecks.check_joint_log_moves(order, time, pos, opts.allow_constant,
                                     ", ".join(sorted({s.source for s in by_joint.values()})))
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
        "time_source": "; ".join(sorted({str(by_joint[j].info.get("time_source", "")) for j in order})),
        "gaps_bridged": len(gaps),
        "longest_gap_s": max((g.duration for g in gaps), default=0.0),
    }
    return _finish(time, angles, names, recorded, "kinesthetic", sources, meta, opts, rate, gaps, {},
                   meta["calibration"], len(formats))


def _coarsening(streams, n: int) -> int:
    """Native steps in one step of a clock of ``n`` native steps put on streams decimated while read.

    ``ceil(n / kept)`` with ``kept`` the samples of the longest decimated stream, so the clock
    is as coarse as they are; 1 when none is decimated or they hold ``n`` samples.
    """
    kept = [len(s) for s in streams if s.info.get("native") is not None]
    return -(-n // max(kept)) if kept and n > max(kept) else 1


def _decimated_rate(streams: list) -> float | None:
    """The clock of joint streams decimated while read (:func:`_coarsening`); None: the native rate."""
    if all(s.info.get("native") is None for s in streams):
        return None
    step = min(kin.stream_step(s) for s in streams)
    span = min(float(s.time[-1]) for s in streams) - max(float(s.time[0]) for s in streams)
    n = int(np.floor(span / step + 1e-3)) + 1 if step > 0 else 0
    every = _coarsening(streams, n)
    return 1.0 / (step * every) if every > 1 else None


def _finish(time, angles, names, recorded, modality, sources, meta, opts: IngestOptions, rate: float,
            gaps, gimbal, calibration, n_inputs, heading: str = "none (encoder angles)") -> IngestResult:
    start = float(time[0])
    trimmed = None
    if opts.start is not None or opts.end is not None:
        a, b = span_frames(time, opts.start, opts.end)
        meta["cropped_s"] = f"{time[a] - start:.6g}..{time[b - 1] - start:.6g} of {time[-1] - start:.6g}"
        time, angles = time[a:b], angles[a:b]
    if opts.trim_still:
        a, b = kin.still_bounds(angles[:, recorded], opts.still_threshold)
        if (a, b) == (0, time.shape[0]):
            warnings.warn("--trim-still: no still frames to trim (or no motion found)", stacklevel=3)
        else:
            meta["trimmed_frames"] = f"kept frames {a}..{b - 1} of {time.shape[0]}"
            trimmed = (a, b)
            time, angles = time[a:b], angles[a:b]
    meta.setdefault("trimmed_frames", "none")
    meta.setdefault("cropped_s", "none")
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
        datachecks.warn_undersampled(demo.time, demo.angles[:, recorded], opts.steps)
        demo = resample(demo, opts.steps)
    return IngestResult(demonstration=demo, reader=meta["reader"], n_inputs=n_inputs,
                        native_rate=float(rate), native_samples=int(meta["native_samples"]),
                        gaps=list(gaps), gimbal_frames=dict(gimbal), calibration=calibration,
                        trimmed=trimmed, heading=heading)
