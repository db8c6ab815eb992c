"""Core benchmarks: EM against scikit-learn, recognition, GMR, CLI start-up.

Each row compares with an alternative in the same run (see benchmarks/README.md).
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
from run import timeit
from synthetic import synthetic_demonstration

from gesturecli import storage
from gesturecli.gmm import em, kmeans_init
from gesturecli.gmr import gmr
from gesturecli.model import demonstration_data, fit_model
from gesturecli.recognition import calibrated, classify


def _mixture_data(n: int, d: int = 5, k: int = 6, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-1.5, 1.5, size=(k, d))  # overlapping: EM needs tens of iterations
    labels = rng.integers(k, size=n)
    a = rng.standard_normal((k, d, d)) * 0.5
    return centres[labels] + np.einsum("nij,nj->ni", a[labels], rng.standard_normal((n, d)))


def bench_em(n: int, repeat: int, d: int = 5) -> list[dict]:
    """EM per iteration and to convergence vs sklearn GaussianMixture, same data/start/K."""
    from sklearn.mixture import GaussianMixture

    x = _mixture_data(n, d)
    init = kmeans_init(x, 6, np.random.default_rng(0))
    prec = np.linalg.inv(init.covariances)

    def sk(max_iter, tol):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return GaussianMixture(6, covariance_type="full", reg_covar=1e-6, tol=tol, max_iter=max_iter,
                                   weights_init=init.priors, means_init=init.means,
                                   precisions_init=prec).fit(x)

    def ours(max_iter, tol):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return em(x, init, reg_covar=1e-6, tol=tol, max_iter=max_iter)

    iters = 20
    t_ours_it = timeit(lambda: ours(iters, 0.0), repeat=repeat) / iters
    t_sk_it = timeit(lambda: sk(iters, 0.0), repeat=repeat) / iters
    # To convergence: both with the same absolute change of the mean log-likelihood, 1e-6 nats
    # (sklearn's test is absolute; ours is relative to max(|L|, 1) and L here is ~-8: tol 1e-7).
    r_ours = ours(1000, 1e-7)
    r_sk = sk(1000, 1e-6)
    warm = 1 if repeat > 1 else 0  # the large size is slow: the first run above is the warm-up
    t_ours = timeit(lambda: ours(1000, 1e-7), repeat=repeat, warmup=warm)
    t_sk = timeit(lambda: sk(1000, 1e-6), repeat=repeat, warmup=warm)
    ll_ours = r_ours.log_likelihoods[-1]
    ll_sk = float(np.mean(r_sk.score_samples(x)))
    note = (f"{r_ours.n_iter} vs {r_sk.n_iter_} iterations; final L {ll_ours:.5f} vs {ll_sk:.5f}")
    return [
        {"benchmark": f"EM time per iteration, N={n:,}, D={d}, K=6", "ours": t_ours_it * 1e3,
         "alternative": "scikit-learn GaussianMixture(full)", "theirs": t_sk_it * 1e3, "unit": "ms"},
        {"benchmark": f"EM to convergence, N={n:,}, D={d}, K=6", "ours": t_ours,
         "alternative": "scikit-learn GaussianMixture(full)", "theirs": t_sk, "unit": "s", "note": note},
    ]


def bench_classify(n_models: int, repeat: int) -> list[dict]:
    """Classification of one demonstration against many models vs scipy multivariate_normal."""
    from scipy.special import logsumexp
    from scipy.stats import multivariate_normal

    demos = [synthetic_demonstration(g % 10, seed=g, n_samples=120) for g in range(n_models)]
    # With their recognition thresholds, as `gesturecli fit` writes them and `classify` reads them
    # (a model without one is calibrated on every call: recognition.calibrated).
    models = [(f"m{i}", calibrated(fit_model([d], n_components=4, seed=0))) for i, d in enumerate(demos)]
    probe = synthetic_demonstration(3, seed=999, n_samples=120)
    t_ours = timeit(lambda: classify(probe, models), repeat=repeat)

    def scipy_way():
        out = []
        for _, m in models:
            x = demonstration_data(m, probe)
            logs = np.column_stack([np.log(m.gmm.priors[k]) + multivariate_normal(
                m.gmm.means[k], m.gmm.covariances[k]).logpdf(x) for k in range(m.n_components)])
            out.append(float(np.mean(logsumexp(logs, axis=1))))
        return sorted(out)

    t_scipy = timeit(scipy_way, repeat=repeat)
    return [{"benchmark": f"classify one demonstration against {n_models} models", "ours": n_models / t_ours,
             "alternative": "same with scipy.stats.multivariate_normal + logsumexp", "theirs": n_models / t_scipy,
             "unit": "models/s", "higher_is_better": True}]


def bench_gmr(repeat: int) -> list[dict]:
    """Vectorised GMR over T steps vs a direct Python loop over steps and components."""
    model = fit_model([synthetic_demonstration(4, seed=1, n_samples=200)], n_components=6, seed=0)
    gmm = model.gmm
    t = np.linspace(1, 100, 1000)

    def loop():
        mean = np.zeros((t.size, gmm.n_dims - 1))
        cov = np.zeros((t.size, gmm.n_dims - 1, gmm.n_dims - 1))
        for i, ti in enumerate(t):
            w = np.array([gmm.priors[k] * np.exp(-0.5 * (ti - gmm.means[k, 0]) ** 2 / gmm.covariances[k, 0, 0])
                          / np.sqrt(2 * np.pi * gmm.covariances[k, 0, 0]) for k in range(gmm.n_components)])
            w /= w.sum()
            for k in range(gmm.n_components):
                s = gmm.covariances[k]
                mk = gmm.means[k, 1:] + s[1:, 0] / s[0, 0] * (ti - gmm.means[k, 0])
                ck = s[1:, 1:] - np.outer(s[1:, 0], s[0, 1:]) / s[0, 0]
                mean[i] += w[k] * mk
                cov[i] += w[k] ** 2 * ck
        return mean, cov

    ref_mean, ref_cov = loop()
    ours = gmr(gmm, t)
    assert np.allclose(ours.mean, ref_mean) and np.allclose(ours.covariance, ref_cov)
    t_ours = timeit(lambda: gmr(gmm, t), repeat=repeat)
    t_loop = timeit(loop, repeat=max(1, repeat // 2))
    return [{"benchmark": "GMR, 1,000 time steps, K=6", "ours": t.size / t_ours,
             "alternative": "direct Python loop over steps and components", "theirs": t.size / t_loop,
             "unit": "steps/s", "higher_is_better": True, "note": "results checked equal"}]


def _wall(cmd: list[str], repeat: int) -> float:
    return timeit(lambda: subprocess.run(cmd, check=True, capture_output=True), repeat=repeat, warmup=1)


def bench_cli(repeat: int) -> list[dict]:
    """CLI wall times against the interpreter start-up with numpy."""
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        demos = []
        for s in range(3):
            p = tmp / f"d{s}.h5"
            storage.write_demonstration(replace(synthetic_demonstration(2, seed=s, n_samples=100),
                                                gesture="g"), p)
            demos.append(str(p))
        model = tmp / "m.h5"
        exe = [sys.executable, "-m", "gesturecli"]
        base = _wall([sys.executable, "-c", "import numpy"], repeat)
        t_help = _wall(exe + ["--help"], repeat)
        t_fit = _wall(exe + ["fit", *demos, "-o", str(model), "-q"], repeat)
        t_fit1 = _wall(exe + ["fit", demos[0], "-o", str(model), "-q"], repeat)
        t_update = _wall(exe + ["update", str(model), demos[1], "--force", "-q", "-o", str(tmp / "u.h5")], repeat)
        alt = 'python -c "import numpy"'
        return [
            {"benchmark": "CLI: gesturecli --help", "ours": t_help, "alternative": alt, "theirs": base, "unit": "s"},
            {"benchmark": "CLI: fit, 3 demos x 100 points, BIC K=1..10", "ours": t_fit, "alternative": alt,
             "theirs": base, "unit": "s"},
            {"benchmark": "CLI: fit, 1 demo x 100 points, BIC K=1..10", "ours": t_fit1, "alternative": alt,
             "theirs": base, "unit": "s"},
            {"benchmark": "CLI: update --method direct", "ours": t_update, "alternative": alt, "theirs": base,
             "unit": "s"},
        ]


def run(quick: bool = False) -> list[dict]:
    repeat = 3 if quick else 5
    rows = bench_em(600, repeat, d=3)
    rows += bench_em(600, repeat)
    rows += bench_em(20_000 if quick else 100_000, 1)
    rows += bench_classify(20 if quick else 100, repeat)
    rows += bench_gmr(repeat)
    rows += bench_cli(repeat)
    return rows


if __name__ == "__main__":
    for row in run(quick="--quick" in sys.argv):
        print(row)
