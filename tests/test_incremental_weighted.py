"""The generative update when ``n alpha < 1/2``: one copy of the new demonstration, weighted (2.5.2).

The paper's ``n1 = [n alpha]`` is 0 from the 11th demonstration on (n = 5, alpha = 1/k); the new
demonstration then enters EM as one copy of weight ``w = alpha n2 / (1 - alpha)`` beside the
``n2 = n`` generated trajectories, through :class:`gesturecli.incremental.WeightedMStep`.
"""

from __future__ import annotations

import numpy as np
import pytest
from synthetic import synthetic_demonstration

from gesturecli import incremental
from gesturecli.errors import DataError
from gesturecli.gmm import GMM, em, kmeans_init, log_density
from gesturecli.incremental import (
    WeightedMStep,
    copy_weight,
    generative_counts,
    generative_update_em,
    sample_gmr_trajectories,
    update_model,
)
from gesturecli.model import demonstration_data, fit_model

pytestmark = pytest.mark.filterwarnings("ignore:component")


def _mixture(rng: np.random.Generator) -> np.ndarray:
    """300 points of three well-separated clusters in 3-D."""
    centres = np.array([[0.0, 0.0, 0.0], [6.0, 1.0, -2.0], [-4.0, 5.0, 3.0]])
    return np.vstack([c + rng.standard_normal((n, 3)) * s for c, n, s in zip(centres, (150, 90, 60), (0.7, 1.0, 0.9))])


@pytest.fixture(scope="module")
def model1():
    return fit_model([synthetic_demonstration(0, seed=0, n_samples=150)], seed=0, n_components=4)


@pytest.fixture(scope="module")
def x_new(model1):
    return demonstration_data(model1, synthetic_demonstration(0, seed=7, n_samples=150))


def test_counts_keep_n_and_give_the_new_demonstration_the_share_alpha():
    # n alpha >= 1/2: the paper's counts, every copy of weight 1 (halves round up: 5 x 1/10 -> 1).
    assert generative_counts(5, 1 / 2) == (2, 3, 1.0)
    assert generative_counts(5, 1 / 6) == (4, 1, 1.0)
    assert generative_counts(5, 1 / 10) == (4, 1, 1.0)
    # 5 / 11 < 1/2: n stays 5, one copy of weight w with w / (5 + w) = 1/11, i.e. w = 5/10.
    n2, n1, w = generative_counts(5, 1 / 11)
    assert (n2, n1) == (5, 1) and w == pytest.approx(0.5, rel=1e-14)
    for n in (1, 2, 5, 10, 40):
        for k in (2 * n + 1, 2 * n + 7, 100, 1000):
            n2, n1, w = generative_counts(n, 1 / k)
            assert (n2, n1) == (n, 1) and 0 < w < 1
            assert w / (n2 + w) == pytest.approx(1 / k, rel=1e-12)
    with pytest.raises(DataError):
        copy_weight(0, 0.1)
    with pytest.raises(DataError):
        copy_weight(5, 1.0)
    with pytest.raises(DataError, match="positive"):
        WeightedMStep(np.array([1.0, 0.0]), np.zeros(2))


def test_weighted_m_step_against_numpy_weighted_moments():
    rng = np.random.default_rng(3)
    x = _mixture(rng)
    resp = rng.dirichlet(np.ones(3), size=x.shape[0])
    w = rng.uniform(0.1, 3.0, size=x.shape[0])
    reg = np.array([1e-3, 2e-3, 3e-3])
    got = WeightedMStep(w, reg).step(x, resp)
    for k in range(3):
        a = w * resp[:, k]
        np.testing.assert_allclose(got.cumulated_posteriors[k], a.sum(), rtol=1e-12)
        np.testing.assert_allclose(got.priors[k], a.sum() / w.sum(), rtol=1e-12)
        np.testing.assert_allclose(got.means[k], np.average(x, axis=0, weights=a), rtol=1e-12)
        np.testing.assert_allclose(got.covariances[k], np.cov(x.T, aweights=a, bias=True) + np.diag(reg),
                                   rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("drop_empty", [False, True])
def test_weighted_em_with_integer_weights_is_em_on_copies(drop_empty):
    rng = np.random.default_rng(4)
    x = _mixture(rng)
    m = rng.integers(1, 4, size=x.shape[0])
    init = kmeans_init(x, 3, np.random.default_rng(0))
    reg = np.full(3, 1e-4)
    weighted = em(x, init, tol=1e-10, max_iter=200, drop_empty=drop_empty,
                  m_step=WeightedMStep(m.astype(float), reg))
    copies = em(np.repeat(x, m, axis=0), init, reg_covar=reg, tol=1e-10, max_iter=200, drop_empty=drop_empty)
    assert weighted.n_iter == copies.n_iter and weighted.converged and copies.converged
    np.testing.assert_allclose(weighted.log_likelihoods, copies.log_likelihoods, rtol=1e-12)
    for field in ("priors", "means", "covariances", "cumulated_posteriors"):
        np.testing.assert_allclose(getattr(weighted.gmm, field), getattr(copies.gmm, field), rtol=1e-12,
                                   atol=1e-13, err_msg=field)


@pytest.mark.filterwarnings("ignore::gesturecli.gmm.ConvergenceWarning")  # tol = 0: runs all 60 iterations
def test_weighted_em_never_decreases_the_weighted_log_likelihood():
    rng = np.random.default_rng(5)
    x = _mixture(rng)
    w = rng.uniform(0.05, 2.0, size=x.shape[0])
    # A poor start (four points of one cluster, unit covariances): a long way to climb.
    init = GMM(np.full(4, 0.25), x[:4], np.array([np.eye(3)] * 4), np.full(4, x.shape[0] / 4))
    res = em(x, init, tol=0.0, max_iter=60, m_step=WeightedMStep(w, np.full(3, 1e-6)))
    lls = np.array(res.log_likelihoods)
    steps = np.diff(lls)
    assert len(steps) == 60 and np.all(steps >= -1e-12 * np.abs(lls[1:]))
    assert lls[-1] > lls[0] + 0.1
    # What the loop watches is the weighted L of the final parameters, not the plain mean.
    dens = log_density(res.gmm, x)
    assert lls[-1] == pytest.approx(np.average(dens, weights=w), rel=1e-12)
    assert abs(lls[-1] - dens.mean()) > 1e-3
    np.testing.assert_allclose(res.gmm.cumulated_posteriors.sum(), w.sum(), rtol=1e-12)


def _one_component(model1) -> GMM:
    """model 1's data as one Gaussian: with K = 1 EM's answer is the weighted moments, in closed form."""
    g = model1.gmm
    mean = g.priors @ g.means
    cov = np.einsum("k,kij->ij", g.priors, g.covariances + np.einsum("ki,kj->kij", g.means - mean, g.means - mean))
    return GMM(np.ones(1), mean[None], cov[None], np.array([float(model1.n_points)]))


def test_generative_update_gives_the_new_demonstration_the_share_alpha(model1, x_new):
    gmm, steps, alpha, seed = _one_component(model1), model1.steps, 1 / 25, 3
    reg = model1.reg_covar
    res = generative_update_em(gmm, model1.n_points, x_new, alpha=alpha, n_samples=5, steps=steps, seed=seed,
                               sample_covariance="paper", reg_covar=reg, tol=1e-9, max_iter=50)
    assert (res.n_generated, res.n_copies, res.n_samples) == (5, 1, 5)
    generated = sample_gmr_trajectories(gmm, steps, 5, np.random.default_rng(seed), "paper")
    # The new demonstration's T points weigh alpha of the whole: mean and covariance in closed form.
    weights = np.concatenate([np.full(steps, res.copy_weight), np.ones(5 * steps)])
    data = np.vstack([x_new, generated])
    new_share = weights[:steps].sum() / weights.sum()
    assert new_share == pytest.approx(alpha, rel=1e-12)
    want_mean = alpha * x_new.mean(axis=0) + (1 - alpha) * generated.mean(axis=0)
    np.testing.assert_allclose(res.em.gmm.means[0], want_mean, rtol=1e-10, atol=1e-12)
    want_cov = np.cov(data.T, aweights=weights, bias=True) + np.diag(reg)
    np.testing.assert_allclose(res.em.gmm.covariances[0], want_cov, rtol=1e-10, atol=1e-12)
    # E_k in real datapoints: the new demonstration counts T once.
    assert res.em.gmm.cumulated_posteriors.sum() == pytest.approx(model1.n_points + steps, rel=1e-12)


def test_generative_update_unchanged_where_n_alpha_is_at_least_half(model1, x_new):
    """n alpha >= 1/2: plain EM on n1 copies and n - n1 generated trajectories, bit for bit."""
    kw = {"steps": model1.steps, "sample_covariance": "paper", "reg_covar": model1.reg_covar,
          "tol": model1.tol, "max_iter": model1.max_iter}
    res = generative_update_em(model1.gmm, model1.n_points, x_new, alpha=1 / 3, n_samples=5, seed=2, **kw)
    assert (res.n_generated, res.n_copies, res.copy_weight) == (3, 2, 1.0)
    generated = sample_gmr_trajectories(model1.gmm, model1.steps, 3, np.random.default_rng(2), "paper")
    ref = em(np.vstack([x_new, x_new, generated]), model1.gmm, reg_covar=model1.reg_covar, tol=model1.tol,
             max_iter=model1.max_iter, drop_empty=True)
    np.testing.assert_array_equal(res.em.gmm.means, ref.gmm.means)
    np.testing.assert_array_equal(res.em.gmm.covariances, ref.gmm.covariances)
    assert res.em.log_likelihoods == ref.log_likelihoods


def test_generative_training_set_does_not_grow_with_k(model1, x_new, monkeypatch):
    """What makes the update's cost flat: the number of points EM sees at k = 10, 100, 1000."""
    seen = {}
    real_em = incremental.em

    def spy(x, init, **kw):
        step = kw.get("m_step")
        w = np.ones(x.shape[0]) if step is None else step.weights
        seen[k] = (x.shape[0], w[: model1.steps].sum() / w.sum())
        return real_em(x, init, **kw)

    monkeypatch.setattr(incremental, "em", spy)
    for k in (10, 100, 1000):
        generative_update_em(model1.gmm, model1.n_points, x_new, alpha=1 / k, n_samples=5, steps=model1.steps,
                             seed=k, sample_covariance="paper", reg_covar=model1.reg_covar, tol=model1.tol,
                             max_iter=model1.max_iter)
    t = model1.steps
    assert seen[10] == (5 * t, pytest.approx(1 / 5))  # the paper's n1 = [5 / 10] = 1 of n = 5
    assert seen[100][0] == seen[1000][0] == 6 * t  # 5 generated + 1 weighted copy (was k T)
    assert seen[100][1] == pytest.approx(1 / 100, rel=1e-12)
    assert seen[1000][1] == pytest.approx(1 / 1000, rel=1e-12)
    assert seen[100][0] / seen[10][0] <= 1.2


def test_update_model_reports_the_weighted_copy(model1):
    demo = synthetic_demonstration(0, seed=9, n_samples=150)
    new, rep = update_model(model1, demo, "generative", alpha=1 / 50, seed=1, force=True)
    assert (rep.n_samples, rep.n_generated, rep.n_copies) == (5, 5, 1)
    assert rep.copy_weight == pytest.approx((1 / 50) * 5 / (49 / 50), rel=1e-12)
    assert new.n_points == model1.n_points + model1.steps and new.n_demonstrations == 2
    assert new.gmm.cumulated_posteriors.sum() == pytest.approx(new.n_points, rel=1e-12)
    _, rep = update_model(model1, demo, "generative", seed=1, force=True)  # alpha = 1/2: unweighted
    assert (rep.n_generated, rep.n_copies, rep.copy_weight) == (2, 3, 1.0)
    _, rep = update_model(model1, demo, "direct", force=True)
    assert rep.copy_weight is None and rep.n_generated is None


def test_update_command_says_when_the_copy_is_weighted(model1, tmp_path):
    from gesturecli import storage

    from conftest import run_cli

    model, demo = tmp_path / "m.h5", tmp_path / "d.h5"
    storage.write_model(model1, model)
    storage.write_demonstration(synthetic_demonstration(0, seed=9, n_samples=150), demo)
    proc = run_cli("update", model, demo, "--method", "generative", "--alpha", "0.02", "--force")
    assert proc.returncode == 0, proc.stderr
    # w = 0.02 x 5 / 0.98 = 0.10204
    assert "note: n alpha = 5 x 0.0200 rounds to 0 copies" in proc.stderr
    assert "alpha = 0.0200, n1 = 1 of weight 0.1020 beside 5" in proc.stderr
    proc = run_cli("update", model, demo, "--method", "generative", "--alpha", "0.1", "--force")
    assert proc.returncode == 0, proc.stderr
    assert "alpha = 0.1000, n1 = 1 of 5" in proc.stderr and "note:" not in proc.stderr
