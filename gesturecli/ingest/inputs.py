"""Reading the inputs of :func:`~.pipeline.ingest`: folders expanded, each file's format, each
read by its reader of :mod:`.registry` (in a pool with ``--jobs``), its long streams spilled
(:mod:`.spill`), split recordings joined.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from gesturecli.errors import InputError
from gesturecli.ingest import joint_angles as kin
from gesturecli.ingest import registry, spill
from gesturecli.ingest.options import Progress
from gesturecli.ingest.skeleton import Skeleton
from gesturecli.ingest.streams import NativeRate, OrientationStream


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
    from gesturecli.ingest.sniff import is_rosbag

    out: list[tuple[Path, bool]] = []
    for raw in inputs:
        p = check_input(raw, "input", folder_ok=True)
        if p.is_dir() and not is_rosbag(p):
            files = sorted(f for f in p.iterdir() if not f.name.startswith("."))
            if not files:
                raise InputError(f"input folder {p} is empty")
            out.extend((f, True) for f in files)
        else:
            out.append((p, False))
    return out


def input_formats(inputs: Sequence[str | Path], fmt: str, skip=frozenset()) -> list[tuple[Path, str]]:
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
        read_input, formats, jobs, settle=spill.Settle(), modality=modality, rate=rate, skeleton=skeleton,
        progress=None if jobs > 1 else progress, capacity=capacity, topics=topics, clock=clock,
        spill=True) for s in part]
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
               capacity: int | None = None, topics: list[str] | None = None, clock: str = "auto",
               spill: bool = False) -> list:
    """The streams of one input read by the reader of ``fmt``; options as :func:`read_inputs`.

    ``spill``: readers may keep long streams in a temporary file while reading
    (:attr:`~.registry.ReadRequest.spill`; :func:`read_inputs` spills every file's long streams once read).

    With ``capacity``, the orientation streams of MT Manager, MVNX, orientation
    CSV and APDM files are bounded once read (:func:`~.decimation.bound_stream`),
    as a bag's Imu streams are while read.

    Returns
    -------
    list of OrientationStream or list of JointStream
    """
    reader = registry.get(fmt)
    request = registry.ReadRequest(modality=modality, rate=rate, skeleton=skeleton, progress=progress,
                                   capacity=capacity, topics=topics, clock=clock, spill=spill)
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
