"""EM's sufficient statistics (gmm_stats) against scipy, two-pass numpy moments and EM's centred path."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.stats import multivariate_normal
from test_gmm import _random_spd

import gesturecli.gmm_em as gmm_em
import gesturecli.gmm_stats as gmm_stats
from gesturecli.gmm import em, kmeans_init, weighted_moments
from gesturecli.gmm_stats import (
    RAW_MOMENT_LIMIT,
    gaussian_terms,
    log_weighted_statistics,
    moment_statistics,
    moments_statistics,
    pair_index,
)


def _trajectory_like(rng, n=300, d=4):
    """Time steps 1..100 beside latent postures: the protocol's datapoints, far from zero-mean."""
    t = np.tile(np.arange(1.0, 101.0), n // 100)
    post = np.column_stack([np.sin(t / 15.0 + k) * (k + 1) for k in range(d - 1)])
    return np.column_stack([t, post + 0.1 * rng.standard_normal(post.shape)])


def _two_pass(x, resp, reg):
    """Weighted means and covariances with numpy's np.cov (aweights), independent of gesturecli."""
    out_mu, out_cov = [], []
    for r in resp.T:
        mu = r @ x / r.sum()
        out_mu.append(mu)
        out_cov.append(np.cov(x.T, aweights=r, bias=True) + np.diag(reg))
    return resp.sum(axis=0), np.array(out_mu), np.array(out_cov)


def test_statistics_hold_the_centred_products():
    rng = np.random.default_rng(1)
    x = _trajectory_like(rng, d=3)
    s = moment_statistics(x)
    y = x - x.mean(axis=0)
    rows, cols = np.triu_indices(3)
    np.testing.assert_array_equal(s.t[: s.n_pairs], (y[:, rows] * y[:, cols]).T)
    np.testing.assert_array_equal(s.centred, y.T)
    np.testing.assert_array_equal(s.t[-1], 1.0)
    assert s.t.shape == (6 + 3 + 1, x.shape[0])
    assert moment_statistics(rng.standard_normal((20, gmm_stats.STATISTICS_MAX_DIMS + 1))) is None


@pytest.mark.parametrize("d", [1, 2, 3, 5, gmm_stats.STATISTICS_MAX_DIMS])
def test_pair_index_maps_vech_and_the_flattened_matrix_both_ways(d):
    """vech(S)[symmetric] is S flattened, and S's flattened upper triangle at ``upper`` is vech(S)."""
    rng = np.random.default_rng(d)
    a = rng.standard_normal((d, d))
    sym = a + a.T
    p = pair_index(d)
    rows, cols = np.triu_indices(d)
    np.testing.assert_array_equal(p.rows, rows)
    np.testing.assert_array_equal(p.cols, cols)
    vech = sym[rows, cols]
    np.testing.assert_array_equal(sym.ravel()[p.upper], vech)
    np.testing.assert_array_equal(vech[p.symmetric], sym.ravel())
    np.testing.assert_array_equal(p.weight, np.where(rows == cols, -0.5, -1.0))
    assert pair_index(d) is p  # made once per D
    with pytest.raises(ValueError):  # shared by every EM run: read-only
        p.symmetric[0] = 0


def test_log_weighted_statistics_match_scipy():
    """One product W t(x) against scipy's logpdf plus log(pi_k), on data whose mean is far from 0."""
    rng = np.random.default_rng(2)
    x = _trajectory_like(rng)
    s = moment_statistics(x)
    means = np.column_stack([[10.0, 40.0, 75.0, 95.0], rng.standard_normal((4, 3))])
    covs = np.array([_random_spd(rng, 4, sc) for sc in (30.0, 5.0, 1.0, 0.2)])
    priors = np.array([0.4, 0.3, 0.2, 0.1])
    ours = log_weighted_statistics(s, np.log(priors), means, covs)
    ref = np.array([np.log(p) + multivariate_normal(m, c).logpdf(x) for p, m, c in zip(priors, means, covs)])
    assert not gaussian_terms(s, means, covs).far.any()  # all through the product
    np.testing.assert_allclose(ours, ref, rtol=1e-12, atol=1e-9)


def test_moments_statistics_match_two_pass_numpy():
    rng = np.random.default_rng(3)
    x = _trajectory_like(rng)
    resp = rng.dirichlet(np.ones(5), size=x.shape[0])
    reg = np.full(4, 1e-3)
    cum, mu, cov, terms = moments_statistics(moment_statistics(x), resp.T.copy(), reg)
    ref_cum, ref_mu, ref_cov = _two_pass(x, resp, reg)
    np.testing.assert_allclose(cum, ref_cum, rtol=1e-13)
    np.testing.assert_allclose(mu, ref_mu, rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(cov, ref_cov, rtol=1e-11, atol=1e-12 * np.abs(ref_cov).max())
    np.testing.assert_array_equal(cov, cov.transpose(0, 2, 1))  # exactly symmetric
    m = mu - x.mean(axis=0)
    np.testing.assert_allclose(terms.distance, np.einsum("ka,kab,kb->k", m, np.linalg.inv(cov), m), rtol=1e-9)


def _far_cluster():
    """990 points about 0 and a tight cluster 1e4 away: its raw moments about the centre cancel ~1e14 ulps."""
    rng = np.random.default_rng(4)
    x = np.vstack([rng.standard_normal((990, 2)), 1e4 + 1e-3 * rng.standard_normal((10, 2))])
    resp = np.zeros((1000, 2))
    resp[:990, 0] = resp[990:, 1] = 1.0
    return x, resp, np.full(2, 1e-9)


def test_a_far_component_is_computed_in_two_passes():
    """The guard sends the far cluster through the deviations: scipy's values, not cancelled digits."""
    x, resp, reg = _far_cluster()
    s = moment_statistics(x)
    cum, mu, cov, terms = moments_statistics(s, resp.T.copy(), reg)
    ref_cum, ref_mu, ref_cov = _two_pass(x, resp, reg)
    assert terms.far.tolist() == [False, True] and terms.distance[1] > RAW_MOMENT_LIMIT
    np.testing.assert_allclose(cov, ref_cov, rtol=1e-9)
    # mu = c + m: an absolute error of a few units in the last place of the centre c (100)
    np.testing.assert_allclose(mu, ref_mu, rtol=1e-14, atol=4 * np.finfo(float).eps * np.abs(s.centre).max())
    # The far component is weighted_moments' own, bit for bit.
    np.testing.assert_array_equal(cov[1], weighted_moments(x - x.mean(axis=0), resp[:, [1]], reg)[2][0])
    logw = log_weighted_statistics(s, np.log([0.9, 0.1]), mu, cov, terms)
    ref = np.array([np.log(p) + multivariate_normal(m, c).logpdf(x) for p, m, c in zip((0.9, 0.1), mu, cov)])
    np.testing.assert_allclose(logw, ref, rtol=1e-10)


def test_without_the_guard_the_far_component_would_be_wrong(monkeypatch):
    """The same data with the guard lifted: the raw moments lose the cluster's covariance (why it exists)."""
    x, resp, reg = _far_cluster()
    monkeypatch.setattr(gmm_stats, "RAW_MOMENT_LIMIT", np.inf)
    cov = moments_statistics(moment_statistics(x), resp.T.copy(), reg)[2]
    ref = _two_pass(x, resp, reg)[2]
    assert np.max(np.abs(cov[1] - ref[1]) / np.abs(ref[1]).max()) > 1e-3


def test_em_through_the_statistics_equals_the_centred_path(monkeypatch):
    """EM with the statistics against EM through the deviations (statistics turned off): same run."""
    rng = np.random.default_rng(5)
    x = _trajectory_like(rng, n=600)
    init = kmeans_init(x, 6, np.random.default_rng(0))
    fast = em(x, init, reg_covar=1e-4, tol=1e-10, max_iter=300)
    monkeypatch.setattr(gmm_em, "moment_statistics", lambda _x: None)
    slow = em(x, init, reg_covar=1e-4, tol=1e-10, max_iter=300)
    assert fast.n_iter == slow.n_iter and fast.converged == slow.converged
    np.testing.assert_allclose(fast.log_likelihoods, slow.log_likelihoods, rtol=1e-12)
    np.testing.assert_allclose(fast.gmm.means, slow.gmm.means, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(fast.gmm.covariances, slow.gmm.covariances, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(fast.gmm.cumulated_posteriors, slow.gmm.cumulated_posteriors, rtol=1e-10)


def test_a_raw_covariance_that_is_not_positive_definite_is_redone():
    """Identical points far from the centre: the raw-moment variance can come out negative; two passes do not."""
    x = np.vstack([np.random.default_rng(6).standard_normal((50, 2)), np.full((50, 2), 3e3)])
    resp = np.zeros((100, 2))
    resp[:50, 0] = resp[50:, 1] = 1.0
    reg = np.full(2, 1e-12)
    cov = moments_statistics(moment_statistics(x), resp.T.copy(), reg)[2]
    np.testing.assert_allclose(cov[1], np.diag(reg), rtol=1e-6, atol=1e-18)
    assert np.all(np.linalg.eigvalsh(cov) > 0)


@pytest.mark.parametrize("n", [600, 5000])
def test_em_matches_scikit_learn_through_the_statistics(n):
    """Both sides of LONG_ROWS: the final L, means and covariances are scikit-learn's from the same start."""
    mixture = pytest.importorskip("sklearn.mixture")
    rng = np.random.default_rng(7)
    x = _trajectory_like(rng, n=n - n % 100)
    init = kmeans_init(x, 4, np.random.default_rng(0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # 30 iterations on both sides, converged or not
        ours = em(x, init, reg_covar=1e-6, tol=0.0, max_iter=30)
    ref = mixture.GaussianMixture(4, covariance_type="full", reg_covar=1e-6, tol=0.0, max_iter=30,
                                  weights_init=init.priors, means_init=init.means,
                                  precisions_init=np.linalg.inv(init.covariances))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref.fit(x)
    np.testing.assert_allclose(ours.gmm.means, ref.means_, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(ours.gmm.covariances, ref.covariances_, rtol=1e-7, atol=1e-9)
