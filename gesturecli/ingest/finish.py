"""What both kinds of recording share: the clocks' and gaps' warnings, the clock of streams decimated
while read, and the finish (``--start``/``--end``, ``--trim-still``, resampling to ``--steps``).
"""

from __future__ import annotations

import warnings

import numpy as np

from gesturecli.demonstration import Demonstration, resample, span_frames
from gesturecli.ingest import datachecks
from gesturecli.ingest import joint_angles as kin
from gesturecli.ingest.options import MAX_PLAUSIBLE_RATE, IngestOptions, IngestResult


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


def warn_gaps(gaps: list) -> None:
    """Warn of the gaps bridged by interpolation: how many, and the longest (stream and place)."""
    if gaps:
        longest = max(gaps, key=lambda g: g.duration)
        warnings.warn(f"bridged {len(gaps)} gap(s) by interpolation; longest "
                      f"{longest.duration:.3g} s in {longest.stream} after {longest.place}", stacklevel=3)


def warn_short_overlap(streams: list, grid: np.ndarray) -> None:
    """Warn when the span all streams share is much shorter than the longest stream."""
    longest = max(float(s.time[-1] - s.time[0]) for s in streams)
    kept = float(grid[-1] - grid[0])
    if kept < 0.9 * longest:
        late = max(streams, key=lambda s: float(s.time[0]))
        early = min(streams, key=lambda s: float(s.time[-1]))
        warnings.warn(f"the streams cover different spans: the common clock keeps {kept:.3g} s of the "
                      f"longest stream's {longest:.3g} s ({late.label} starts last, {early.label} ends "
                      "first)", stacklevel=3)


def coarsening(streams, n: int) -> int:
    """Native steps in one step of a clock of ``n`` native steps put on streams decimated while read.

    ``ceil(n / kept)`` with ``kept`` the samples of the longest decimated stream, so the clock
    is as coarse as they are; 1 when none is decimated or they hold ``n`` samples.
    """
    kept = [len(s) for s in streams if s.info.get("native") is not None]
    return -(-n // max(kept)) if kept and n > max(kept) else 1


def finish_demonstration(time, angles, names, recorded, modality, sources, meta, opts: IngestOptions,
                         rate: float, gaps, gimbal, calibration, n_inputs,
                         heading: str = "none (encoder angles)") -> IngestResult:
    """What both kinds of recording end with: ``--start``/``--end``, ``--trim-still``, resampling to
    ``--steps``, the metadata, and the :class:`~.options.IngestResult` of joint angles (T, n_joints)."""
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
