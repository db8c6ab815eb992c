"""The paper's experiment written the obvious way, as the alternative of the "paper experiment" row.

What it covers, precisely:

* **reading**: every bag recording of the ten sample gestures (``1-imu``, ``5-joints``: ROS 2
  MCAP; ``3-imu.bag``, ``4-joints.bag``, ``6-joints.bag``: ROS 1) read and deserialised with
  rosbags' ``AnyReader`` into numpy arrays (stamps and quaternions, or stamps and joint
  positions), and the MT Manager text exports (``2-xsens``) with ``numpy.loadtxt``. This is a
  lower bound of an ingest: it does not align, calibrate, compute joint angles or resample (no
  library does that for these formats); the modelling below uses the demonstrations gesturecli's
  ingest made of the same files.
* **batch models**: scikit-learn's ``GaussianMixture`` (full covariances) for every batch fit:
  model 1 by BIC over the same range as gesturecli (K = 1..kmax, skipping the K with more
  parameters than points and widening while the largest K is best), and the batch refits on
  demonstrations 1..k with model 1's K; the same ``n_init``, ``tol``, ``max_iter`` and seed, and
  the same regulariser (gesturecli's ``reg_fraction`` x the variance of demonstration 1's
  datapoints per dimension: the data are divided by that standard deviation, where the
  regulariser is the scalar ``reg_fraction``, which is the same model). Their scores -L are
  scikit-learn's ``score`` (minus the scaling's log-determinant).
* **what has no library equivalent** stays gesturecli's: resampling, the PCA latent space
  (``gesturecli.latent``, a few microseconds), completing the kinesthetic demonstrations from
  model 1, and the incremental methods (direct, generative: ``gesturecli.incremental``, which
  scikit-learn has not), started from model 1 as scikit-learn fitted it.

One process, gestures one after the other, with one thread per BLAS and OpenMP pool
(``threadpoolctl``): on the shared 2-core machine scikit-learn's OpenMP threads made one fit with
``n_init=10`` about 30x slower (13.9 s against 0.54 s, measured 2026-12-16 under load), so the
reference is given its best case. ``python benchmarks/reference_experiment.py`` runs it
on ``sample_data/`` and prints the times and the K chosen per gesture.
"""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SAMPLE = ROOT / "sample_data"
BAGS = ("1-imu", "3-imu.bag", "4-joints.bag", "5-joints", "6-joints.bag")


def read_bag(path: Path) -> dict[str, np.ndarray]:
    """Every message of a bag, deserialised: per topic, stamps and the message's numbers."""
    from rosbags.highlevel import AnyReader

    rows: dict[str, list] = {}
    with AnyReader([path]) as reader:
        for conn, stamp, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if hasattr(msg, "orientation"):
                q = msg.orientation
                values = (q.x, q.y, q.z, q.w)
            else:
                values = tuple(msg.position)
            rows.setdefault(conn.topic, []).append((stamp * 1e-9, *values))
    return {topic: np.asarray(r) for topic, r in rows.items()}


def read_recordings(folder: Path) -> int:
    """Read one gesture's recordings (bags with AnyReader, MT Manager text with numpy); messages read."""
    count = 0
    for name in BAGS:
        count += sum(len(a) for a in read_bag(folder / name).values())
    for txt in sorted((folder / "2-xsens").glob("MT_*.txt")):
        count += len(np.loadtxt(txt, comments="//", skiprows=13, ndmin=2))
    return count


def _sklearn_gmm(x: np.ndarray, k: int, s, reg: float):
    from sklearn.mixture import GaussianMixture

    return GaussianMixture(k, covariance_type="full", n_init=s.n_init, reg_covar=reg, tol=s.tol,
                           max_iter=s.max_iter, random_state=s.seed).fit(x)


def _n_parameters(k: int, d: int) -> int:
    return k * (d + d * (d + 1) // 2) + (k - 1)


def select_k(x: np.ndarray, s, reg: float):
    """Lowest BIC over gesturecli's range (1..kmax, supported K only, widened at the edge)."""
    limit = max(k for k in range(1, 200) if _n_parameters(k, x.shape[1]) < x.shape[0])
    best, best_bic, k = None, np.inf, 1
    while k <= min(s.kmax, limit) or (best is not None and best.n_components == k - 1 and k <= limit):
        gmm = _sklearn_gmm(x, k, s, reg)
        if gmm.bic(x) < best_bic:
            best, best_bic = gmm, gmm.bic(x)
        k += 1
    return best


def _to_model(gmm, scale: np.ndarray, latent, demo, x: np.ndarray, s):
    """scikit-learn's model 1 as a gesturecli model, for the incremental updates."""
    from gesturecli.gmm import GMM, average_log_likelihood
    from gesturecli.model import GestureModel

    ours = GMM(priors=gmm.weights_, means=gmm.means_ * scale,
               covariances=gmm.covariances_ * np.outer(scale, scale),
               cumulated_posteriors=gmm.predict_proba(x / scale).sum(axis=0))
    return GestureModel(
        joint_names=demo.joint_names, latent=latent, gmm=ours, steps=s.steps,
        mean_duration=demo.duration, n_points=x.shape[0], n_demonstrations=1, alpha=1.0,
        gesture=demo.gesture, reference_log_likelihoods=(average_log_likelihood(ours, x),),
        reg_covar=s.reg_fraction * scale**2, tol=s.tol, max_iter=s.max_iter, seed=s.seed,
        reg_fraction=s.reg_fraction, n_init=s.n_init)


def protocol(demos: list, s) -> dict:
    """The protocol (paper 3.3) on one gesture: -L of models 1..n of each method on every demonstration."""
    from gesturecli.demonstration import resample
    from gesturecli.evaluate import update_seed
    from gesturecli.gmm import average_log_likelihood
    from gesturecli.incremental import update_model
    from gesturecli.latent import fit_latent_space
    from gesturecli.model import complete_demonstration, demonstration_data, to_latent_data

    first = resample(demos[0], s.steps)
    latent = fit_latent_space(first.angles, variance=s.variance)
    x1 = to_latent_data(latent, first, s.steps)
    scale = np.sqrt(np.var(x1, axis=0))  # reg_fraction x var(x1) in these units is reg_fraction
    reg = s.reg_fraction
    gmm1 = select_k(x1 / scale, s, reg)
    model1 = _to_model(gmm1, scale, latent, demos[0], x1, s)
    data = [demonstration_data(model1, complete_demonstration(model1, d)) for d in demos]
    log_det = float(np.sum(np.log(scale)))
    nll = {"batch": [[-(gmm1.score(x / scale) - log_det) for x in data]]}
    for k in range(1, len(demos)):
        gmm = _sklearn_gmm(np.vstack(data[: k + 1]) / scale, gmm1.n_components, s, reg)
        nll["batch"].append([-(gmm.score(x / scale) - log_det) for x in data])
    for method in ("direct", "generative"):
        model, rows = model1, [nll["batch"][0]]
        for k in range(1, len(demos)):
            model, _ = update_model(model, complete_demonstration(model1, demos[k]), method,
                                    n_samples=s.n_samples, seed=update_seed(s.seed, k), force=True)
            rows.append([-average_log_likelihood(model.gmm, x) for x in data])
        nll[method] = rows
    return {"K": gmm1.n_components, "latent_dims": latent.n_latent,
            "nll": {m: np.asarray(v) for m, v in nll.items()}}


def run_reference(folders: list[Path], groups: dict, settings) -> dict:
    """Time the reference on the gestures' folders (reading) and demonstrations (modelling)."""
    t0 = time.perf_counter()
    messages = sum(read_recordings(f) for f in folders)
    t_read = time.perf_counter() - t0
    import sklearn.mixture  # noqa: F401 - loaded first: threadpoolctl limits only the pools loaded
    from threadpoolctl import threadpool_limits  # installed with scikit-learn

    t1 = time.perf_counter()
    with warnings.catch_warnings(), threadpool_limits(limits=1):
        warnings.simplefilter("ignore")
        results = {g: protocol(d, settings) for g, d in groups.items()}
    return {"read": t_read, "protocol": time.perf_counter() - t1, "messages": messages,
            "results": results}


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_experiment import ingest_sample_data

    from gesturecli.evaluate import ProtocolSettings

    folders, groups, _ = ingest_sample_data()
    out = run_reference(folders, groups, ProtocolSettings(seed=1))
    print(f"read {out['messages']} messages in {out['read']:.2f} s; protocol {out['protocol']:.2f} s")
    for g, r in out["results"].items():
        print(g, "K", r["K"], "final -L", {m: round(float(v[-1].mean()), 3) for m, v in r["nll"].items()})
