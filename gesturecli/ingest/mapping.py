"""Orientation streams onto the skeleton's segments: ``--map``, the skeleton's ``[sensors]`` table,
segment aliases; streams that carry no orientation refused with what to record instead.
"""

from __future__ import annotations

import warnings
from dataclasses import replace

from gesturecli.errors import InputError
from gesturecli.ingest import spill
from gesturecli.ingest.skeleton import Skeleton, match_segment
from gesturecli.ingest.streams import NoOrientationError, OrientationStream, clean_orientation_stream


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


def segment_streams(streams: list, skel: Skeleton) -> dict[str, OrientationStream]:
    """Orientation streams onto the skeleton's segments (:func:`map_streams`), each cleaned.

    Raises
    ------
    InputError
        Joint streams where orientations are needed (a calibration recording of encoders).
    """
    if streams and not isinstance(streams[0], OrientationStream):
        raise InputError("the calibration recording holds joint angles, not sensor orientations")
    mapped = map_streams(streams, skel)
    return {seg: spill.spill_streams([clean_orientation_stream(s)])[0] for seg, s in mapped.items()}
