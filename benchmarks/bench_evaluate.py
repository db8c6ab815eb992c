"""Evaluation protocol benchmark: time of the incremental updates against batch retraining.

The paper (3.3) notes that batch and incremental training take about the same time on its data
(under 1 s in Matlab). Here each method's models 2..n of the protocol are timed in the same run;
the alternative is the batch retraining on all k demonstrations at each step (see
benchmarks/README.md for the row format).
"""

from __future__ import annotations

import statistics
import sys
import warnings

from synthetic import synthetic_demonstration

from gesturecli.evaluate import run_protocol


def bench_protocol(n_demos: int, repeat: int, gestures=(0, 2, 3)) -> list[dict]:
    """Median over repeats and gestures of the summed update time of each method."""
    times = {m: [] for m in ("batch", "direct", "generative")}
    for g in gestures:
        demos = [synthetic_demonstration(g, seed=10 + s, n_samples=150) for s in range(n_demos)]
        for rep in range(repeat + 1):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                r = run_protocol(demos, seed=rep)
            if rep == 0:  # warm-up
                continue
            for m in times:
                times[m].append(r.update_seconds(m))
    batch = statistics.median(times["batch"])
    rows = []
    for m in ("direct", "generative"):
        rows.append({
            "benchmark": f"protocol models 2..{n_demos}, {m} update (T=100, 16 joints, {len(gestures)} gestures)",
            "ours": statistics.median(times[m]),
            "alternative": f"batch refit on demos 1..k (same run), {n_demos - 1} refits",
            "theirs": batch,
            "unit": "s",
            "higher_is_better": False,
            "note": "sum of the updates of one gesture's protocol; fixed latent space and K",
        })
    return rows


def run(quick: bool = False) -> list[dict]:
    return bench_protocol(4 if quick else 6, 2 if quick else 5)


if __name__ == "__main__":
    for row in run(quick="--quick" in sys.argv):
        print(row)
