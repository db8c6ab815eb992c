"""Kinesthetic joint logs -> joint angles: the encoders' names resolved (:mod:`.jointnames`), cleaned,
aligned on one clock, a log that never moves refused; the joints not in the log unrecorded.
"""

from __future__ import annotations

import json

import numpy as np

from gesturecli.errors import DataError
from gesturecli.ingest import datachecks
from gesturecli.ingest import joint_angles as kin
from gesturecli.ingest.finish import check_clocks, coarsening, finish_demonstration, warn_gaps, warn_short_overlap
from gesturecli.ingest.options import IngestOptions, IngestResult
from gesturecli.ingest.skeleton import Skeleton
from gesturecli.ingest.streams import clean_joint_stream
from gesturecli.joints import ROBOT_JOINTS


def ingest_joints(streams: list, formats, skel: Skeleton, opts: IngestOptions) -> IngestResult:
    """Kinesthetic joint logs -> the demonstration: names resolved, cleaned, on one clock, finished by
    :func:`~.finish.finish_demonstration`; a log that never moves is refused."""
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
    warn_short_overlap([by_joint[j] for j in order], time)
    warn_gaps(gaps)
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
    return finish_demonstration(time, angles, names, recorded, "kinesthetic", sources, meta, opts, rate, gaps, {},
                   meta["calibration"], len(formats))


def _decimated_rate(streams: list) -> float | None:
    """The clock of joint streams decimated while read (:func:`coarsening`); None: the native rate."""
    if all(s.info.get("native") is None for s in streams):
        return None
    step = min(kin.stream_step(s) for s in streams)
    span = min(float(s.time[-1]) for s in streams) - max(float(s.time[0]) for s in streams)
    n = int(np.floor(span / step + 1e-3)) + 1 if step > 0 else 0
    every = coarsening(streams, n)
    return 1.0 / (step * every) if every > 1 else None
