"""How the paper's experiment scales: the protocol's cost against its four sizes.

The evaluation protocol (paper 3.3, ``gesturecli evaluate protocol``) fits model 1 on the first
demonstration of each gesture, then builds models 2..n with each method (batch refits, direct and
generative updates). Its cost depends on four sizes: the number of gestures G, the demonstrations
per gesture n, the points per demonstration T and the number of joints. Each is varied in turn
around the paper's set-up (G = 10, n = 6, T = 100, 16 joints) on synthetic demonstrations; the
others stay at a small base (G = 2, n = 6, T = 100, 16 joints) so the benchmark stays short.

Rows compare the largest size with the smallest of each sweep against the linear extrapolation
(ratio 1: linear growth; above 1: better than linear). ``markdown()`` gives the whole table for
docs/scaling.md and docs/benchmarks.md.
"""

from __future__ import annotations

import sys
import time
import warnings

from synthetic import synthetic_demonstration

from gesturecli.evaluate import run_protocols
from gesturecli.joints import ROBOT_JOINTS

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


def protocol_seconds(gestures: int, demos: int, steps: int, joints: int, repeat: int = 3) -> dict:
    """Best wall time of the three-method protocol and of its batch-only version."""
    from gesturecli.evaluate import ProtocolSettings

    names = _joint_names(joints)
    groups = {
        f"g{g}": [synthetic_demonstration(g, seed=10 * g + i, n_samples=int(1.5 * steps),
                                          joint_names=names) for i in range(demos)]
        for g in range(gestures)
    }
    settings = ProtocolSettings(steps=steps, seed=1)
    out = {}
    for label, methods in (("all", ("batch", "direct", "generative")), ("batch", ("batch",))):
        best = float("inf")
        for _ in range(repeat):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                t0 = time.perf_counter()
                summary = run_protocols(groups, methods, settings)
                best = min(best, time.perf_counter() - t0)
        out[label] = best
        if label == "all":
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
                measured[key] = protocol_seconds(**point)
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
    return rows


def markdown() -> str:
    """The sweep table, for docs/benchmarks.md (docs/scaling.md explains it)."""
    if not _TABLE:
        return ""
    lines = ["## Scaling of the protocol", "",
             "Wall time of `evaluate protocol` (best of 3, one process, synthetic demonstrations) when "
             "one size varies and the others stay at gestures 2, demonstrations 6, T 100, 16 joints. "
             "'3 methods' is batch + direct + generative; D and K are those BIC and PCA chose for "
             "model 1 of the first gesture. Written by `benchmarks/bench_scaling.py`; see "
             "[scaling](scaling.md).", "",
             "| varied | gestures | demonstrations | T | joints | D | K | 3 methods (s) | batch only (s) |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in _TABLE:
        lines.append(f"| {r['sweep']} | {r['gestures']} | {r['demos']} | {r['steps']} | {r['joints']} | "
                     f"{r['D']} | {r['K']} | {r['all']:.3f} | {r['batch']:.3f} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    for row in run(quick="--quick" in sys.argv):
        print(row)
    print(markdown())
