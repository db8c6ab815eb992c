"""Gaussian mixture regression (paper 2.4, eq. 4 and 5).

Given a GMM of the joint density of input (time) and output (latent posture)
variables, GMR gives at each input value the conditional expectation of the
output and a covariance. Everything is vectorised over the query points; the
responsibilities beta_k of eq. (5) are computed in log space.

Pure numpy, no I/O.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gesturecli.errors import DataError, NumericalError
from gesturecli.gmm import GMM, log_gaussian, logsumexp

#: Covariance estimates GMR can return.
COVARIANCE_KINDS = ("paper", "exact")


@dataclass(frozen=True, eq=False)  # arrays: == has no truth value, hashing is by identity
class Regression:
    """Output of :func:`gmr`.

    Attributes
    ----------
    mean : ndarray, shape (T, q)
        Expected output at each query point, the hat xi_s of the paper.
    covariance : ndarray, shape (T, q, q)
        Covariance at each query point, hat Sigma_ss.
    weights : ndarray, shape (T, K)
        The beta_k of eq. (5) at each query point.
    """

    mean: np.ndarray
    covariance: np.ndarray
    weights: np.ndarray


def conditional_components(
    gmm: GMM, x_in: np.ndarray, in_idx: Sequence[int], out_idx: Sequence[int]
) -> tuple[np.ndarray, np.ndarray]:
    """Per-component conditional Gaussians p(xi_s | xi_t, k), eq. (4).

    ``hat xi_{s,k} = mu_{s,k} + Sigma_{st,k} Sigma_{tt,k}^-1 (xi_t - mu_{t,k})`` and
    ``hat Sigma_{ss,k} = Sigma_{ss,k} - Sigma_{st,k} Sigma_{tt,k}^-1 Sigma_{ts,k}``.

    Parameters
    ----------
    gmm : GMM
    x_in : ndarray, shape (T, p)
    in_idx, out_idx : sequences of int
        Indices of the p input and q output dimensions.

    Returns
    -------
    means : ndarray, shape (T, K, q)
    covariances : ndarray, shape (K, q, q)
        Independent of the query point.
    """
    i, o = np.asarray(in_idx), np.asarray(out_idx)
    mu_t = gmm.means[:, i]
    mu_s = gmm.means[:, o]
    s_st = gmm.covariances[:, o[:, None], i[None, :]]
    s_ss = gmm.covariances[:, o[:, None], o[None, :]]
    gain = _gains(gmm, i, o)
    if len(i) == 1:  # one input (time): the einsum below is one product, done along T (faster)
        d = x_in[:, 0] - mu_t[:, 0][:, None]  # (K, T)
        by_k = gain[:, :, 0, None] * d[:, None, :]
        by_k += mu_s[:, :, None]
        means = np.ascontiguousarray(np.transpose(by_k, (2, 0, 1)))
    else:
        diff = x_in[:, None, :] - mu_t[None, :, :]  # (T, K, p)
        means = mu_s[None] + np.einsum("kqp,tkp->tkq", gain, diff)
    covs = s_ss - np.einsum("kqp,ksp->kqs", gain, s_st)
    return means, covs


def _gains(gmm: GMM, i: np.ndarray, o: np.ndarray) -> np.ndarray:
    """The regression gains ``G_k = Sigma_{st,k} Sigma_{tt,k}^-1`` of eq. (4), shape (K, q, p)."""
    s_tt = gmm.covariances[:, i[:, None], i[None, :]]
    s_st = gmm.covariances[:, o[:, None], i[None, :]]
    try:
        return np.transpose(np.linalg.solve(s_tt, np.transpose(s_st, (0, 2, 1))), (0, 2, 1))
    except np.linalg.LinAlgError:
        raise NumericalError("an input covariance Sigma_tt of the model is singular") from None


def _query(gmm: GMM, x_in, in_idx, out_idx) -> tuple[np.ndarray, list[int], list[int]]:
    """Query points as (T, p) and the input and output dimensions (default: time in, the rest out)."""
    in_idx = list(in_idx)
    if out_idx is None:
        out_idx = [d for d in range(gmm.n_dims) if d not in in_idx]
    x_in = np.asarray(x_in, dtype=float)
    if x_in.ndim == 1:
        x_in = x_in[:, None]
    return x_in, in_idx, list(out_idx)


def responsibilities(gmm: GMM, x_in: np.ndarray, in_idx: Sequence[int]) -> np.ndarray:
    """Weights beta_k(xi_t) of eq. (5), computed in log space.

    ``beta_k = pi_k N(xi_t; mu_{t,k}, Sigma_{tt,k}) / sum_i pi_i N(xi_t; mu_{t,i}, Sigma_{tt,i})``.

    Parameters
    ----------
    gmm : GMM
    x_in : ndarray, shape (T, p)
    in_idx : sequence of int

    Returns
    -------
    ndarray, shape (T, K)
        Rows sum to one.
    """
    i = np.asarray(in_idx)
    log_w = log_gaussian(x_in, gmm.means[:, i], gmm.covariances[:, i[:, None], i[None, :]])
    with np.errstate(divide="ignore"):
        log_w = log_w + np.log(gmm.priors)
    return np.exp(log_w - logsumexp(log_w, axis=1)[:, None])


def gmr(
    gmm: GMM,
    x_in: np.ndarray,
    in_idx: Sequence[int] = (0,),
    out_idx: Sequence[int] | None = None,
    covariance: str = "paper",
) -> Regression:
    """Gaussian mixture regression of the outputs on the inputs (paper 2.4).

    ``hat xi_s = sum_k beta_k hat xi_{s,k}``. The covariance is the paper's
    ``hat Sigma_ss = sum_k beta_k^2 hat Sigma_{ss,k}`` (``covariance="paper"``,
    the covariance of a beta-weighted average of independent component
    estimates), or the exact covariance of the conditional mixture
    ``sum_k beta_k (hat Sigma_{ss,k} + hat xi_{s,k} hat xi_{s,k}^T) - hat xi_s hat xi_s^T``
    (``covariance="exact"``), which also counts the spread between components.

    Parameters
    ----------
    gmm : GMM
    x_in : array_like, shape (T,) or (T, p)
        Query input values (time steps for a gesture model).
    in_idx : sequence of int
        Input dimensions, default the first (time).
    out_idx : sequence of int, optional
        Output dimensions, default all the others.
    covariance : {"paper", "exact"}

    Returns
    -------
    Regression
    """
    if covariance not in COVARIANCE_KINDS:
        raise DataError(f"covariance must be one of {COVARIANCE_KINDS}, got {covariance!r}")
    x_in, in_idx, out_idx = _query(gmm, x_in, in_idx, out_idx)
    beta = responsibilities(gmm, x_in, in_idx)
    comp_means, comp_covs = conditional_components(gmm, x_in, in_idx, out_idx)
    mean = np.einsum("tk,tkq->tq", beta, comp_means)
    if covariance == "paper":
        cov = np.einsum("tk,kqs->tqs", beta**2, comp_covs)
    else:
        cov = exact_covariance(beta, comp_means, comp_covs, mean)
    return Regression(mean=mean, covariance=cov, weights=beta)


def exact_covariance(beta: np.ndarray, comp_means: np.ndarray, comp_covs: np.ndarray,
                     mean: np.ndarray) -> np.ndarray:
    """The exact covariance of the conditional mixture (:func:`gmr`'s ``covariance="exact"``).

    ``sum_k beta_k (hat Sigma_{ss,k} + hat xi_{s,k} hat xi_{s,k}^T) - hat xi_s hat xi_s^T``,
    symmetrised, bit for bit the einsums ``tk,kqs->tqs``, ``tk,tkq,tks->tqs`` and ``tq,ts->tqs``
    (kept in tests). With two or more outputs those einsums add the K components' terms one
    after the other, which the loop over k below does on (q, q, T) arrays: about twice as fast
    for q = 2, a fifth faster for q = 3, slower from q = 4 on, where the einsums are kept, as
    they are for one output (where they are dot products).

    Parameters
    ----------
    beta : ndarray, shape (T, K)
    comp_means : ndarray, shape (T, K, q)
    comp_covs : ndarray, shape (K, q, q)
    mean : ndarray, shape (T, q)

    Returns
    -------
    ndarray, shape (T, q, q)
    """
    n_comp, q = comp_means.shape[1:]
    if not 2 <= q <= 3:
        second = np.einsum("tk,kqs->tqs", beta, comp_covs) + np.einsum(
            "tk,tkq,tks->tqs", beta, comp_means, comp_means
        )
        cov = second - np.einsum("tq,ts->tqs", mean, mean)
        return 0.5 * (cov + np.transpose(cov, (0, 2, 1)))
    b = np.ascontiguousarray(beta.T)  # (K, T)
    m = np.ascontiguousarray(np.transpose(comp_means, (1, 2, 0)))  # (K, q, T)
    w = b[:, None, :] * m  # beta_k hat xi_{s,k}: the three-operand einsum's first product
    s1 = comp_covs[0][:, :, None] * b[0]
    s2 = w[0][:, None, :] * m[0][None, :, :]
    for k in range(1, n_comp):
        s1 += comp_covs[k][:, :, None] * b[k]
        s2 += w[k][:, None, :] * m[k][None, :, :]
    mt = mean.T
    cov = (s1 + s2) - mt[:, None, :] * mt[None, :, :]
    cov = 0.5 * (cov + np.transpose(cov, (1, 0, 2)))
    return np.ascontiguousarray(np.transpose(cov, (2, 0, 1)))


def gmr_mean_derivative(
    gmm: GMM,
    x_in: np.ndarray,
    in_idx: Sequence[int] = (0,),
    out_idx: Sequence[int] | None = None,
) -> np.ndarray:
    """Derivative of the GMR mean (eq. 4, 5) with respect to the inputs, in closed form.

    With ``hat xi_s = sum_k beta_k hat xi_{s,k}``, ``hat xi_{s,k}`` affine in the input with
    gain ``G_k = Sigma_{st,k} Sigma_{tt,k}^-1`` (eq. 4) and ``beta_k`` the normalised weights of
    eq. (5): ``d beta_k = beta_k (g_k - sum_j beta_j g_j)`` with
    ``g_k = -Sigma_{tt,k}^-1 (xi_t - mu_{t,k})`` (the gradient of ``log N(xi_t; mu_{t,k},
    Sigma_{tt,k})``), so ``d hat xi_s = sum_k hat xi_{s,k} d beta_k^T + sum_k beta_k G_k``.
    For a gesture model (input: the time step) it is the velocity of the reproduction per step.

    Parameters
    ----------
    gmm : GMM
    x_in : array_like, shape (T,) or (T, p)
    in_idx : sequence of int
        Input dimensions, default the first (time).
    out_idx : sequence of int, optional
        Output dimensions, default all the others.

    Returns
    -------
    ndarray, shape (T, q, p)
        ``d hat xi_s / d xi_t`` at each query point.
    """
    x_in, in_idx, out_idx = _query(gmm, x_in, in_idx, out_idx)
    i = np.asarray(in_idx)
    beta = responsibilities(gmm, x_in, in_idx)
    comp_means, _ = conditional_components(gmm, x_in, in_idx, out_idx)
    gain = _gains(gmm, i, np.asarray(out_idx))
    s_tt = gmm.covariances[:, i[:, None], i[None, :]]
    diff = x_in[:, None, :] - gmm.means[None, :, i]  # (T, K, p)
    grad = -np.einsum("kpr,tkr->tkp", np.linalg.inv(s_tt), diff)  # s_tt is invertible: _gains solved it
    d_beta = beta[:, :, None] * (grad - np.einsum("tk,tkp->tp", beta, grad)[:, None, :])
    return np.einsum("tkq,tkp->tqp", comp_means, d_beta) + np.einsum("tk,kqp->tqp", beta, gain)
