"""What a recording holds before ingesting it (``gesturecli inspect``).

For a bag: every topic with its message type, count, rate and duration (from
the record times, no message is deserialised except the first of each Imu
topic, to see whether it carries an orientation) and whether ingest can read
it. For an export (MT Manager, MVNX, Xsens DOT, BVH, CSV): its streams
(sensors, segments or joints) as the reader sees them, the file's columns,
the rate, duration and the calibration frames ingest would use.
"""

from __future__ import annotations

import warnings
from array import array
from pathlib import Path

import numpy as np

from gesturecli.errors import InputError

#: What ingest makes of each readable message type.
READS = {
    "sensor_msgs/msg/Imu": "orientation (Imu)",
    "sensor_msgs/msg/JointState": "joint angles (JointState)",
}


def inspect_file(path: str | Path) -> dict:
    """A description of one recording (a plain dict, JSON-ready).

    Returns
    -------
    dict
        ``path``, ``format``, and for a bag ``topics`` (one dict per topic:
        ``topic``, ``type``, ``count``, ``rate_hz`` (mean), ``duration_s``,
        ``ingest``: what ingest reads it as, or ``"no"``; ``joints``: the
        first JointState message's names); for an export
        ``streams`` (``name``, ``samples``, ``rate_hz``, ``duration_s``,
        ``time_source``), ``columns``, ``calibration``, ``warnings`` (and
        ``error`` when the reader refuses the file); for an OpenSense XML
        sensor map ``trial_prefix`` and ``sensors``.

    Raises
    ------
    InputError
        Missing or unreadable file, unknown format.
    """
    from gesturecli.ingest.pipeline import detect_format

    path = Path(path)
    if path.suffix.lower() == ".xml" and path.is_file():
        return _sensor_map(path)
    fmt = detect_format(path)
    if fmt == "rosbag":
        return {"path": str(path), "format": fmt, **_bag(path)}
    return {"path": str(path), "format": fmt, **_export(path, fmt)}


def _rate(times: np.ndarray) -> tuple[float | None, float]:
    from gesturecli.ingest.joint_angles import nominal_step

    if times.size < 2:
        return None, 0.0
    step = nominal_step(times)
    return (1.0 / step if step > 0 else None), float(times[-1] - times[0])


def _bag(path: Path) -> dict:
    from gesturecli.ingest.poses import POSE_TYPES
    from gesturecli.ingest.rosbag import IMU_TYPE, JOINT_STATE_TYPE, _open, _why

    reader = _open(path)
    try:
        times: dict[int, array] = {id(c): array("q") for c in reader.connections}
        first: dict[int, bytes] = {}
        try:
            for conn, ns, raw in reader.messages():
                times[id(conn)].append(ns)
                if conn.msgtype in (IMU_TYPE, JOINT_STATE_TYPE) and id(conn) not in first:
                    first[id(conn)] = raw
        except Exception as exc:  # truncated or corrupt chunk inside rosbags
            raise InputError(f"{path}: read error after {sum(map(len, times.values()))} messages "
                             f"({_why(exc)}); the bag is truncated or corrupt") from exc
        topics = []
        for c in reader.connections:
            t = np.frombuffer(times[id(c)], dtype=np.int64)
            duration = float(t[-1] - t[0]) / 1e9 if t.size else 0.0
            rate = (t.size - 1) / duration if duration > 0 else None  # mean rate: record times bunch up
            if c.msgtype in READS:
                what = READS[c.msgtype]
            elif c.msgtype in POSE_TYPES:
                what = f"orientation ({c.msgtype.rsplit('/', 1)[-1]})"
            else:
                what = "no"
            msg = _decode(reader, first.get(id(c)), c.msgtype)
            if msg is None and id(c) in first:
                what = "no (its first message cannot be decoded)"
            elif c.msgtype == IMU_TYPE and msg is not None:
                o = msg.orientation
                if msg.orientation_covariance[0] == -1 or (o.x, o.y, o.z, o.w) == (0, 0, 0, 0):
                    what = "no (Imu without orientation)"
            row = {"topic": c.topic, "type": c.msgtype.replace("/msg/", "/"), "count": int(t.size),
                   "rate_hz": rate, "duration_s": duration, "ingest": what}
            if c.msgtype == JOINT_STATE_TYPE and msg is not None:
                row["joints"] = list(msg.name)
                row["ingest"] = f"{what}: {', '.join(row['joints'][:8])}" + (" ..." if len(row["joints"]) > 8 else "")
            topics.append(row)
        return {"topics": topics, "duration_s": reader.duration / 1e9 if reader.connections else 0.0}
    finally:
        reader.close()


def _decode(reader, raw: bytes | None, msgtype: str):
    """A deserialised message, or None when there is none or it cannot be decoded."""
    if raw is None:
        return None
    try:
        return reader.deserialize(raw, msgtype)
    except Exception:  # a corrupt message: reported in the topic's row
        return None


def _columns(path: Path, fmt: str) -> list[str]:
    """The export's column header (empty for MVNX and BVH)."""
    from gesturecli.ingest import csvfmt
    from gesturecli.ingest.textio import detect_separator, text_lines

    if fmt in ("csv", "joint-csv"):
        return csvfmt.peek_header(path) or []
    if fmt == "apdm":
        from gesturecli.ingest.apdm import column_names

        return column_names([line.split(",") for _, (_, line) in zip(range(3), text_lines(path))])
    if fmt == "motive":
        from gesturecli.ingest.motive import column_names

        return column_names(path)
    if fmt not in ("xsens", "xsensdot"):
        return []
    for n, (_, line) in enumerate(text_lines(path)):
        if n > 60:
            break
        text = line.strip().lstrip("\ufeff")
        if not text or text.startswith("//") or text.lower() == "sep=,":
            continue
        sep = detect_separator(text)
        cells = [c.strip() for c in (text.split() if sep == " " else text.split(sep))]
        if any(c in ("PacketCounter", "SampleTimeFine") for c in cells):
            return [c for c in cells if c]
    return []


def _export(path: Path, fmt: str) -> dict:
    from gesturecli.ingest.pipeline import read_inputs

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            streams = read_inputs([(path, fmt)])
        except InputError as exc:  # still show what the file holds
            return {"streams": [], "columns": _columns(path, fmt), "calibration": "",
                    "warnings": [str(w.message) for w in caught], "error": str(exc)}
    out = []
    for s in streams:
        rate, duration = _rate(np.asarray(s.time, dtype=float))
        row = {"name": s.name, "samples": len(s), "rate_hz": rate, "duration_s": duration,
               "time_source": getattr(s, "info", {}).get("time_source", "")}
        if getattr(s, "info", {}).get("skipped_frames"):
            row["calibration_frames"] = s.info["skipped_frames"]
        out.append(row)
    calibration = _calibration(streams, fmt, out)
    return {"streams": out, "columns": _columns(path, fmt), "calibration": calibration,
            "warnings": [str(w.message) for w in caught]}


def _calibration(streams: list, fmt: str, rows: list[dict]) -> str:
    """The calibration ingest uses by default on these streams (:func:`~.pipeline._calibration_mode`'s choice)."""
    from gesturecli.ingest.pipeline import DEFAULT_CALIBRATION_FRAMES, IngestOptions, _calibration_mode

    if fmt == "joint-csv" or not streams or not hasattr(streams[0], "quat"):
        return "none (encoder angles)"
    mode = _calibration_mode({s.name: s for s in streams}, IngestOptions())
    if mode == "rest":
        calibration = "rest pose, arms lowered (BVH hierarchy)"
    elif mode == "file":
        calibration = ("the file's own segment frames (MVN's calibration, no re-zeroing); --calibration "
                       "first-frames, tpose, npose or FILE to re-zero")
    else:
        rate = rows[0]["rate_hz"] if rows else None
        span = f" ({DEFAULT_CALIBRATION_FRAMES / rate:.3g} s)" if rate else ""
        calibration = f"first {DEFAULT_CALIBRATION_FRAMES} frames{span} (or --calibration FILE)"
    skipped = sorted({r["calibration_frames"] for r in rows if "calibration_frames" in r})
    if skipped:
        calibration += f"; calibration frames in the file, not in the take: {', '.join(skipped)}"
    return calibration


def _sensor_map(path: Path) -> dict:
    """An OpenSense sensor map: its trial prefix and sensors (``--sensor-map``)."""
    from gesturecli.ingest.opensense import read_sensor_map

    m = read_sensor_map(path)
    return {"path": str(path), "format": "opensense sensor map (--sensor-map)", "trial_prefix": m.trial_prefix,
            "sensors": [{"sensor": k, "body": v} for k, v in m.entries.items()]}
