"""The incremental promise, measured: the k-th update against a batch refit on k demonstrations.

The paper's argument for incremental learning (2.5, 3.3) is that a model can be refined without
keeping past demonstrations, at a cost that does not grow with their number. This benchmark
builds one chain of k = 1..K_MAX synthetic demonstrations of one gesture and times, at each k:

* the k-th direct update (2.5.1) of the model built from demonstrations 1..k-1;
* the k-th generative update (2.5.2), same chain of demonstrations;
* a batch refit (2.3) on demonstrations 1..k in model 1's latent space with its K (what the
  evaluation protocol calls "batch"), at a subset of k (it is the expensive one);
* the size of the model file after the k-th direct update (it holds no demonstration, only the
  parameters and one history row per update).

Rows compare the update at the largest k with the batch refit at the same k, and the update's
cost at the end of the chain with its cost at the start (flatness; those 20 updates are timed
again after the chain, early and late k alternating, so that both see the same load).
``markdown()`` gives the table per k and the figure ``docs/figures/incremental-cost.png`` for
docs/benchmarks.md.
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path

from synthetic import synthetic_demonstration

from gesturecli import storage
from gesturecli.incremental import update_model
from gesturecli.model import fit_model, fit_model_in_latent
from gesturecli.recognition import calibrated

HERE = Path(__file__).resolve().parent
FIGURE = HERE.parent / "docs" / "figures" / "incremental-cost.png"
GESTURE = 2
#: Filled by run(): one dict per k, for markdown().
_TABLE: list[dict] = []


def _batch_ks(k_max: int) -> list[int]:
    """The k at which the batch refit is timed (every k would dominate the benchmark's time)."""
    ks = [2, 3, 5, 10, 20, 30, 50, 75, 100, 150, 200]
    return [k for k in ks if k <= k_max] + ([k_max] if k_max not in ks else [])


def _timed(fn, repeat: int = 3):
    """``fn()``'s result and its best wall time over ``repeat`` calls (the functions are pure)."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return out, best


def _flat_ks(k_max: int) -> tuple[range, range]:
    """The first and the last ten updates, whose costs the flatness rows compare."""
    return range(2, 12), range(k_max - 9, k_max + 1)


def measure(k_max: int) -> tuple[list[dict], dict]:
    """One chain of ``k_max`` demonstrations; per-k update and batch times and file sizes.

    Also returns the updates of the first and last ten k as calls (method, k) -> update, to be
    timed again side by side (:func:`interleaved`).
    """
    demos = [synthetic_demonstration(GESTURE, seed=100 + i, n_samples=150) for i in range(k_max)]
    table: list[dict] = []
    with warnings.catch_warnings(), tempfile.TemporaryDirectory() as tmp:
        warnings.simplefilter("ignore")
        path = Path(tmp) / "m.h5"
        model1, t1 = _timed(lambda: fit_model(demos[:1], seed=0))
        storage.write_model(calibrated(model1), path)  # as gesturecli fit writes it
        table.append({"k": 1, "direct": None, "generative": None, "batch": t1,
                      "bytes": path.stat().st_size, "iter_direct": None, "iter_generative": None,
                      "points_direct": None, "points_generative": None})
        direct, generative = model1, model1
        batch_ks = set(_batch_ks(k_max))
        replays: dict = {}
        flat = set().union(*_flat_ks(k_max))
        for k in range(2, k_max + 1):
            demo = demos[k - 1]
            calls = {"direct": lambda d=direct, x=demo: update_model(d, x, "direct", force=True),
                     "generative": lambda g=generative, x=demo, s=k: update_model(
                         g, x, "generative", seed=s, force=True)}
            if k in flat:
                replays.update({(method, k): fn for method, fn in calls.items()})
            (direct, rep_dir), t_dir = _timed(calls["direct"])
            (generative, rep_gen), t_gen = _timed(calls["generative"])
            t_batch = None
            if k in batch_ks:
                _, t_batch = _timed(lambda kk=k: fit_model_in_latent(
                    demos[:kk], model1.latent, model1.n_components, seed=0))
            storage.write_model(calibrated(direct), path)  # as gesturecli update writes it
            table.append({"k": k, "direct": t_dir, "generative": t_gen, "batch": t_batch,
                          "bytes": path.stat().st_size, "iter_direct": rep_dir.n_iter,
                          "iter_generative": rep_gen.n_iter, "points_direct": direct.steps,
                          "points_generative": (rep_gen.n_generated + rep_gen.n_copies) * generative.steps})
    return table, replays


def interleaved(replays: dict, rounds: int = 3) -> dict:
    """Best time of each replayed update over ``rounds`` passes, the first and last k alternating.

    Timed in one stretch, early and late updates share the machine's load of the moment, which a
    chain of 100 updates timed one after the other does not (the machine is shared).
    """
    best = dict.fromkeys(replays, float("inf"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for r in range(rounds):
            order = sorted(replays, key=lambda mk: (mk[1] % 10, mk[1]))  # 2, 92, 3, 93, ...
            for key in order if r % 2 == 0 else order[::-1]:
                best[key] = min(best[key], _timed(replays[key], repeat=1)[1])
    return best


def _median(table: list[dict], key: str, ks: range) -> float:
    return statistics.median(r[key] for r in table if r["k"] in ks and r[key] is not None)


def run(quick: bool = False) -> list[dict]:
    k_max = 30 if quick else 100
    table, replays = measure(k_max)
    _TABLE[:] = table
    last = table[-1]
    head, tail = _flat_ks(k_max)
    again = interleaved(replays)
    rows = []
    for method in ("direct", "generative"):
        rows.append({
            "benchmark": f"{method} update, the {k_max}th demonstration (T=100, 16 joints)",
            "ours": 1000 * last[method],
            "alternative": f"batch refit on all {k_max} demonstrations (same run)",
            "theirs": 1000 * last["batch"],
            "unit": "ms",
            "higher_is_better": False,
            "note": "model 1's latent space and K; the update sees only the new demonstration",
        })
        rows.append({
            "benchmark": f"{method} update cost, k = {tail.start}..{tail.stop - 1} (median)",
            "ours": 1000 * statistics.median(again[method, k] for k in tail),
            "alternative": f"the same update at k = {head.start}..{head.stop - 1} (median)",
            "theirs": 1000 * statistics.median(again[method, k] for k in head),
            "unit": "ms",
            "higher_is_better": False,
            "note": "ratio near 1: the cost of an update does not grow with past demonstrations; "
                    "the 20 updates timed again alternating early and late k (best of 3); "
                    f"EM iterations {_median(table, 'iter_' + method, tail):.0f} vs "
                    f"{_median(table, 'iter_' + method, head):.0f} (median) on "
                    f"{_median(table, 'points_' + method, tail):.0f} vs "
                    f"{_median(table, 'points_' + method, head):.0f} points",
        })
    rows.append({
        "benchmark": f"model file after {k_max} demonstrations (direct chain)",
        "ours": last["bytes"] / 1024,
        "alternative": f"the {k_max} resampled demonstrations a batch learner keeps (float64)",
        "theirs": k_max * 100 * 17 * 8 / 1024,
        "unit": "KiB",
        "higher_is_better": False,
        "note": f"after 1 demonstration: {table[0]['bytes'] / 1024:.1f} KiB; growth is the history "
                "(one row per update)",
    })
    _plot(table)
    return rows


def _plot(table: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_t, ax_s) = plt.subplots(1, 2, figsize=(9, 3.4), constrained_layout=True)
    for key, style in (("direct", "-"), ("generative", "--")):
        pts = [(r["k"], 1000 * r[key]) for r in table if r[key] is not None]
        ax_t.plot(*zip(*pts), style, label=f"{key} update (k-th)")
    pts = [(r["k"], 1000 * r["batch"]) for r in table if r["batch"] is not None and r["k"] > 1]
    ax_t.plot(*zip(*pts), "o-", label="batch refit on k demonstrations")
    ax_t.set_yscale("log")
    ax_t.set_xlabel("k, demonstrations seen")
    ax_t.set_ylabel("time (ms)")
    ax_t.legend(fontsize=8)
    ax_t.set_title("cost of learning the k-th demonstration", fontsize=9)
    ax_s.plot([r["k"] for r in table], [r["bytes"] / 1024 for r in table], "-", label="model file")
    ax_s.plot([r["k"] for r in table], [r["k"] * 100 * 17 * 8 / 1024 for r in table], ":",
              label="k resampled demonstrations")
    ax_s.set_xlabel("k, demonstrations seen")
    ax_s.set_ylabel("KiB")
    ax_s.legend(fontsize=8)
    ax_s.set_title("what is kept", fontsize=9)
    FIGURE.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(FIGURE, dpi=110)
    plt.close(fig)


def markdown() -> str:
    """The per-k table and the figure, for docs/benchmarks.md."""
    if not _TABLE:
        return ""
    shown = {1, 2, 3, 5, 10, 20, 30, 50, 75, 100, 150, 200, _TABLE[-1]["k"]}

    def ms(v):
        return "" if v is None else f"{1000 * v:.1f}"

    lines = ["## The incremental promise", "",
             "Time to learn the k-th demonstration of one synthetic gesture (T = 100, 16 joints; best of 3 calls): the "
             "k-th direct and generative update of one chain, against a batch refit on demonstrations "
             "1..k in model 1's latent space with its K; and the size of the model file (direct chain). "
             "The k = 1 row is the fit of model 1 (BIC over K); \"generative EM points\" is the size of "
             "the generative update's training set (n = 5 trajectories of T, one more, weighted, when "
             "n alpha < 1/2: docs/method.md). Written by `benchmarks/bench_incremental.py`.",
             "", f"![update and batch cost against k](figures/{FIGURE.name})", "",
             "| k | direct update (ms) | EM iterations | generative update (ms) | EM iterations | "
             "generative EM points | batch refit (ms) | model file (KiB) |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in _TABLE:
        if r["k"] in shown:
            lines.append(f"| {r['k']} | {ms(r['direct'])} | {r['iter_direct'] or ''} | "
                         f"{ms(r['generative'])} | {r['iter_generative'] or ''} | "
                         f"{r['points_generative'] or ''} | {ms(r['batch'])} | {r['bytes'] / 1024:.1f} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    for row in run(quick="--quick" in sys.argv):
        print(row)
    print(markdown())
