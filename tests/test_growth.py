"""Components grown in an update (gesturecli.growth, issue 26): closed forms and properties."""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from scipy.stats import multivariate_normal
from synthetic import synthetic_demonstration

from gesturecli import storage
from gesturecli.errors import DataError
from gesturecli.gmm import GMM, bic, fit_gmm, log_density, posteriors
from gesturecli.growth import (
    direct_update_objective,
    expected_old_log_likelihood,
    growth_bic_change,
    with_component,
    worst_explained_seed,
)
from gesturecli.incremental import direct_update_em, direct_update_grown, generative_update_em, update_model
from gesturecli.model import fit_model

pytestmark = [pytest.mark.filterwarnings("ignore:component"), pytest.mark.filterwarnings("ignore:BIC is lowest")]

REG = np.full(2, 1e-6)


def _one_component(n_old: int = 200) -> GMM:
    """A model of n_old points drawn from N(0, I) in 2-D, stored as its exact moments."""
    x = np.random.default_rng(0).standard_normal((n_old, 2))
    mean = x.mean(axis=0)
    cov = (x - mean).T @ (x - mean) / n_old
    return GMM(np.ones(1), mean[None], cov[None], np.array([float(n_old)]))


def _two_clusters(n_each: int = 50, far: float = 12.0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(1)
    return rng.standard_normal((n_each, 2)), rng.standard_normal((n_each, 2)) + far


def test_a_two_cluster_demonstration_grows_a_one_component_model_to_two_with_the_right_means():
    stored = _one_component()
    a, b = _two_clusters()
    x = np.vstack([a, b])
    res, grown = direct_update_grown(stored, 200, x, max_components=5, reg_covar=REG, tol=1e-12, max_iter=500)
    assert grown.added == 1 and res.gmm.n_components == 2
    # The first candidate pays (BIC falls), the second does not: the data are two Gaussians.
    assert grown.bic_changes[0] < 0 <= grown.bic_changes[1]
    g = res.gmm
    near, far_k = (0, 1) if g.means[0, 0] < g.means[1, 0] else (1, 0)
    # The clusters are 12 standard deviations apart: every responsibility is 0 or 1 to 1e-20, so
    # the direct update's equations (2.5.1) are closed forms: the old component takes cluster a
    # beside its E^(0) = 200 points, the new one (E^(0) = 0) the batch moments of cluster b.
    np.testing.assert_allclose(g.means[near], (200 * stored.means[0] + a.sum(axis=0)) / 250, atol=1e-10)
    np.testing.assert_allclose(g.means[far_k], b.mean(axis=0), atol=1e-10)
    cov_b = (b - b.mean(axis=0)).T @ (b - b.mean(axis=0)) / 50 + np.diag(REG)
    np.testing.assert_allclose(g.covariances[far_k], cov_b, atol=1e-10)
    np.testing.assert_allclose(g.cumulated_posteriors[[near, far_k]], [250.0, 50.0], atol=1e-9)
    np.testing.assert_allclose(g.priors[[near, far_k]], [250 / 300, 50 / 300], atol=1e-12)


def test_a_demonstration_the_model_explains_does_not_grow():
    stored = _one_component()
    x = np.random.default_rng(2).standard_normal((100, 2))  # the same distribution as the old data
    res, grown = direct_update_grown(stored, 200, x, max_components=5, reg_covar=REG, tol=1e-12, max_iter=500)
    assert grown.added == 0 and res.gmm.n_components == 1
    assert len(grown.bic_changes) == 1 and grown.bic_changes[0] > 0
    plain = direct_update_em(stored, 200, x, reg_covar=REG, tol=1e-12, max_iter=500)
    np.testing.assert_array_equal(res.gmm.means, plain.gmm.means)  # the plain direct update, untouched


@pytest.mark.filterwarnings("ignore:direct update did not converge")  # one iteration, on purpose
def test_a_new_component_has_no_old_weight_and_the_old_statistics_follow_the_direct_update():
    stored = _one_component()
    a, b = _two_clusters(far=3.0)  # overlapping: responsibilities strictly between 0 and 1
    x = np.vstack([a, b])
    mean, cov = worst_explained_seed(stored, x, 50, REG)
    init = with_component(stored, mean, cov, 0.2)
    np.testing.assert_array_equal(init.cumulated_posteriors, [200.0, 0.0])
    np.testing.assert_allclose(init.priors, [0.8, 0.2], rtol=1e-15)
    for bad in (0.0, 1.0):
        with pytest.raises(DataError, match="prior of a new component"):
            with_component(stored, mean, cov, bad)
    # One EM iteration from init: the E-step under init, then the paper's M-step with E^(0) = (200, 0).
    one = direct_update_em(stored, 200, x, init=init, reg_covar=REG, tol=0.0, max_iter=1)
    resp, _ = posteriors(init, x)
    e_new = resp.sum(axis=0)
    total = np.array([200.0, 0.0]) + e_new
    mu = np.vstack([(200 * stored.means[0] + resp[:, 0] @ x) / total[0], resp[:, 1] @ x / total[1]])
    d0 = stored.means[0] - mu[0]
    cov0 = (200 * (stored.covariances[0] + np.outer(d0, d0)) + ((x - mu[0]).T * resp[:, 0]) @ (x - mu[0])) \
        / total[0] + np.diag(REG) * e_new[0] / total[0]
    cov1 = ((x - mu[1]).T * resp[:, 1]) @ (x - mu[1]) / total[1] + np.diag(REG)
    np.testing.assert_allclose(one.gmm.means, mu, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(one.gmm.covariances, [cov0, cov1], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(one.gmm.cumulated_posteriors, total, rtol=1e-12)
    np.testing.assert_allclose(one.gmm.cumulated_posteriors - e_new, [200.0, 0.0], atol=1e-10)
    np.testing.assert_allclose(one.gmm.priors, total / 300, rtol=1e-12)


def test_the_old_datas_expected_log_likelihood_needs_only_their_statistics():
    rng = np.random.default_rng(3)
    x = np.vstack([rng.standard_normal((80, 2)), rng.standard_normal((60, 2)) * 0.5 + [3.0, 1.0]])
    resp = rng.dirichlet([1.0, 1.0], size=x.shape[0])  # any fixed responsibilities
    e0 = resp.sum(axis=0)
    mu0 = resp.T @ x / e0[:, None]
    sig0 = np.stack([((x - mu0[k]).T * resp[:, k]) @ (x - mu0[k]) / e0[k] for k in range(2)])
    stored = GMM(e0 / e0.sum(), mu0, sig0, e0)
    other = GMM(np.array([0.3, 0.7]), np.array([[0.5, -0.2], [2.0, 2.0]]),
                np.array([[[2.0, 0.3], [0.3, 1.0]], [[0.4, 0.0], [0.0, 0.9]]]), np.array([50.0, 90.0]))
    for g in (stored, other):
        direct = sum(resp[:, k] @ (np.log(g.priors[k]) + multivariate_normal(g.means[k], g.covariances[k]).logpdf(x))
                     for k in range(2))
        assert expected_old_log_likelihood(stored, g) == pytest.approx(direct, rel=1e-12)
    # A component beyond the stored K (E^(0) = 0) adds nothing; its prior's share lowers the others'.
    grown = with_component(other, np.zeros(2), np.eye(2), 0.1)
    shift = e0.sum() * np.log(0.9)
    assert expected_old_log_likelihood(stored, grown) == pytest.approx(
        expected_old_log_likelihood(stored, other) + shift, rel=1e-12)
    y = rng.standard_normal((30, 2))
    assert direct_update_objective(stored, other, y) == pytest.approx(
        np.sum(log_density(other, y)) + expected_old_log_likelihood(stored, other), rel=1e-12)


def test_the_growth_test_is_bics_change():
    rng = np.random.default_rng(4)
    x = np.vstack([rng.standard_normal((60, 3)), rng.standard_normal((60, 3)) + 4.0])
    one, two = fit_gmm(x, 1, seed=0, n_init=1).gmm, fit_gmm(x, 2, seed=0, n_init=2).gmm
    gain = float(np.sum(log_density(two, x)) - np.sum(log_density(one, x)))
    assert growth_bic_change(gain, 1, 3, x.shape[0]) == pytest.approx(bic(two, x) - bic(one, x), rel=1e-12)
    # One more component costs 1 + D + D (D + 1) / 2 parameters: 10 in 3 dimensions.
    assert growth_bic_change(0.0, 4, 3, np.e) == pytest.approx(10.0)


def test_the_seed_is_the_worst_explained_point_and_its_neighbours():
    stored = _one_component()
    a, b = _two_clusters()
    x = np.vstack([a, b])
    mean, cov = worst_explained_seed(stored, x, 50, REG)
    np.testing.assert_allclose(mean, b.mean(axis=0), atol=1e-12)  # the 50 points of b, and no other
    np.testing.assert_allclose(cov, np.cov(b.T, bias=True) + np.diag(REG), atol=1e-12)


def test_the_generative_method_grows_on_its_training_set():
    stored = _one_component()
    far = np.column_stack([np.arange(1.0, 101.0), np.full(100, 40.0)])  # time, then a posture far away
    gmm = GMM(np.ones(1), np.array([[50.5, 0.0]]), np.array([[[833.0, 0.0], [0.0, 1.0]]]), stored.cumulated_posteriors)
    kw = {"alpha": 0.5, "n_samples": 5, "steps": 100, "seed": 1, "sample_covariance": "paper", "reg_covar": 1e-3,
          "tol": 1e-8, "max_iter": 2000}
    plain = generative_update_em(gmm, 200, far, **kw)
    grown = generative_update_em(gmm, 200, far, max_components=6, **kw)
    assert plain.grown is None and plain.em.gmm.n_components == 1
    assert grown.grown.added >= 1 and grown.em.gmm.n_components == 1 + grown.grown.added
    assert all(c < 0 for c in grown.grown.bic_changes[:-1])
    np.testing.assert_allclose(grown.em.gmm.cumulated_posteriors.sum(), 300.0, rtol=1e-12)
    # Some component now sits on the new demonstration's posture (40), which the plain one cannot.
    assert np.min(np.abs(grown.em.gmm.means[:, 1] - 40.0)) < 1.0 < np.abs(plain.em.gmm.means[0, 1] - 40.0)


@pytest.fixture(scope="module")
def model1():
    return fit_model([synthetic_demonstration(0, seed=0, n_samples=150)], seed=0, n_init=2, kmax=4)


@pytest.mark.parametrize("method", ["direct", "generative"])
def test_update_grows_only_for_a_demonstration_it_does_not_recognise(model1, method, tmp_path):
    own = synthetic_demonstration(0, seed=1, n_samples=150)
    other = synthetic_demonstration(3, seed=1, n_samples=150)
    same, rep = update_model(model1, own, method, seed=1)
    assert not rep.forced and rep.components_added == 0 and same.n_components == model1.n_components
    grown, rep = update_model(model1, other, method, seed=1, force=True)
    assert rep.forced and rep.components_added >= 1
    assert grown.n_components == model1.n_components + rep.components_added == rep.components_before + \
        rep.components_added
    kept, rep = update_model(model1, other, method, seed=1, force=True, grow=False)
    assert rep.components_added == 0 and kept.n_components == model1.n_components
    assert [(e.n_components, e.growth) for e in grown.history] == \
        [(model1.n_components, ""), (grown.n_components, "bic")]
    assert kept.history[-1].growth == "off"
    # The history's K and growth survive the file; a file written before them reads as 0 and "".
    path = tmp_path / "grown.h5"
    storage.write_model(grown, path)
    assert storage.read_model(path).history == grown.history
    with h5py.File(path, "r+") as f:
        del f["history/n_components"], f["history/growth"]
    old = storage.read_model(path)
    assert [(e.n_components, e.growth) for e in old.history] == [(0, ""), (0, "")]
    assert old.n_components == grown.n_components


def test_a_model_whose_k_was_fixed_keeps_it():
    fixed = fit_model([synthetic_demonstration(0, seed=0, n_samples=150)], seed=0, n_init=2, n_components=4)
    for method in ("direct", "generative"):
        new, rep = update_model(fixed, synthetic_demonstration(3, seed=1, n_samples=150), method, seed=1, force=True)
        assert rep.forced and rep.components_added == 0 and new.n_components == 4
