"""What a recording holds before ingesting it (``gesturecli inspect``).

For a bag: every topic with its message type, count, rate and duration, and
whether ingest can read it (:mod:`.bagtopics`). For an export (MT Manager, MVNX,
Xsens DOT, BVH, CSV): its streams (sensors, segments or joints) as the reader
sees them, the file's columns, the rate, duration and the calibration frames
ingest would use. What each format shows comes from its reader in
:mod:`.registry` (``describe``).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from gesturecli.errors import InputError
from gesturecli.ingest import registry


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
    path = Path(path)
    if path.suffix.lower() == ".xml" and path.is_file():
        return _sensor_map(path)
    reader = registry.get(registry.detect(path))
    if not reader.lists_streams:
        return {"path": str(path), "format": reader.name, **reader.describe(path)}
    return {"path": str(path), "format": reader.name, **_export(path, reader)}


def _rate(times: np.ndarray) -> tuple[float | None, float]:
    from gesturecli.ingest.joint_angles import nominal_step

    if times.size < 2:
        return None, 0.0
    step = nominal_step(times)
    return (1.0 / step if step > 0 else None), float(times[-1] - times[0])


def _export(path: Path, reader: registry.Reader) -> dict:
    """An export's streams as ingest reads them, what the reader describes (its columns), the calibration."""
    from gesturecli.ingest.pipeline import read_inputs

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            streams = read_inputs([(path, reader.name)])
        except InputError as exc:  # still show what the file holds
            return {"streams": [], **reader.describe(path), "calibration": "",
                    "warnings": [str(w.message) for w in caught], "error": str(exc)}
    out = []
    for s in streams:
        rate, duration = _rate(np.asarray(s.time, dtype=float))
        row = {"name": s.name, "samples": len(s), "rate_hz": rate, "duration_s": duration,
               "time_source": getattr(s, "info", {}).get("time_source", "")}
        if getattr(s, "info", {}).get("skipped_frames"):
            row["calibration_frames"] = s.info["skipped_frames"]
        out.append(row)
    calibration = _calibration(streams, out)
    return {"streams": out, **reader.describe(path), "calibration": calibration,
            "warnings": [str(w.message) for w in caught]}


def _calibration(streams: list, rows: list[dict]) -> str:
    """The calibration ingest uses by default on these streams (:func:`~.orientations.calibration_mode`'s choice)."""
    from gesturecli.ingest.pipeline import DEFAULT_CALIBRATION_FRAMES, IngestOptions, calibration_mode

    if not streams or not hasattr(streams[0], "quat"):  # joint streams (joint CSV)
        return "none (encoder angles)"
    mode = calibration_mode({s.name: s for s in streams}, IngestOptions())
    if mode == "rest":
        calibration = "rest pose, arms lowered (BVH hierarchy)"
    elif mode == "file":
        calibration = ("the file's own segment frames (MVN's calibration, no re-zeroing); --calibration "
                       "first-frames, tpose, npose or FILE to re-zero")
    elif mode in ("tpose", "npose"):
        calibration = (f"the file's {mode} frame, limbs lowered (its segment frames are ISB's, zero palms "
                       "forward); --calibration file, first-frames or FILE otherwise")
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
