"""The recognition calibration: its grid interpolation of GMR, its noise roots, against the old calibration.

References kept here: the einsum of eq. (4) (for one input in
:func:`gesturecli.gmr.conditional_components`), the einsums of the exact GMR covariance, ``gmr``
evaluated exactly at the warped times, and the calibration as it was written before the grid
(``straightforward_repetition_log_likelihoods`` of tests/calibration_reference.py: GMR at every
warped time, eigen-decomposition roots), which the new calibration must agree with.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from calibration_reference import straightforward_repetition_log_likelihoods
from synthetic import synthetic_demonstration

from gesturecli.defaults import DEFAULT_RECOGNITION_QUANTILE
from gesturecli.gmm import GMM
from gesturecli.gmr import conditional_components, exact_covariance, gmr
from gesturecli.model import fit_model, model_time
from gesturecli.recognition import (
    CALIBRATION_GRID,
    RepetitionSpread,
    grid_weights,
    interpolate_columns,
    noise_roots,
    predicted_repetition_log_likelihoods,
    recognition_threshold,
    regression_at,
    regression_grid,
    smooth_intervals,
    time_grid,
    timing_warps,
)


@pytest.mark.parametrize("k", [1, 3, 8])
def test_one_input_conditional_means_equal_the_einsum(k):
    rng = np.random.default_rng(k)
    x = rng.normal(size=(k, 4, 4))
    gmm = GMM(np.full(k, 1.0 / k), rng.normal(size=(k, 4)), x @ np.transpose(x, (0, 2, 1)) + np.eye(4),
              np.ones(k))
    t = rng.uniform(-2, 2, size=(500, 1))
    means, _ = conditional_components(gmm, t, [0], [1, 2, 3])
    i, o = np.array([0]), np.array([1, 2, 3])
    gain = np.transpose(np.linalg.solve(gmm.covariances[:, i[:, None], i[None, :]],
                                        np.transpose(gmm.covariances[:, o[:, None], i[None, :]], (0, 2, 1))),
                        (0, 2, 1))
    expected = gmm.means[None, :, o] + np.einsum("kqp,tkp->tkq", gain, t[:, None, :] - gmm.means[None, :, i])
    assert np.array_equal(means, expected)


@pytest.mark.parametrize("q", [1, 2, 3, 4])
@pytest.mark.parametrize("k", [1, 2, 5, 9])
def test_exact_covariance_equals_the_einsums(k, q):
    """The loop over components gives the einsums of the exact GMR covariance bit for bit."""
    rng = np.random.default_rng(10 * k + q)
    for n in (1, 7, 3000):
        beta = rng.random((n, k))
        beta /= beta.sum(axis=1, keepdims=True)
        comp_means = rng.normal(size=(n, k, q)) * 3.0
        x = rng.normal(size=(k, q, q))
        comp_covs = x @ np.transpose(x, (0, 2, 1))
        mean = np.einsum("tk,tkq->tq", beta, comp_means)
        second = np.einsum("tk,kqs->tqs", beta, comp_covs) + np.einsum(
            "tk,tkq,tks->tqs", beta, comp_means, comp_means)
        expected = second - np.einsum("tq,ts->tqs", mean, mean)
        expected = 0.5 * (expected + np.transpose(expected, (0, 2, 1)))
        got = exact_covariance(beta, comp_means, comp_covs, mean)
        assert got.shape == (n, q, q) and got.flags.c_contiguous
        assert np.array_equal(got, expected), (n, k, q)


def _model(latent: int, n_demos: int = 2, components: int = 4):
    demos = [synthetic_demonstration(2, seed=s, n_samples=100) for s in range(n_demos)]
    # a plain PCA: the reference calibration (tests/calibration_reference.py) predates the residual term
    model = fit_model(demos, n_latent=latent, n_components=components, n_init=1, residual=False)
    assert model.gmm.n_dims == latent + 1
    return model


@pytest.mark.parametrize("latent", [1, 2, 3])
def test_grid_interpolation_matches_gmr_at_the_warped_times(latent):
    """Mean and noise covariance from the grid against gmr evaluated exactly at every tau.

    Errors measured in the noise's own metric (whitened by the exact covariance's Cholesky factor
    L): the mean's ``|L^-1 (m_grid - m)|`` in noise standard deviations, the covariance's largest
    ``|eig(L^-1 R R^T L^-T - I)|``. On the 30 sample-gesture models and the start-up bench's
    both stay below 1.3e-3 (docs/method.md#recognition); 5e-3 moves a repetition's L by about
    1e-2 nat at most, a tenth of the threshold's own sampling spread.
    """
    model = _model(latent, components=5)
    tau = timing_warps(model.steps, 200, 0.15, np.random.default_rng(4)).ravel()
    grid = regression_grid(model)
    at, reference = regression_at(model, grid, tau), grid[3]
    q = latent
    mean, root = at[:q].T, at[q:].T.reshape(-1, q, q)
    cov = root @ np.transpose(root, (0, 2, 1))
    exact = gmr(model.gmm, tau, covariance="exact")
    chol = np.linalg.cholesky(exact.covariance)
    mean_err = np.linalg.norm(np.linalg.solve(chol, (mean - exact.mean)[..., None])[..., 0], axis=1)
    inv = np.linalg.inv(chol)
    cov_err = np.abs(np.linalg.eigvalsh(inv @ (cov - exact.covariance) @ np.transpose(inv, (0, 2, 1))))
    assert mean_err.max() < 5e-3 and cov_err.max() < 5e-3
    assert mean_err.max() > 0  # the interpolation is not GMR itself: the test measures something
    np.testing.assert_allclose(reference, gmr(model.gmm, model_time(model.steps)).mean, rtol=0, atol=1e-12)


def test_grid_weights_place_times_on_the_grid():
    steps = 7
    g = time_grid(steps)
    assert len(g) == CALIBRATION_GRID * (steps - 1) + 1 and g[0] == 1.0 and g[-1] == steps
    assert np.array_equal(g[::CALIBRATION_GRID], model_time(steps))
    tau = np.concatenate([g, np.random.default_rng(0).uniform(1, steps, 500), [1.0, steps, steps + 1e-12]])
    lo, f = grid_weights(tau, steps)
    assert lo.min() >= 0 and lo.max() == len(g) - 2 and np.all((f >= 0) & (f <= 1))
    np.testing.assert_allclose(g[lo] + f * (g[lo + 1] - g[lo]), np.clip(tau, 1, steps), rtol=0, atol=1e-12)
    lo1, f1 = grid_weights(np.array([1.0]), 1)  # one step: a one-point grid
    assert lo1.tolist() == [0] and f1.tolist() == [0.0]
    table = np.array([[2.0], [3.0]])
    assert interpolate_columns(table, table, lo1, f1).tolist() == [[2.0], [3.0]]


def test_interpolate_columns_is_linear_between_start_and_end():
    start = np.array([[0.0, 10.0, 20.0], [1.0, 1.0, 1.0]])
    end = np.array([[10.0, 20.0, 20.0], [3.0, -1.0, 1.0]])
    got = interpolate_columns(start, end, np.array([0, 1, 1, 2]), np.array([0.25, 0.0, 0.5, 1.0]))
    np.testing.assert_allclose(got, [[2.5, 10.0, 15.0, 20.0], [1.5, 1.0, 0.0, 1.0]], rtol=0, atol=1e-15)


def test_noise_roots_are_eigen_roots():
    """R = V diag(sqrt w): R R^T = Sigma and orthogonal columns of squared norms the eigenvalues."""
    rng = np.random.default_rng(5)
    x = rng.normal(size=(50, 3, 4))
    cov = x @ np.transpose(x, (0, 2, 1))
    roots = noise_roots(cov)
    np.testing.assert_allclose(roots @ np.transpose(roots, (0, 2, 1)), cov, rtol=1e-10, atol=1e-12)
    gram = np.transpose(roots, (0, 2, 1)) @ roots
    w = np.linalg.eigvalsh(cov)
    np.testing.assert_allclose(gram, w[:, :, None] * np.eye(3), rtol=1e-10, atol=1e-10)


def test_noise_roots_clip_negative_eigenvalues():
    """A matrix that is not positive semi-definite: its negative eigenvalue is clipped at 0, nothing added."""
    rng = np.random.default_rng(6)
    x = rng.normal(size=(20, 2, 3))
    cov = x @ np.transpose(x, (0, 2, 1))
    cov[7] = [[1.0, 2.0], [2.0, 1.0]]  # eigenvalues 3 and -1
    roots = noise_roots(cov)
    assert np.all(np.isfinite(roots))
    rr = roots @ np.transpose(roots, (0, 2, 1))
    keep = np.arange(20) != 7
    np.testing.assert_allclose(rr[keep], cov[keep], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(rr[7], [[1.5, 1.5], [1.5, 1.5]], atol=1e-12)  # 3 u u^T, u = (1, 1)/sqrt 2


def test_smooth_intervals_find_sign_flips_and_turns():
    angle = np.array([0.0, 0.01, 0.02, 0.2, 0.21, 0.22])  # a turn of 0.18 rad between points 2 and 3
    c, s = np.cos(angle), np.sin(angle)
    v = np.stack([np.stack([c, -s], axis=1), np.stack([s, c], axis=1)], axis=1)  # rotations, (6, 2, 2)
    v[4, :, 1] *= -1  # a sign flip of the second eigenvector at point 4
    assert smooth_intervals(v).tolist() == [True, True, False, False, False, True]


def test_calibration_of_a_model_whose_gmr_covariance_is_not_positive_definite():
    """A one-component model with a far mean and a tiny conditional variance: the exact GMR
    covariance (second moment minus the squared mean) rounds to zero, a Cholesky factor does
    not exist; the eigen-roots are zero and L stays finite."""
    cov = np.array([[4.0, 1.0], [1.0, 0.25 + 1e-12]])  # the output follows time almost exactly
    gmm = GMM(np.ones(1), np.array([[50.0, 1e6]]), cov[None], np.ones(1))
    model = dataclasses.replace(_model(1), gmm=gmm)
    grid_cov = gmr(gmm, time_grid(model.steps), covariance="exact").covariance
    assert np.linalg.eigvalsh(grid_cov).min() <= 0
    with pytest.raises(np.linalg.LinAlgError):
        np.linalg.cholesky(grid_cov)
    lls = predicted_repetition_log_likelihoods(model, 50, RepetitionSpread(), seed=0)
    assert lls.shape == (50,) and np.all(np.isfinite(lls))


@pytest.mark.parametrize("latent", [1, 2, 3])
def test_calibration_gives_the_old_draws_up_to_the_interpolation(latent):
    """The random draws are the old calibration's, in the same order, and the roots are the same
    eigen-roots, so L moves by the grid interpolation only (on the sample gestures' 30 models the
    thresholds by at most 4e-4 nat). A few repetitions differ more: where LAPACK's sign of an
    eigenvector flips at a warped time between two grid points that agree, the old calibration
    drew that point's noise with the other sign (the same distribution)."""
    model = _model(latent, components=5)
    spread = RepetitionSpread().for_model(model.n_demonstrations)
    for seed in (0, 3):
        ours = predicted_repetition_log_likelihoods(model, 200, spread, seed=seed)
        old = straightforward_repetition_log_likelihoods(model, 200, spread, seed=seed)
        assert np.mean(np.abs(ours - old) < 5e-3) >= 0.95
        q = DEFAULT_RECOGNITION_QUANTILE
        assert abs(np.quantile(ours, q) - np.quantile(old, q)) < 5e-3
        assert not np.array_equal(ours, old)


def _thresholds(fn, model, seeds):
    spread = RepetitionSpread().for_model(model.n_demonstrations)
    return np.array([np.quantile(fn(model, 200, spread, seed=s), DEFAULT_RECOGNITION_QUANTILE)
                     for s in seeds])


@pytest.mark.parametrize("latent", [2, 3])
def test_thresholds_agree_with_the_old_calibration_statistically(latent):
    """Over 12 seeds each, the new thresholds' mean is within 4 standard errors of the old
    calibration's, and their seed-to-seed spreads are alike (the old one's spread is the
    threshold's own sampling noise): the same statistic, not bit for bit."""
    model = _model(latent, n_demos=3, components=5)
    seeds = range(12)
    old = _thresholds(straightforward_repetition_log_likelihoods, model, seeds)
    new = _thresholds(predicted_repetition_log_likelihoods, model, seeds)
    se = np.sqrt((old.var(ddof=1) + new.var(ddof=1)) / len(seeds))
    assert abs(new.mean() - old.mean()) < 4 * se, (new.mean(), old.mean(), se)
    assert 0.4 < new.std(ddof=1) / old.std(ddof=1) < 2.5
    assert not np.allclose(new, old, rtol=0, atol=1e-6)
    assert np.isfinite(recognition_threshold(model))
