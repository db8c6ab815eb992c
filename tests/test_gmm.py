"""GMM densities, EM and BIC against closed forms, scipy and scikit-learn."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from gesturecli.errors import DataError, NumericalError
from gesturecli.gmm import (
    GMM,
    average_log_likelihood,
    bic,
    em,
    em_starts,
    fit_gmm,
    kmeans,
    kmeans_init,
    kmeans_starts,
    log_density,
    log_gaussian,
    logsumexp,
    n_parameters,
    posteriors,
    select_by_bic,
)


def _random_spd(rng, d, scale=1.0):
    a = rng.standard_normal((d, d))
    return scale * (a @ a.T / d + 0.3 * np.eye(d))


def _known_mixture(rng, n_per=300):
    means = np.array([[0.0, 0.0, 0.0], [6.0, 1.0, -2.0], [-4.0, 5.0, 3.0]])
    covs = np.array([_random_spd(rng, 3, s) for s in (0.5, 1.0, 0.8)])
    weights = np.array([0.5, 0.3, 0.2])
    counts = (weights * n_per * 3).astype(int)
    x = np.vstack([rng.multivariate_normal(m, c, size=n) for m, c, n in zip(means, covs, counts)])
    return x, means, covs, counts / counts.sum()


def test_log_gaussian_matches_scipy():
    rng = np.random.default_rng(0)
    means = rng.standard_normal((3, 4))
    covs = np.array([_random_spd(rng, 4) for _ in range(3)])
    x = rng.standard_normal((50, 4)) * 3
    ours = log_gaussian(x, means, covs)
    ref = np.column_stack([multivariate_normal(m, c).logpdf(x) for m, c in zip(means, covs)])
    np.testing.assert_allclose(ours, ref, rtol=1e-12, atol=1e-10)


def test_batched_e_step_matches_scipy_per_component():
    """The stacked E-step (one Cholesky call, one solve for all K) against scipy, component by component."""
    # Hand-built K = 3 in D = 3: a diagonal, a correlated and a nearly singular (but SPD) covariance.
    means = np.array([[0.0, 0.0, 0.0], [5.0, -1.0, 2.0], [-3.0, 4.0, 1.0]])
    covs = np.array([
        np.diag([0.5, 2.0, 1.0]),
        [[2.0, 0.8, 0.3], [0.8, 1.0, -0.2], [0.3, -0.2, 0.5]],
        [[1.0, 0.999, 0.0], [0.999, 1.0, 0.0], [0.0, 0.0, 1e-4]],
    ])
    priors = np.array([0.2, 0.5, 0.3])
    gmm = GMM(priors, means, covs, priors * 40)
    x = np.random.default_rng(11).standard_normal((40, 3)) * 4
    ref = np.column_stack([multivariate_normal(m, c).logpdf(x) for m, c in zip(means, covs)])
    np.testing.assert_allclose(log_gaussian(x, means, covs), ref, rtol=1e-10)
    weighted = ref + np.log(priors)
    resp, log_dens = posteriors(gmm, x)
    np.testing.assert_allclose(log_dens, np.log(np.exp(weighted).sum(axis=1)), rtol=1e-10)
    np.testing.assert_allclose(resp, np.exp(weighted - log_dens[:, None]), rtol=1e-10, atol=1e-300)


def test_batched_cholesky_names_the_component_that_is_not_positive_definite():
    covs = np.array([np.eye(2), [[1.0, 2.0], [2.0, 1.0]], np.eye(2)])  # the second is indefinite
    with pytest.raises(NumericalError, match="component 2 is not positive definite"):
        log_gaussian(np.zeros((3, 2)), np.zeros((3, 2)), covs)


def test_log_density_hand_computed_1d():
    # Two 1-D components, pi = (0.25, 0.75), N(0, 1) and N(2, 4), at x = 1:
    # p = 0.25 * exp(-0.5)/sqrt(2 pi) + 0.75 * exp(-1/8)/sqrt(8 pi)
    gmm = GMM(np.array([0.25, 0.75]), np.array([[0.0], [2.0]]),
              np.array([[[1.0]], [[4.0]]]), np.array([1.0, 3.0]))
    expected = np.log(0.25 * np.exp(-0.5) / np.sqrt(2 * np.pi)
                      + 0.75 * np.exp(-1 / 8) / np.sqrt(8 * np.pi))
    assert log_density(gmm, np.array([[1.0]]))[0] == pytest.approx(expected, rel=1e-14)


@pytest.mark.parametrize("n", [8191, 8192, 20000, 33333])
def test_log_density_in_blocks_is_one_call_bit_for_bit(n):
    """Long inputs go in blocks of at least 4096 points: the values of one unblocked evaluation."""
    from gesturecli.gmm_density import _log_weighted_kn

    rng = np.random.default_rng(n)
    for d, k in ((2, 3), (4, 8), (5, 6)):
        means = rng.normal(0, 3, (k, d))
        gmm = GMM(np.full(k, 1 / k), means, np.array([_random_spd(rng, d) for _ in range(k)]),
                  np.full(k, n / k))
        x = rng.normal(0, 4, (n, d))
        assert np.array_equal(log_density(gmm, x), logsumexp(_log_weighted_kn(gmm, x), axis=0))


def test_no_underflow_far_from_every_component():
    # Points 40 standard deviations away: exp(-800) underflows to 0 in a naive E-step.
    gmm = GMM(np.array([0.5, 0.5]), np.array([[0.0, 0.0], [1.0, 0.0]]),
              np.array([np.eye(2), np.eye(2)]), np.array([1.0, 1.0]))
    x = np.array([[40.0, 0.0], [-40.0, 3.0]])
    resp, log_dens = posteriors(gmm, x)
    assert np.all(np.isfinite(log_dens))
    np.testing.assert_allclose(resp.sum(axis=1), 1.0, rtol=1e-12)
    # At x = 40 the nearer component (mean 1) dominates by a factor exp(39.5).
    assert resp[0, 1] > 1 - 1e-15
    assert log_dens[0] == pytest.approx(np.log(0.5) - np.log(2 * np.pi) - 0.5 * 39.0**2, rel=1e-12)


def test_far_terms_as_zero_leave_every_sum_unchanged():
    """Responsibilities below exp(-600) of the largest are 0 (no subnormal arithmetic); the sums are scipy's."""
    from scipy.special import logsumexp as scipy_logsumexp

    rng = np.random.default_rng(17)
    means = np.array([[0.0, 0.0], [40.0, 0.0], [0.0, 60.0]])
    covs = np.array([np.eye(2) * 0.5, np.eye(2), np.eye(2) * 2.0])
    gmm = GMM(np.array([0.5, 0.3, 0.2]), means, covs, np.array([50.0, 30.0, 20.0]))
    x = np.vstack([rng.normal(m, 1.0, size=(30, 2)) for m in means])
    weighted = np.log(gmm.priors) + log_gaussian(x, means, covs)  # (N, K), terms down to about -1800
    assert (weighted - weighted.max(axis=1, keepdims=True) < -745).any()  # exp would underflow
    resp, log_dens = posteriors(gmm, x)
    np.testing.assert_allclose(log_dens, scipy_logsumexp(weighted, axis=1), rtol=1e-15)
    np.testing.assert_allclose(log_density(gmm, x), log_dens, rtol=1e-15)
    exact = np.exp(weighted - log_dens[:, None])
    kept = exact > 1e-250
    np.testing.assert_allclose(resp[kept], exact[kept], rtol=1e-13)
    assert np.all(resp[~kept] < 1e-250) and not np.any((resp > 0) & (resp < 2.3e-308))  # no subnormal


def test_exp_shifted_is_exp_down_to_far_then_zero_beside_a_nan():
    """exp where w >= -600 (numpy's own bits), +0.0 below, NaN kept; a NaN does not switch the guard off."""
    from gesturecli.gmm_density import exp_shifted

    rng = np.random.default_rng(3)
    w = -rng.uniform(0.0, 1500.0, size=(4, 200))
    w[0, :50] = -600.0  # the threshold itself is kept: exp(-600) ~ 2.7e-261, not subnormal
    w[1, 7] = np.nan
    w[2, :] = -np.inf
    got = w.copy()
    exp_shifted(got)
    with np.errstate(invalid="ignore"):
        want = np.where(w >= -600.0, np.exp(w), 0.0)
    want[1, 7] = np.nan
    np.testing.assert_array_equal(got, want)  # NaN where NaN, the rest bit for bit
    assert not np.any((got > 0) & (got < 2.3e-308))  # no subnormal beside the NaN either
    near = -rng.uniform(0.0, 500.0, size=(3, 50))  # none far: plain exp
    got = near.copy()
    exp_shifted(got)
    np.testing.assert_array_equal(got, np.exp(near))


def test_logsumexp_extremes():
    a = np.array([[-1e4, -1e4], [1e4, 1e4], [-np.inf, -np.inf]])
    out = logsumexp(a, axis=1)
    np.testing.assert_allclose(out[:2], [-1e4 + np.log(2), 1e4 + np.log(2)])
    assert out[2] == -np.inf


@pytest.mark.filterwarnings("ignore::gesturecli.gmm.ConvergenceWarning")
def test_em_never_decreases_log_likelihood():
    rng = np.random.default_rng(1)
    x, *_ = _known_mixture(rng)
    for seed in range(5):
        init = kmeans_init(x, 4, np.random.default_rng(seed), reg_covar=0.0)
        res = em(x, init, reg_covar=0.0, tol=1e-12, max_iter=200)
        steps = np.diff(res.log_likelihoods)
        # Monotone up to floating-point rounding of a sum over 900 points.
        assert steps.min() > -1e-10, steps.min()


def test_em_recovers_known_mixture():
    rng = np.random.default_rng(2)
    x, means, covs, weights = _known_mixture(rng, n_per=1000)
    res = fit_gmm(x, 3, seed=0)
    order = [int(np.argmin(np.linalg.norm(res.gmm.means - m, axis=1))) for m in means]
    assert sorted(order) == [0, 1, 2]
    # Sampling error of a mean with ~600..1500 points is ~ sigma / sqrt(n) ~ 0.04.
    np.testing.assert_allclose(res.gmm.means[order], means, atol=0.15)
    np.testing.assert_allclose(res.gmm.priors[order], weights, atol=0.02)
    np.testing.assert_allclose(res.gmm.covariances[order], covs, atol=0.2)
    assert res.converged
    # E_k sums to N.
    assert res.gmm.cumulated_posteriors.sum() == pytest.approx(x.shape[0], rel=1e-12)


def test_em_reaches_scikit_learn_log_likelihood():
    sklearn_mixture = pytest.importorskip("sklearn.mixture")
    rng = np.random.default_rng(3)
    x, *_ = _known_mixture(rng, n_per=200)
    x = np.column_stack([np.tile(np.arange(1.0, 101.0), 6), x])  # time-like first column
    for k in (2, 4, 6):
        init = kmeans_init(x, k, np.random.default_rng(k), reg_covar=1e-6)
        ours = em(x, init, reg_covar=1e-6, tol=1e-10, max_iter=1000)
        ref = sklearn_mixture.GaussianMixture(
            n_components=k, covariance_type="full", reg_covar=1e-6, tol=1e-10, max_iter=1000,
            weights_init=init.priors, means_init=init.means,
            precisions_init=np.linalg.inv(init.covariances),
        ).fit(x)
        ref_ll = float(np.mean(ref.score_samples(x)))
        # Same start, same algorithm: the same local optimum to 1e-6 nats per point.
        assert ours.log_likelihoods[-1] >= ref_ll - 1e-6
        assert average_log_likelihood(ours.gmm, x) == pytest.approx(ref_ll, abs=1e-5)


def _kmeans_one_at_a_time(x, n_clusters, rng, max_iter=100):
    """The straightforward k-means++ and Lloyd loop, one start at a time (gmm.kmeans before it batched starts)."""
    n = x.shape[0]
    scale = x.std(axis=0)
    scale[scale == 0] = 1.0
    z = (x - x.mean(axis=0)) / scale
    centres = np.empty((n_clusters, x.shape[1]))
    centres[0] = z[rng.integers(n)]
    closest = np.sum((z - centres[0]) ** 2, axis=1)
    for c in range(1, n_clusters):
        total = closest.sum()
        idx = rng.integers(n) if total <= 0 else int(rng.choice(n, p=closest / total))
        centres[c] = z[idx]
        closest = np.minimum(closest, np.sum((z - centres[c]) ** 2, axis=1))
    zt = np.ascontiguousarray(z.T)
    labels = np.full(n, -1)
    for _ in range(max_iter):
        dist = ((zt[None, :, :] - centres[:, :, None]) ** 2).sum(axis=1)
        new_labels = np.argmin(dist, axis=0)
        if (np.bincount(new_labels, minlength=n_clusters) == 0).any():
            points = np.arange(n)
            for c in range(n_clusters):
                if not np.any(new_labels == c):
                    new_labels[int(np.argmax(dist[new_labels, points]))] = c
        if np.array_equal(new_labels, labels):
            break
        labels = new_labels
        counts = np.bincount(labels, minlength=n_clusters)
        centres = np.stack([np.bincount(labels, weights=zd, minlength=n_clusters) for zd in zt], axis=1)
        centres /= counts[:, None]
    return labels


@pytest.mark.parametrize("n_clusters, max_iter", [(1, 100), (4, 100), (9, 100), (6, 2)])
def test_kmeans_starts_side_by_side_equal_one_at_a_time(n_clusters, max_iter):
    """kmeans_starts: start i is the straightforward loop's i-th clustering from the same generator."""
    rng = np.random.default_rng(16)
    x, *_ = _known_mixture(rng, n_per=30)
    x = np.vstack([x, np.repeat(x[:1], 12, axis=0)])  # a heap of duplicates: empty clusters to reseed
    got = kmeans_starts(x, n_clusters, np.random.default_rng(4), 7, max_iter)
    ref = np.random.default_rng(4)
    for labels in got:
        np.testing.assert_array_equal(labels, _kmeans_one_at_a_time(x, n_clusters, ref, max_iter))
    assert len({tuple(g) for g in got}) > 1 or n_clusters == 1  # the starts differ


def test_kmeans_is_seeded_and_non_empty():
    rng = np.random.default_rng(4)
    x = rng.standard_normal((200, 3))
    a = kmeans(x, 7, np.random.default_rng(5))
    b = kmeans(x, 7, np.random.default_rng(5))
    np.testing.assert_array_equal(a, b)
    assert set(a) == set(range(7))
    # Duplicated points: more clusters than distinct values still gives non-empty clusters.
    dup = np.repeat(np.array([[0.0, 0.0], [1.0, 1.0]]), 10, axis=0)
    labels = kmeans(dup, 3, np.random.default_rng(0))
    assert set(labels) == {0, 1, 2}


def test_n_parameters_and_bic_closed_form():
    assert n_parameters(1, 1) == 2
    assert n_parameters(3, 5) == 2 + 15 + 45
    x = np.random.default_rng(6).standard_normal((100, 2))
    gmm = GMM(np.array([1.0]), x.mean(axis=0)[None], np.cov(x.T, bias=True)[None], np.array([100.0]))
    expected = -2 * np.sum(multivariate_normal(gmm.means[0], gmm.covariances[0]).logpdf(x)) + 5 * np.log(100)
    assert bic(gmm, x) == pytest.approx(expected, rel=1e-12)


def test_bic_selects_the_true_number_of_components():
    rng = np.random.default_rng(7)
    x, *_ = _known_mixture(rng, n_per=300)
    sel = select_by_bic(x, 6, seed=0)
    assert sel.chosen == 3
    assert sel.ks == [1, 2, 3, 4, 5, 6]
    assert np.argmin(sel.bics) == 2


def test_bic_skips_k_the_data_cannot_support():
    x = np.random.default_rng(8).standard_normal((30, 3))
    sel = select_by_bic(x, 10)
    # 3-D full GMM: 10 parameters per component (minus one prior), so K >= 4 needs > 30 points.
    assert max(sel.ks) <= 3
    assert all("fewer than" in why for k, why in sel.skipped.items() if k >= 4)


def test_too_few_points_is_a_clear_error():
    x = np.random.default_rng(9).standard_normal((10, 4))
    with pytest.raises(DataError, match="fewer than the .* parameters"):
        fit_gmm(x, 3)


def test_singular_covariance_is_reported_not_jittered():
    cov = np.array([[[1.0, 1.0], [1.0, 1.0]]])
    with pytest.raises(NumericalError, match="component 1 is not positive definite"):
        log_gaussian(np.zeros((1, 2)), np.zeros((1, 2)), cov)


def test_duplicated_points_give_model_or_clear_error():
    # 100 copies of 2 distinct points in 2-D: K = 2 collapses without regularisation.
    x = np.repeat(np.array([[0.0, 0.0], [1.0, 2.0]]), 50, axis=0)
    with pytest.raises(NumericalError):
        fit_gmm(x, 2, reg_covar=0.0)
    res = fit_gmm(x, 2, reg_covar=1e-3)
    assert np.all(np.isfinite(res.gmm.covariances))


def test_em_never_decreases_the_log_likelihood_plain_and_direct():
    """EM through the one loop of gmm.em, with the batch M-step and with the direct update's."""
    from gesturecli.incremental import direct_update_em

    rng = np.random.default_rng(12)
    x, *_ = _known_mixture(rng)
    # A poor start (four points of one cluster, unit covariances), so that EM has a long way to climb.
    init = GMM(np.full(4, 0.25), x[:4], np.array([np.eye(3)] * 4), np.full(4, x.shape[0] / 4))
    plain = em(x, init, tol=0.0, max_iter=60)
    steps = np.diff(plain.log_likelihoods)
    assert len(steps) == 60 and np.all(steps >= -1e-12 * np.abs(plain.log_likelihoods[1:]))
    assert plain.log_likelihoods[-1] > plain.log_likelihoods[0] + 0.1
    # Direct update: new points drawn away from the model; the new data's L never decreases.
    new = x[::3] + np.array([1.5, -1.0, 0.5])
    direct = direct_update_em(plain.gmm, x.shape[0], new, reg_covar=1e-6, tol=0.0, max_iter=40)
    steps = np.diff(direct.log_likelihoods)
    assert len(steps) >= 10 and np.all(steps >= -1e-12 * np.abs(direct.log_likelihoods[1:]))
    assert direct.log_likelihoods[-1] > direct.log_likelihoods[0] + 0.01
    assert direct.gmm.cumulated_posteriors.sum() == pytest.approx(x.shape[0] + new.shape[0], rel=1e-12)


def test_starts_run_together_equal_each_run_alone():
    """em_starts: every start's run is em's from it alone; a collapsing start gets its own error."""
    rng = np.random.default_rng(13)
    x, *_ = _known_mixture(rng, n_per=60)
    inits = [kmeans_init(x, 5, np.random.default_rng(s)) for s in range(4)]
    # Start 2 fails: its first component, far from every point, explains none of them.
    bad = GMM(inits[0].priors, np.vstack([[1e3, 1e3, 1e3], inits[0].means[1:]]),
              np.array([np.eye(3) * 1e-2, *inits[0].covariances[1:]]), inits[0].cumulated_posteriors)
    starts = [inits[0], inits[1], bad, inits[2], inits[3]]
    together = em_starts(x, starts, reg_covar=1e-6, tol=1e-8, max_iter=300)
    for init, got in zip(starts, together):
        try:
            alone = em(x, init, reg_covar=1e-6, tol=1e-8, max_iter=300)
        except NumericalError as exc:
            assert isinstance(got, NumericalError) and str(got) == str(exc)
            continue
        # Every operation is per component (no product mixes the rows of two starts): bit for bit.
        assert got.n_iter == alone.n_iter and got.converged == alone.converged
        assert got.log_likelihoods == alone.log_likelihoods
        np.testing.assert_array_equal(got.gmm.means, alone.gmm.means)
        np.testing.assert_array_equal(got.gmm.covariances, alone.gmm.covariances)
        np.testing.assert_array_equal(got.gmm.cumulated_posteriors, alone.gmm.cumulated_posteriors)
    assert isinstance(together[2], NumericalError) and "lost all its datapoints" in str(together[2])
    assert len({r.n_iter for r in together if not isinstance(r, NumericalError)}) > 1  # they stop apart


def test_bic_candidates_run_together_equal_each_k_fitted_alone():
    """select_by_bic runs every K's starts in one EM loop: each K is fit_gmm's for it alone, bit for bit."""
    rng = np.random.default_rng(14)
    x, *_ = _known_mixture(rng, n_per=40)
    x = np.vstack([x, x[:3]])  # duplicated points: some starts of the large K collapse
    sel = select_by_bic(x, 7, seed=3, reg_covar=1e-9, n_init=4, widen=False)
    for k in range(1, 8):
        try:
            alone = fit_gmm(x, k, seed=3, reg_covar=1e-9, n_init=4)
        except NumericalError as exc:
            assert sel.skipped[k] == str(exc)
            continue
        i = sel.ks.index(k)
        assert sel.bics[i] == bic(alone.gmm, x)
        assert sel.log_likelihoods[i] == alone.log_likelihoods[-1]
        if k == sel.chosen:
            np.testing.assert_array_equal(sel.result.gmm.covariances, alone.gmm.covariances)
            assert sel.result.start_log_likelihoods == alone.start_log_likelihoods
    assert sel.ks == sorted(sel.ks) and len(sel.ks) + len(sel.skipped) == 7


def test_convergence_warning_when_max_iter_reached():
    rng = np.random.default_rng(10)
    x, *_ = _known_mixture(rng)
    init = kmeans_init(x, 5, rng)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = em(x, init, tol=0.0, max_iter=3)
    assert not res.converged and res.n_iter == 3
    assert any("did not converge" in str(w.message) for w in caught)


def test_an_empty_component_is_found_beside_a_nan():
    """The M-step's emptiness check: at or below 10 eps N, whatever a NaN elsewhere (a reduction that skips NaN)."""
    from gesturecli.gmm_density import check_not_empty, empty_component_threshold

    n = 100
    edge = empty_component_threshold(n)
    assert edge == pytest.approx(10 * np.finfo(float).eps * n, rel=0)
    for cumulated in ([5.0, edge, 3.0], [np.nan, 5.0, 0.0], [0.0, np.nan]):
        with pytest.raises(NumericalError, match="lost all its datapoints"):
            check_not_empty(np.array(cumulated), n)
    check_not_empty(np.array([5.0, 2 * edge, np.nan]), n)  # a NaN alone is the caller's to name


def test_bic_and_parameter_count_equal_scikit_learns_for_the_same_mixture():
    """BIC (paper 2.3) against scikit-learn's public ``GaussianMixture.bic`` on its own fitted parameters.

    scikit-learn's BIC is ``-2 N score(x) + n_p log N`` with its own full-covariance count of
    free parameters, so equal BICs on the same parameters check both the likelihood term and
    ``n_parameters``; the parameter count is also recovered from the penalty alone.
    """
    sklearn_mixture = pytest.importorskip("sklearn.mixture")
    rng = np.random.default_rng(11)
    x, *_ = _known_mixture(rng, n_per=100)
    for k in (1, 2, 3, 5):
        sk = sklearn_mixture.GaussianMixture(k, covariance_type="full", random_state=0).fit(x)
        ours = GMM(sk.weights_, sk.means_, sk.covariances_, sk.weights_ * x.shape[0])
        assert bic(ours, x) == pytest.approx(sk.bic(x), rel=1e-10)
        n_sk = (sk.bic(x) + 2 * x.shape[0] * sk.score(x)) / np.log(x.shape[0])
        assert n_parameters(k, x.shape[1]) == pytest.approx(n_sk, abs=1e-6)


def test_one_batch_m_step_is_the_papers_from_the_e_step():
    """One EM iteration: pi_k = E_k / N, mu_k and Sigma_k the P_kj-weighted moments (+ r), written out."""
    from gesturecli.gmm import BatchMStep, ConvergenceWarning

    rng = np.random.default_rng(12)
    x, *_ = _known_mixture(rng, n_per=60)  # unequal clusters: priors 0.5, 0.3, 0.2
    init = kmeans_init(x, 3, np.random.default_rng(0), reg_covar=0.0)
    resp, _ = posteriors(init, x)
    e = resp.sum(axis=0)
    means = resp.T @ x / e[:, None]
    r = np.array([0.01, 0.02, 0.03])
    covs = np.array([(resp[:, k, None] * (x - means[k])).T @ (x - means[k]) / e[k] + np.diag(r)
                     for k in range(3)])
    with pytest.warns(ConvergenceWarning):
        res = em(x, init, reg_covar=r, tol=0.0, max_iter=1)
    for got in (res.gmm, BatchMStep(r).step(x, resp)):
        np.testing.assert_allclose(got.priors, e / x.shape[0], rtol=1e-12)
        np.testing.assert_allclose(got.means, means, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(got.covariances, covs, rtol=1e-10, atol=1e-12)


def test_densities_and_bic_do_not_depend_on_the_order_of_the_components():
    rng = np.random.default_rng(13)
    x, means, covs, weights = _known_mixture(rng, n_per=50)
    gmm = GMM(weights, means, covs, weights * x.shape[0])
    perm = [2, 0, 1]
    swapped = GMM(weights[perm], means[perm], covs[perm], weights[perm] * x.shape[0])
    np.testing.assert_allclose(log_density(swapped, x), log_density(gmm, x), rtol=1e-13)
    assert average_log_likelihood(swapped, x) == pytest.approx(average_log_likelihood(gmm, x), rel=1e-13)
    assert bic(swapped, x) == pytest.approx(bic(gmm, x), rel=1e-13)
    np.testing.assert_allclose(posteriors(swapped, x)[0], posteriors(gmm, x)[0][:, perm], atol=1e-13)


def test_non_finite_or_missing_data_and_no_components_are_clear_errors():
    from gesturecli.errors import SettingError
    from gesturecli.incremental import direct_update_em

    x = np.random.default_rng(14).standard_normal((50, 2))
    gmm = GMM(np.array([1.0]), np.zeros((1, 2)), np.eye(2)[None], np.array([50.0]))
    for bad in (np.nan, np.inf):
        y = x.copy()
        y[3, 1] = bad
        for fit, kw in ((fit_gmm, {"n_components": 2}), (select_by_bic, {"kmax": 3}), (em, {"init": gmm}),
                        (direct_update_em, {"gmm": gmm, "n_points": 50, "reg_covar": 0.0, "tol": 1e-6,
                                            "max_iter": 10})):
            with pytest.raises(DataError, match=f"datapoint 4 of 50 is {bad} in dimension 2"):
                fit(**{"x_new" if fit is direct_update_em else "x": y}, **kw)
    with pytest.raises(DataError, match="non-empty"):
        direct_update_em(gmm, 50, np.zeros((0, 2)), reg_covar=0.0, tol=1e-6, max_iter=10)
    with pytest.raises(SettingError, match="n_components 0: must be at least 1"):
        fit_gmm(x, 0)
