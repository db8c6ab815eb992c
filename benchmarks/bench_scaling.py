"""How the paper's experiment scales: the protocol's cost against its four sizes.

The evaluation protocol (paper 3.3, ``gesturecli evaluate protocol``) fits model 1 on the first
demonstration of each gesture, then builds models 2..n with each method (batch refits, direct and
generative updates). Its cost depends on four sizes: the number of gestures G, the demonstrations
per gesture n, the points per demonstration T and the number of joints. Each is varied in turn
around the paper's set-up (G = 10, n = 6, T = 100, 16 joints) on synthetic demonstrations; the
others stay at a small base (G = 2, n = 6, T = 100, 16 joints) so the benchmark stays short.

Rows compare the largest size with the smallest of each sweep against the linear extrapolation
(ratio 1: linear growth; above 1: better than linear), and the gestures sweep's largest point on
every core (``--jobs``) with one process. ``markdown()`` gives the whole table for
docs/scaling.md and docs/benchmarks.md.
"""

from __future__ import annotations

import sys
import time
import warnings

from synthetic import synthetic_demonstration

from gesturecli.evaluate import run_protocols
from gesturecli.joints import ROBOT_JOINTS
from gesturecli.parallel import available_cores

BASE = {"gestures": 2, "demos": 6, "steps": 100, "joints": 16}
SWEEPS = {
    "gestures": (1, 2, 4, 8),
    "demos": (2, 4, 6, 10),
    "steps": (50, 100, 200, 400),
    "joints": (4, 8, 16, 32),
}
QUICK_SWEEPS = {k: v[:3] for k, v in SWEEPS.items()}
_TABLE: list[dict] = []


def _joint_names(n: int) -> tuple[str, ...]:
    return ROBOT_JOINTS[:n] if n <= len(ROBOT_JOINTS) else tuple(f"joint_{i}" for i in range(n))


def protocol_seconds(gestures: int, demos: int, steps: int, joints: int, jobs: int = 1) -> dict:
    """Wall time of one three-method protocol run, and its split by method (one process per gesture).

    ``jobs`` > 1 also times the same run with that many gestures at a time (``--jobs``).
    """
    from gesturecli.evaluate import ProtocolSettings

    names = _joint_names(joints)
    groups = {
        f"g{g}": [synthetic_demonstration(g, seed=10 * g + i, n_samples=int(1.5 * steps),
                                          joint_names=names) for i in range(demos)]
        for g in range(gestures)
    }
    settings = ProtocolSettings(steps=steps, seed=1)
    out = {}
    for label, n_jobs in (("all", 1), ("parallel", jobs)):
        if label == "parallel" and jobs <= 1:
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            t0 = time.perf_counter()
            summary = run_protocols(groups, ("batch", "direct", "generative"), settings, jobs=n_jobs)
            out[label] = time.perf_counter() - t0
        if label == "all":
            timings = summary.timings()
            out["model1"] = timings["batch"]["model1_seconds"]
            out.update({m: timings[m]["update_seconds"] for m in ("batch", "direct", "generative")})
            r = next(iter(summary.results.values()))
            out["K"], out["D"] = r.n_components, r.latent_dims + 1
    return out


def run(quick: bool = False) -> list[dict]:
    sweeps = QUICK_SWEEPS if quick else SWEEPS
    table, measured = [], {}
    for size, values in sweeps.items():
        for v in values:
            point = {**BASE, size: v}
            key = tuple(point.values())
            if key not in measured:  # the base point is in every sweep: measure it once
                jobs = available_cores() if size == "gestures" and v > 1 else 1
                measured[key] = protocol_seconds(**point, jobs=jobs)
            table.append({"sweep": size, "value": v, **point, **measured[key]})
    _TABLE[:] = table
    rows = []
    for size, values in sweeps.items():
        first = next(r for r in table if r["sweep"] == size and r["value"] == values[0])
        last = next(r for r in table if r["sweep"] == size and r["value"] == values[-1])
        factor = values[-1] / values[0]
        rows.append({
            "benchmark": f"protocol (3 methods), {size} {values[0]} -> {values[-1]} (x{factor:g})",
            "ours": last["all"],
            "alternative": f"linear growth from {size} = {values[0]} ({first['all']:.3f} s x {factor:g})",
            "theirs": first["all"] * factor,
            "unit": "s",
            "higher_is_better": False,
            "note": "other sizes: " + ", ".join(f"{k} {v}" for k, v in BASE.items() if k != size),
        })
    last = max((r for r in table if r["sweep"] == "gestures" and "parallel" in r), key=lambda r: r["value"],
               default=None)
    if last is not None:
        rows.append({
            "benchmark": f"protocol (3 methods), {last['value']} gestures, --jobs {available_cores()}",
            "ours": last["parallel"], "alternative": "--jobs 1 (one process)", "theirs": last["all"],
            "unit": "s", "higher_is_better": False,
            "note": "gestures in worker processes; results identical",
        })
    return rows


def markdown() -> str:
    """The sweep table, for docs/benchmarks.md (docs/scaling.md explains it)."""
    if not _TABLE:
        return ""
    lines = ["## Scaling of the protocol", "",
             "Wall time of `evaluate protocol` (one run, synthetic demonstrations, default settings: "
             "BIC over K = 1..10, 10 k-means starts) when one size varies and the others stay at "
             "gestures 2, demonstrations 6, T 100, 16 joints, and its split: the model-1 fits (BIC), "
             "the batch refits, the direct and the generative updates (summed over gestures). "
             f"'--jobs {available_cores()}': the same run with the gestures in parallel. D and K are "
             "those PCA and BIC chose for model 1 of the first gesture. Written by "
             "`benchmarks/bench_scaling.py`; see [scaling](scaling.md).", "",
             f"| varied | gestures | demonstrations | T | joints | D | K | total (s) | "
             f"--jobs {available_cores()} (s) | model 1 (s) | batch (s) | direct (s) | generative (s) |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in _TABLE:
        par = f"{r['parallel']:.2f}" if "parallel" in r and r["sweep"] == "gestures" else ""
        lines.append(f"| {r['sweep']} | {r['gestures']} | {r['demos']} | {r['steps']} | {r['joints']} | "
                     f"{r['D']} | {r['K']} | {r['all']:.2f} | {par} | {r['model1']:.2f} | "
                     f"{r['batch']:.2f} | {r['direct']:.3f} | {r['generative']:.3f} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    for row in run(quick="--quick" in sys.argv):
        print(row)
    print(markdown())
