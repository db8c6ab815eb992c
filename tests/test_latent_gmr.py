"""PCA latent space (paper 2.2) and GMR (eq. 4, 5, 6) against closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from gesturecli.defaults import FitSettings
from gesturecli.errors import DataError, SettingError
from gesturecli.gmm import GMM
from gesturecli.gmr import conditional_components, gmr, responsibilities
from gesturecli.latent import LatentSpace, choose_dimension, fit_latent_space


def _correlated_postures(rng, n=400, d=8, rank_scales=(3.0, 1.5, 0.6, 0.1, 0.05)):
    basis, _ = np.linalg.qr(rng.standard_normal((d, d)))
    scales = np.zeros(d)
    scales[: len(rank_scales)] = rank_scales
    z = rng.standard_normal((n, d)) * scales
    return z @ basis.T + rng.standard_normal(d)


def test_pca_keeps_98_percent_with_fewest_components():
    rng = np.random.default_rng(0)
    x = _correlated_postures(rng)
    lat = fit_latent_space(x, variance=0.98)
    ratios = lat.eigenvalues / lat.eigenvalues.sum()
    cum = np.cumsum(ratios)
    assert cum[lat.n_latent - 1] >= 0.98
    assert lat.n_latent == 1 or cum[lat.n_latent - 2] < 0.98
    assert lat.retained_variance == pytest.approx(cum[lat.n_latent - 1])
    # Orthonormal rows; eigenvalues equal the sample variance along them.
    np.testing.assert_allclose(lat.projection @ lat.projection.T, np.eye(lat.n_latent), atol=1e-12)
    z = lat.project(x)
    np.testing.assert_allclose(z.var(axis=0, ddof=1), lat.eigenvalues[: lat.n_latent], rtol=1e-10)
    np.testing.assert_allclose(z.mean(axis=0), 0.0, atol=1e-12)


def test_pca_matches_numpy_svd_reference():
    rng = np.random.default_rng(1)
    x = _correlated_postures(rng)
    lat = fit_latent_space(x, n_latent=3)
    _, s, vt = np.linalg.svd(x - x.mean(axis=0), full_matrices=False)
    np.testing.assert_allclose(lat.eigenvalues[:3], s[:3] ** 2 / (x.shape[0] - 1), rtol=1e-10)
    # Same subspace (signs may differ).
    np.testing.assert_allclose(np.abs(lat.projection @ vt[:3].T), np.eye(3), atol=1e-8)


def test_choose_dimension_hand_examples():
    assert choose_dimension(np.array([0.9, 0.08, 0.02]), 0.98) == 2  # 0.98 exactly counts
    assert choose_dimension(np.array([0.9, 0.07, 0.03]), 0.98) == 3
    assert choose_dimension(np.array([1.0, 0.0]), 0.98) == 1
    with pytest.raises(SettingError, match="variance 1.5: must be between"):  # the settings' door, not the core
        FitSettings(variance=1.5)


def test_back_projection_inverts_projection_in_the_subspace():
    rng = np.random.default_rng(2)
    x = _correlated_postures(rng, rank_scales=(2.0, 1.0, 0.5))  # rank 3 exactly
    lat = fit_latent_space(x, variance=0.999999)
    assert lat.n_latent == 3
    np.testing.assert_allclose(lat.back_project(lat.project(x)), x, atol=1e-10)


def test_back_projected_covariance_is_a_transpose_sigma_a():
    rng = np.random.default_rng(3)
    a, _ = np.linalg.qr(rng.standard_normal((5, 2)))
    lat = LatentSpace(mean=np.zeros(5), projection=a.T, eigenvalues=np.ones(5))
    cov = np.array([[[2.0, 0.3], [0.3, 1.0]]])
    out = lat.back_project_covariance(cov)[0]
    np.testing.assert_allclose(out, a @ cov[0] @ a.T, atol=1e-14)
    # Monte Carlo check of eq. (6): samples mapped back have that covariance.
    z = rng.multivariate_normal([0, 0], cov[0], size=200_000)
    emp = np.cov(lat.back_project(z).T)
    np.testing.assert_allclose(emp, out, atol=0.03)


def test_constant_postures_refused():
    with pytest.raises(DataError, match="do not vary"):
        fit_latent_space(np.ones((50, 4)))


def test_constant_joint_is_fine():
    rng = np.random.default_rng(4)
    x = _correlated_postures(rng, d=6)
    x[:, 2] = 0.7
    lat = fit_latent_space(x)
    assert np.all(np.isfinite(lat.projection))
    np.testing.assert_allclose(lat.projection[:, 2], 0.0, atol=1e-8)


def test_gmr_single_gaussian_equals_closed_form_conditional():
    rng = np.random.default_rng(5)
    a = rng.standard_normal((4, 4))
    cov = a @ a.T + np.eye(4)
    mean = rng.standard_normal(4)
    gmm = GMM(np.array([1.0]), mean[None], cov[None], np.array([1.0]))
    t = np.linspace(-2, 2, 7)
    for kind in ("paper", "exact"):
        reg = gmr(gmm, t, covariance=kind)
        for i, ti in enumerate(t):
            exp_mean = mean[1:] + cov[1:, 0] / cov[0, 0] * (ti - mean[0])
            exp_cov = cov[1:, 1:] - np.outer(cov[1:, 0], cov[0, 1:]) / cov[0, 0]
            np.testing.assert_allclose(reg.mean[i], exp_mean, rtol=1e-12)
            np.testing.assert_allclose(reg.covariance[i], exp_cov, rtol=1e-12)


def test_gmr_two_inputs_matches_closed_form():
    rng = np.random.default_rng(6)
    a = rng.standard_normal((5, 5))
    cov = a @ a.T + np.eye(5)
    mean = rng.standard_normal(5)
    gmm = GMM(np.array([1.0]), mean[None], cov[None], np.array([1.0]))
    x_in = rng.standard_normal((3, 2))
    means, covs = conditional_components(gmm, x_in, [0, 1], [2, 3, 4])
    gain = cov[2:, :2] @ np.linalg.inv(cov[:2, :2])
    np.testing.assert_allclose(means[:, 0], mean[2:] + (x_in - mean[:2]) @ gain.T, rtol=1e-12)
    np.testing.assert_allclose(covs[0], cov[2:, 2:] - gain @ cov[:2, 2:], rtol=1e-12)


def test_gmr_mixture_weights_and_covariances():
    # Two components far apart in time: beta is ~one-hot, so both covariance kinds agree there;
    # midway, beta = 1/2 each and the paper's covariance is (S1 + S2) / 4.
    covs = np.array([[[1.0, 0.0], [0.0, 0.5]], [[1.0, 0.0], [0.0, 2.0]]])
    gmm = GMM(np.array([0.5, 0.5]), np.array([[0.0, 1.0], [10.0, -1.0]]), covs, np.array([1.0, 1.0]))
    reg = gmr(gmm, np.array([0.0, 5.0, 10.0]))
    np.testing.assert_allclose(reg.weights.sum(axis=1), 1.0)
    np.testing.assert_allclose(reg.weights[1], [0.5, 0.5], atol=1e-12)
    assert reg.mean[1, 0] == pytest.approx(0.0, abs=1e-12)
    assert reg.covariance[1, 0, 0] == pytest.approx((0.5 + 2.0) / 4)
    exact = gmr(gmm, np.array([5.0]), covariance="exact")
    # Exact: mean of variances plus variance of means = 1.25 + 1.
    assert exact.covariance[0, 0, 0] == pytest.approx(1.25 + 1.0)
    assert reg.mean[0, 0] == pytest.approx(1.0, abs=1e-9)
    assert reg.mean[2, 0] == pytest.approx(-1.0, abs=1e-9)


def test_gmr_responsibilities_do_not_underflow():
    gmm = GMM(np.array([0.5, 0.5]), np.array([[0.0, 0.0], [1.0, 0.0]]),
              np.array([np.eye(2) * 1e-4, np.eye(2) * 1e-4]), np.array([1.0, 1.0]))
    beta = responsibilities(gmm, np.array([[50.0]]), [0])
    assert np.all(np.isfinite(beta)) and beta[0, 1] == pytest.approx(1.0)


def _gmr_reference(gmm, t):
    """GMR (eq. 4, 5 and the sums after them) written out point by point, with scipy's normal density."""
    from scipy.stats import norm

    out = []
    for ti in t:
        w = np.array([p * norm.pdf(ti, m[0], np.sqrt(c[0, 0]))
                      for p, m, c in zip(gmm.priors, gmm.means, gmm.covariances)])
        beta = w / w.sum()
        cm = [m[1:] + c[1:, 0] / c[0, 0] * (ti - m[0]) for m, c in zip(gmm.means, gmm.covariances)]
        cc = [c[1:, 1:] - np.outer(c[1:, 0], c[0, 1:]) / c[0, 0] for c in gmm.covariances]
        mean = sum(b * m for b, m in zip(beta, cm))
        paper = sum(b**2 * c for b, c in zip(beta, cc))
        exact = sum(b * (c + np.outer(m - mean, m - mean)) for b, m, c in zip(beta, cm, cc))
        out.append((beta, mean, paper, exact))
    return out


@pytest.mark.parametrize("q", [1, 2, 3, 4])
def test_gmr_of_a_mixture_with_unequal_priors_matches_the_written_out_equations(q):
    """beta_k weighs pi_k (eq. 5), and both covariances, on every output-size path of ``exact_covariance``."""
    rng = np.random.default_rng(20 + q)
    k, d = 3, q + 1
    a = rng.standard_normal((k, d, d))
    covs = a @ np.transpose(a, (0, 2, 1)) + 0.5 * np.eye(d)
    means = rng.standard_normal((k, d))
    means[:, 0] = [0.0, 0.8, 1.6]  # overlapping in time: every beta_k matters somewhere
    priors = np.array([0.6, 0.1, 0.3])
    gmm = GMM(priors, means, covs, priors * 100)
    t = np.linspace(-1.0, 3.0, 9)
    paper, exact = gmr(gmm, t), gmr(gmm, t, covariance="exact")
    for i, (beta, mean, cov_paper, cov_exact) in enumerate(_gmr_reference(gmm, t)):
        np.testing.assert_allclose(paper.weights[i], beta, rtol=1e-10)
        np.testing.assert_allclose(paper.mean[i], mean, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(paper.covariance[i], cov_paper, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(exact.covariance[i], cov_exact, rtol=1e-10, atol=1e-12)
    # The order of the components is not part of the model.
    perm = [1, 2, 0]
    swapped = gmr(GMM(priors[perm], means[perm], covs[perm], priors[perm] * 100), t, covariance="exact")
    np.testing.assert_allclose(swapped.mean, exact.mean, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(swapped.covariance, exact.covariance, rtol=1e-12, atol=1e-14)
