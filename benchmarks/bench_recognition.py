"""Recognition check benchmark: acceptance of genuine demonstrations, refusal of other gestures.

Rates of the calibrated threshold (``gesturecli.recognition.recognition_threshold``) against the
threshold it replaced, ``L_ref - D 25^2 / 2`` (L_ref the mean L of the model's own training
demonstrations), on the same models in the same run:

* the ten sample gestures (``make demo``'s update chains: fit on demonstration 1 with seed 1,
  update with demonstrations 2..6, update seed i): genuine next demonstrations accepted, other
  gestures' demonstrations (held-back ones included) refused by the final models, held-back
  demonstrations top-1 among the final models. Needs the ingested demonstrations in out/
  (``make demo``, or only its ingest targets); skipped otherwise.
* the KUKA LWR recording of ../shared/realdata (read with rosbags here: ingest keeps the robot's
  16 joints, not the arm's 7): its 24 s of motion cut at the speed minima into distinct motions.
  It holds no repetitions, so a motion's "genuine next demonstration" is the same motion cut again
  with both ends moved by up to 0.15 s (what a segmentation of a real repetition varies); the
  others are the other motions.
* the cost of one threshold's calibration on the start-up bench's updated model (bench_startup.py:
  fit on two synthetic demonstrations, direct update with a third), first call in a fresh
  process and warm, against the calibration as it was before the grid (GMR and eigh at every
  warped time, kept in tests/calibration_reference.py), runs alternating, BLAS on one thread.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
KUKA = ROOT.parent / "shared" / "realdata" / "jointstate" / "kuka_honeypot_test.bag"


def old_threshold(model) -> float:
    """The threshold before issue 13: ``L_ref - D s^2 / 2`` with s = 25."""
    return float(np.mean(model.reference_log_likelihoods)) - 0.5 * model.gmm.n_dims * 25.0**2


def sample_gesture_rows(out: Path) -> list[dict]:
    from gesturecli import evaluate, storage

    folders = sorted(p for p in out.glob("[0-9][0-9]-*") if (p / "demo-6.h5").exists())
    if not folders:
        print(f"  skipped: no ingested sample gestures in {out} (make demo)", file=sys.stderr)
        return []
    groups = {p.name: [storage.read_demonstration(p / f"demo-{i}.h5") for i in range(1, 7)] for p in folders}
    held = {p.name: storage.read_demonstration(p / "heldback.h5") for p in folders if (p / "heldback.h5").exists()}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ours = evaluate.recognition_study(groups, held)
        theirs = evaluate.recognition_study(groups, held, threshold=old_threshold)
    rows = []
    for m in ("direct", "generative"):
        n_gen, n_oth = len(ours.genuine[m]), len(ours.others[m])
        for what, fn, n in (("genuine next demonstration accepted", "acceptance", n_gen),
                            ("other gestures refused by the final models", "refusal", n_oth),
                            ("held-back top-1 among the final models", "top1", len(held)),
                            ("held-back accepted by its own final model", "heldback_accepted", len(held))):
            rows.append({
                "benchmark": f"sample gestures ({len(groups)}), {m} chains: {what} (of {n})",
                "ours": 100.0 * getattr(ours, fn)(m),
                "alternative": "threshold L_ref - D 25^2/2 (before)",
                "theirs": 100.0 * getattr(theirs, fn)(m),
                "unit": "%",
                "higher_is_better": True,
            })
    return rows


def kuka_motions(path: Path, jitter: float, seed: int = 0):
    """The recording's motions (cut at speed minima) and a re-cut of each, as Demonstrations."""
    from rosbags.highlevel import AnyReader
    from scipy.signal import find_peaks

    from gesturecli.demonstration import Demonstration

    with AnyReader([path]) as reader:
        conns = [c for c in reader.connections if c.topic == "/joint_states"]
        stamps, pos, names = [], [], None
        for c, t, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, c.msgtype)
            stamps.append(t * 1e-9)
            pos.append(np.asarray(msg.position, dtype=float))
            names = tuple(msg.name)
    t = np.asarray(stamps) - stamps[0]
    q = np.vstack(pos)
    speed = np.linalg.norm(np.diff(q, axis=0), axis=1) / np.diff(t)
    speed = np.convolve(speed, np.ones(15) / 15, mode="same")
    moving = np.flatnonzero(speed > 0.05)
    lo, hi = moving[0], moving[-1]
    cuts, _ = find_peaks(-speed[lo:hi], prominence=0.3, distance=50)
    bounds = [lo, *(lo + cuts), hi]
    rate = 1.0 / np.median(np.diff(t))
    rng = np.random.default_rng(seed)

    def demo(a: int, b: int, label: str) -> Demonstration:
        return Demonstration(time=t[a:b + 1] - t[a], angles=q[a:b + 1], joint_names=names,
                             recorded=np.ones(len(names), dtype=bool), gesture=label,
                             source=f"{path.name}[{t[a]:.2f}:{t[b]:.2f}]")

    motions, recuts = {}, {}
    for i, (a, b) in enumerate(zip(bounds[:-1], bounds[1:])):
        label = f"motion-{i + 1}"
        motions[label] = demo(a, b, label)
        da, db = (rng.uniform(-jitter, jitter, 2) * rate).astype(int)
        recuts[label] = demo(max(a + da, 0), min(b + db, len(t) - 1), label)
    return motions, recuts


def kuka_rows(path: Path) -> list[dict]:
    from gesturecli.model import fit_model
    from gesturecli.recognition import recognition_threshold, score

    if not path.exists():
        print(f"  skipped: {path} not found", file=sys.stderr)
        return []
    motions, recuts = kuka_motions(path, jitter=0.15)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        models = {g: fit_model([d], seed=1, gesture=g) for g, d in motions.items()}
    rows = []
    for name, thr_of in (("ours", recognition_threshold), ("theirs", old_threshold)):
        acc, ref = [], []
        for g, m in models.items():
            thr = thr_of(m)
            acc.append(score(g, m, recuts[g], thr).recognised)  # the recognition rule (both parts, or L for theirs)
            ref.extend(not score(g, m, d, thr).recognised for g2, d in motions.items() if g2 != g)
        rows.append((name, 100.0 * np.mean(acc), 100.0 * np.mean(ref), len(acc), len(ref)))
    (_, a_ours, r_ours, n_a, n_r), (_, a_theirs, r_theirs, _, _) = rows
    common = {"alternative": "threshold L_ref - D 25^2/2 (before)", "unit": "%", "higher_is_better": True}
    return [
        {"benchmark": f"KUKA LWR, {len(models)} motions (one-demonstration models): re-cut motion "
                      f"accepted (of {n_a})", "ours": a_ours, "theirs": a_theirs, **common},
        {"benchmark": f"KUKA LWR, {len(models)} motions (one-demonstration models): other motions "
                      f"refused (of {n_r})", "ours": r_ours, "theirs": r_theirs, **common},
    ]


_CALIBRATION_CHILD = """
import sys, time
sys.path.insert(0, {tests!r})
import numpy as np
from gesturecli import storage
from gesturecli.recognition import RepetitionSpread, predicted_repetition_log_likelihoods
from calibration_reference import straightforward_repetition_log_likelihoods
fn = predicted_repetition_log_likelihoods if sys.argv[1] == "grid" else straightforward_repetition_log_likelihoods
model = storage.read_model(sys.argv[2])
spread = RepetitionSpread().for_model(model.n_demonstrations)
first = "numpy.random" not in sys.modules
times = []
for _ in range(11):
    t0 = time.perf_counter()
    fn(model, 200, spread, seed=model.seed)
    times.append(time.perf_counter() - t0)
print(times[0], sorted(times[1:])[5], first)
"""


def calibration_rows(quick: bool) -> list[dict]:
    import os
    import statistics
    import subprocess
    import tempfile
    from dataclasses import replace

    from synthetic import synthetic_demonstration

    from gesturecli import storage
    from gesturecli.incremental import update_model
    from gesturecli.model import fit_model

    demos = [replace(synthetic_demonstration(2, seed=s, n_samples=100), gesture="g") for s in range(3)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model, _ = update_model(fit_model(demos[:2], gesture="a", seed=0), demos[2], force=True)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "model.h5"
        storage.write_model(model, path)
        env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
        env.update(OPENBLAS_NUM_THREADS="1", PYTHONPYCACHEPREFIX=str(Path(tmp) / "pycache"))
        script = _CALIBRATION_CHILD.format(tests=str(ROOT / "tests"))
        runs: dict[str, list[tuple[float, float]]] = {"grid": [], "every": []}
        for i in range(1 + (3 if quick else 9)):
            for kind, got in runs.items():
                out = subprocess.run([sys.executable, "-c", script, kind, str(path)], env=env, check=True,
                                     capture_output=True, text=True).stdout.split()
                if i:  # the first round fills the bytecode cache
                    got.append((float(out[0]), float(out[1])))
    q, k = model.gmm.n_dims - 1, model.gmm.n_components
    what = f"one threshold's calibration (q = {q}, K = {k}, T = {model.steps}, 200 repetitions)"
    other = "GMR and eigh at every warped time (the calibration before the grid)"
    med = {kind: [statistics.median(r[j] for r in got) for j in (0, 1)] for kind, got in runs.items()}
    note = "median of alternating fresh processes; BLAS on one thread"
    return [
        {"benchmark": f"{what}: first call in a fresh process (numpy.random's import included)",
         "ours": med["grid"][0], "alternative": other, "theirs": med["every"][0], "unit": "s", "note": note},
        {"benchmark": f"{what}: warm", "ours": med["grid"][1], "alternative": other,
         "theirs": med["every"][1], "unit": "s", "note": note},
    ]


def run(quick: bool) -> list[dict]:
    return sample_gesture_rows(ROOT / "out") + kuka_rows(KUKA) + calibration_rows(quick)


if __name__ == "__main__":
    for row in run(quick=False):
        print(f"{row['benchmark']}: ours {row['ours']:.4g} {row['unit']}, before {row['theirs']:.4g}")
