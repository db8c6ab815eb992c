"""Gaussian mixture model: densities, EM, k-means start and BIC (paper 2.3).

All densities are computed in log space from Cholesky factors of the
covariances and combined with log-sum-exp, so hundreds of points in several
dimensions never underflow (the responsibilities of a point far from every
component are still well defined). A covariance that is not positive definite
raises :class:`~gesturecli.errors.NumericalError` with the component's index:
no jitter is ever added silently; the only regulariser is the documented
``reg_covar`` added to every covariance's diagonal in the M-step: one value
for every dimension, or one per dimension (by default a fraction of the
training data's variance in each dimension, :func:`scale_aware_reg_covar`).

This module is pure numpy (no scipy import) so that the command line starts
quickly; it does no file I/O.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field, replace
from itertools import groupby
from typing import ClassVar, Protocol

import numpy as np

from gesturecli.defaults import (  # noqa: F401 - re-exported: the defaults' home is gesturecli.defaults
    DEFAULT_MAX_ITER,
    DEFAULT_N_INIT,
    DEFAULT_REG_COVAR,
    DEFAULT_REG_FRACTION,
    DEFAULT_TOL,
)
from gesturecli.errors import DataError, NumericalError

_LOG_2PI = np.log(2.0 * np.pi)
_EPS = float(np.finfo(float).eps)
#: Relative difference of final log-likelihoods below which two k-means starts are a tie.
_TIE = 1e-12
#: ``log(pi_k N_k) - max_i log(pi_i N_i)`` below which a responsibility is taken as 0 (exp < 1e-260).
#: The sums it enters (over components, which include exp(0) = 1, and the M-step's over points,
#: at least the empty-component threshold) are the same to the last bit; without it, exp and every
#: product of the responsibilities take the processor's slow path for subnormal numbers
#: (below 2.2e-308), up to a hundred times slower.
_FAR = -600.0
#: Largest M N K of a matrix product that OpenBLAS computes on one thread (its default threshold):
#: larger products are split so that no call wakes threads that then spin on a shared machine.
_GEMM_SIZE = 4 * 65536
#: Number of points from which :func:`_deviations` subtracts with numpy's broadcasting.
LONG_ROWS = 4096


class ConvergenceWarning(UserWarning):
    """EM stopped at ``max_iter`` before meeting the convergence test."""


@dataclass(frozen=True, eq=False)  # arrays: == has no truth value, hashing is by identity
class GMM:
    """Parameters of a Gaussian mixture, ``{pi_k, mu_k, Sigma_k, E_k}`` (paper 2.3).

    Parameters
    ----------
    priors : ndarray, shape (K,)
        Prior probabilities pi_k, summing to one.
    means : ndarray, shape (K, D)
        Mean vectors mu_k.
    covariances : ndarray, shape (K, D, D)
        Covariance matrices Sigma_k, symmetric positive definite.
    cumulated_posteriors : ndarray, shape (K,)
        E_k = sum_j p(k | xi_j) over the data the model was trained on; they
        sum to the number of datapoints N.
    """

    priors: np.ndarray
    means: np.ndarray
    covariances: np.ndarray
    cumulated_posteriors: np.ndarray

    def __post_init__(self) -> None:
        priors = np.asarray(self.priors, dtype=float)
        means = np.asarray(self.means, dtype=float)
        covs = np.asarray(self.covariances, dtype=float)
        post = np.asarray(self.cumulated_posteriors, dtype=float)
        k, d = means.shape if means.ndim == 2 else (None, None)
        if (
            k is None
            or priors.shape != (k,)
            or covs.shape != (k, d, d)
            or post.shape != (k,)
        ):
            raise DataError(
                "inconsistent GMM shapes: priors "
                f"{priors.shape}, means {means.shape}, covariances {covs.shape}, "
                f"cumulated posteriors {post.shape}"
            )
        for name, arr in (("priors", priors), ("means", means), ("covariances", covs),
                          ("cumulated posteriors", post)):
            if not np.isfinite(arr).all():
                raise NumericalError(f"GMM {name} contain NaN or Inf")
        object.__setattr__(self, "priors", priors)
        object.__setattr__(self, "means", means)
        object.__setattr__(self, "covariances", covs)
        object.__setattr__(self, "cumulated_posteriors", post)

    @property
    def n_components(self) -> int:
        """Number of components K."""
        return int(self.priors.shape[0])

    @property
    def n_dims(self) -> int:
        """Dimension D of the modelled variables (time plus latent posture)."""
        return int(self.means.shape[1])


def n_parameters(n_components: int, n_dims: int) -> int:
    """Number of free parameters of a full-covariance GMM.

    ``(K - 1)`` priors, ``K D`` means and ``K D (D + 1) / 2`` covariance
    entries; the count used by BIC and by the "fewer points than parameters"
    check.
    """
    return (n_components - 1) + n_components * n_dims + n_components * n_dims * (n_dims + 1) // 2


def logsumexp(a: np.ndarray, axis: int = -1) -> np.ndarray:
    """``log(sum(exp(a), axis))`` without overflow or underflow.

    Rows that are all ``-inf`` give ``-inf``.
    """
    amax = np.max(a, axis=axis, keepdims=True)
    amax = np.where(np.isfinite(amax), amax, 0.0)
    shifted = a - amax
    far = shifted < _FAR  # exp below 1e-260 beside exp(0) = 1: 0 gives the same sum, and fast
    np.maximum(shifted, _FAR, out=shifted)
    np.exp(shifted, out=shifted)
    np.copyto(shifted, 0.0, where=far)
    with np.errstate(divide="ignore"):
        out = np.log(np.sum(shifted, axis=axis, keepdims=True)) + amax
    return np.squeeze(out, axis=axis)


def cholesky_factors(covariances: np.ndarray) -> np.ndarray:
    """Lower Cholesky factors of every covariance matrix, in one stacked call.

    Parameters
    ----------
    covariances : ndarray, shape (K, D, D)

    Returns
    -------
    ndarray, shape (K, D, D)
        L_k with ``L_k @ L_k.T == Sigma_k``.

    Raises
    ------
    NumericalError
        If a covariance is not symmetric positive definite, naming the first
        such component.
    """
    try:
        return np.linalg.cholesky(covariances)
    except np.linalg.LinAlgError:
        pass
    for k, cov in enumerate(covariances):
        try:
            np.linalg.cholesky(cov)
        except np.linalg.LinAlgError:
            eig = np.linalg.eigvalsh(0.5 * (cov + cov.T))
            raise NumericalError(
                f"covariance of component {k + 1} is not positive definite "
                f"(smallest eigenvalue {eig[0]:.3g}): the component has collapsed onto "
                "too few points; use fewer components (--components, --kmax), fewer latent dimensions "
                "(--latent-dims), more points per demonstration (--steps) or a larger --reg-covar"
            ) from None
    raise NumericalError("a covariance is not positive definite")  # pragma: no cover


def log_gaussian(x: np.ndarray, means: np.ndarray, covariances: np.ndarray) -> np.ndarray:
    """Log of the Gaussian densities N(x_j; mu_k, Sigma_k) of eq. (2), all K at once.

    Computed as ``-1/2 (D log 2 pi + log|Sigma_k| + ||L_k^-1 (x_j - mu_k)||^2)``
    from the Cholesky factors L_k (:func:`cholesky_factors`), so it neither
    underflows nor overflows: ``log|Sigma_k|`` is twice the sum of the log of
    L_k's diagonal, the K triangular factors are inverted in one batched
    call and ``L_k^-1 (x_j - mu_k) = L_k^-1 x_j - L_k^-1 mu_k`` is one matrix
    product of the K inverse factors, stacked, with the data.

    Parameters
    ----------
    x : ndarray, shape (N, D)
    means : ndarray, shape (K, D)
    covariances : ndarray, shape (K, D, D)

    Returns
    -------
    ndarray, shape (N, K)
        ``log N(x_j; mu_k, Sigma_k)`` (a transposed view of a (K, N) array).
    """
    return _log_gaussian_kn(np.atleast_2d(np.asarray(x, dtype=float)), means, covariances).T


def _log_gaussian_kn(x: np.ndarray, means: np.ndarray, covariances: np.ndarray) -> np.ndarray:
    """:func:`log_gaussian` as a (K, N) array: reductions over K then run along rows."""
    return _log_gaussian_t(_augmented(x), means, covariances)


def _augmented(x: np.ndarray) -> np.ndarray:
    """``[x^T; 1]``, shape (D + 1, N), C-contiguous: the data as :func:`_deviations` takes them."""
    out = np.empty((x.shape[1] + 1, x.shape[0]))
    out[:-1] = x.T
    out[-1] = 1.0
    return out


def _deviations(xt1: np.ndarray, means: np.ndarray) -> np.ndarray:
    """``xi_j - mu_k`` for every component and point, shape (K, D, N), from ``xt1`` = :func:`_augmented`.

    Below :data:`LONG_ROWS` points, matrix products ``[I | -mu_k] [xi_j; 1]``: every entry is
    ``1 x xi_jd + (-mu_kd) x 1`` plus exact zeros, so it is the subtraction
    ``xi_jd - mu_kd`` rounded once, bit for bit, without numpy's broadcasting
    of the K D means along N, slow when N is short (a call of its inner loop
    per row).
    """
    n_comp, n_dims = means.shape
    n = xt1.shape[1]
    if n >= LONG_ROWS:  # numpy's broadcasting is fast along long rows
        return xt1[None, :n_dims, :] - means[:, :, None]
    a = np.zeros((n_comp, n_dims, n_dims + 1))
    a[:, :, :n_dims] = np.eye(n_dims)
    np.negative(means, out=a[:, :, n_dims])
    rows = a.reshape(n_comp * n_dims, n_dims + 1)
    out = np.empty((n_comp * n_dims, n))
    step = max(1, _GEMM_SIZE // ((n_dims + 1) * n))  # rows per product: OpenBLAS stays on one thread
    for lo in range(0, rows.shape[0], step):
        np.matmul(rows[lo: lo + step], xt1, out=out[lo: lo + step])
    return out.reshape(n_comp, n_dims, n)


def _inverse_lower(chol: np.ndarray) -> np.ndarray:
    """Inverses of lower triangular matrices by forward substitution, one row at a time for all K.

    ``chol`` shape (K, D, D) with a non-zero diagonal; returns (K, D, D),
    lower triangular. D is small (time plus a few latent dimensions): D
    vectorised steps cost less than K separate LAPACK calls.
    """
    n_dims = chol.shape[1]
    inv = np.zeros_like(chol)
    diag = 1.0 / np.diagonal(chol, axis1=1, axis2=2)  # (K, D)
    inv[:, range(n_dims), range(n_dims)] = diag
    for i in range(1, n_dims):
        inv[:, i, :i] = np.einsum("kj,kjm->km", chol[:, i, :i], inv[:, :i, :i]) * -diag[:, i:i + 1]
    return inv


def _log_gaussian_t(xt1: np.ndarray, means: np.ndarray, covariances: np.ndarray,
                    diff: np.ndarray | None = None) -> np.ndarray:
    """:func:`_log_gaussian_kn` from ``xt1`` (:func:`_augmented`) and, if known, ``diff`` = :func:`_deviations`.

    Below :data:`LONG_ROWS` points, ``L_k^-1 (xi_j - mu_k)`` is one small
    product per component (so a component's densities do not depend on the
    others it is computed with); from there on, ``L_k^-1 xi_j - L_k^-1 mu_k``
    with one product for all K, which OpenBLAS spreads over its threads.
    """
    n_comp, n_dims = means.shape
    chol = cholesky_factors(covariances)
    inv_l = _inverse_lower(chol)  # (K, D, D), lower triangular
    if xt1.shape[1] >= LONG_ROWS:
        z = (inv_l.reshape(n_comp * n_dims, n_dims) @ xt1[:n_dims]).reshape(n_comp, n_dims, -1)
        z -= np.matmul(inv_l, means[:, :, None])
    else:
        z = np.matmul(inv_l, diff if diff is not None else _deviations(xt1, means))
    maha = np.einsum("kdn,kdn->kn", z, z)  # sum over D of the squares, in order: as z*z summed
    log_det = 2.0 * np.sum(np.log(np.diagonal(chol, axis1=1, axis2=2)), axis=1)
    maha += (n_dims * _LOG_2PI + log_det)[:, None]
    maha *= -0.5
    return maha


def _log_weighted_kn(gmm: GMM, x: np.ndarray) -> np.ndarray:
    """``log(pi_k) + log N(x_j; mu_k, Sigma_k)``, the terms of eq. (1), as a (K, N) array."""
    with np.errstate(divide="ignore"):
        log_priors = np.log(gmm.priors)
    out = _log_gaussian_kn(np.atleast_2d(np.asarray(x, dtype=float)), gmm.means, gmm.covariances)
    out += log_priors[:, None]
    return out


def log_density(gmm: GMM, x: np.ndarray) -> np.ndarray:
    """Log of the mixture density p(xi_j) of eq. (1), per point.

    From ``2 x`` :data:`LONG_ROWS` points on, the points are taken in blocks of at least
    :data:`LONG_ROWS` (so every block is on the long-row path of :func:`_log_gaussian_t`
    and the values are those of one call, bit for bit), whose (K, D, block) temporaries
    stay in the cache and are reused rather than freshly mapped: at 20,000 points the first
    call of a process is about twice as fast.

    Parameters
    ----------
    gmm : GMM
    x : ndarray, shape (N, D)

    Returns
    -------
    ndarray, shape (N,)
    """
    x = np.atleast_2d(np.asarray(x, dtype=float))
    n_blocks = x.shape[0] // LONG_ROWS
    if n_blocks < 2:
        return logsumexp(_log_weighted_kn(gmm, x), axis=0)
    out = np.empty(x.shape[0])
    bounds = np.linspace(0, x.shape[0], n_blocks + 1).astype(int)
    for lo, hi in zip(bounds[:-1], bounds[1:]):
        out[lo:hi] = logsumexp(_log_weighted_kn(gmm, x[lo:hi]), axis=0)
    return out


def average_log_likelihood(gmm: GMM, x: np.ndarray) -> float:
    """Average log-likelihood L of a set of points, eq. (3).

    ``L = 1/N sum_j log p(xi_j)``; larger is better, the paper plots -L.

    Parameters
    ----------
    gmm : GMM
    x : ndarray, shape (N, D)
    """
    return float(np.mean(log_density(gmm, x)))


def posteriors(gmm: GMM, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Posterior probabilities p(k | xi_j) by Bayes' theorem (the E-step).

    Log-sum-exp over the components: the largest term of each row is taken
    out before exponentiating, so no responsibility underflows to 0/0
    unless every density of the point is 0 in double precision.

    Parameters
    ----------
    gmm : GMM
    x : ndarray, shape (N, D)

    Returns
    -------
    resp : ndarray, shape (N, K)
        P_{k,j}, each row summing to one.
    log_dens : ndarray, shape (N,)
        log p(xi_j), for the log-likelihood.
    """
    resp, log_dens = _normalise(_log_weighted_kn(gmm, x), [(gmm.n_components, 1)])
    return resp.T, log_dens[0]


def _normalise(weighted: np.ndarray, runs: list[tuple[int, int]]) -> tuple[np.ndarray, np.ndarray]:
    """Responsibilities from ``log(pi_k) + log N``, in place, by log-sum-exp within each start.

    Parameters
    ----------
    weighted : ndarray, shape (sum of K, N)
        The components of one or more mixtures one after the other.
    runs : list of (int, int)
        ``(K, count)``: ``count`` mixtures of K components, then the next run
        (consecutive mixtures of the same K are normalised together).

    Returns
    -------
    resp : ndarray, shape (sum of K, N)
        ``weighted``, overwritten; each column sums to one within a mixture.
    log_dens : ndarray, shape (S, N)
        log p(xi_j) under each mixture.
    """
    n = weighted.shape[1]
    log_dens = np.empty((sum(c for _, c in runs), n))
    row = first = 0
    with np.errstate(divide="ignore", invalid="ignore"):
        for k, count in runs:
            w = weighted[row: row + k * count].reshape(count, k, n)  # (S, K, N), a view
            _normalise_run(w, log_dens[first: first + count])
            row, first = row + k * count, first + count
    return weighted, log_dens


def _normalise_run(w: np.ndarray, log_dens: np.ndarray) -> None:
    """:func:`_normalise` of S mixtures of the same K: ``w`` (S, K, N) in place, ``log_dens`` (S, N) filled."""
    if w.shape[1] == 1 and np.isfinite(w).all():  # one component: P = 1, log p = log(pi N)
        log_dens[:] = w[:, 0, :]
        w.fill(1.0)
        return
    top = np.max(w, axis=1)  # (S, N)
    top[~np.isfinite(top)] = 0.0
    w -= top[:, None, :]
    # Terms below exp(-600) beside exp(0) = 1 change no sum: as 0, neither exp nor the M-step's
    # products take the processor's slow path for subnormal numbers (up to a hundred times slower).
    far = w < _FAR
    np.maximum(w, _FAR, out=w)
    np.exp(w, out=w)
    np.copyto(w, 0.0, where=far)
    total = w.sum(axis=1)
    np.log(total, out=log_dens)
    log_dens += top
    w /= total[:, None, :]


def weighted_moments(
    x: np.ndarray, resp: np.ndarray, reg_covar: float | np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The sums of the M-step: E_k, means and covariances (paper 2.3), all K at once.

    ``E_k = sum_j P_kj``, ``mu_k = sum_j P_kj xi_j / E_k`` and
    ``Sigma_k = sum_j P_kj (xi_j - mu_k)(xi_j - mu_k)^T / E_k + diag(r)``
    (two passes: the deviations from the new means, one batched product for
    the K covariances).

    Parameters
    ----------
    x : ndarray, shape (N, D)
    resp : ndarray, shape (N, K)
    reg_covar : float or ndarray, shape (D,)
        r, added to the diagonal (one value for all dimensions or one each).

    Returns
    -------
    cumulated : ndarray, shape (K,)
    means : ndarray, shape (K, D)
    covariances : ndarray, shape (K, D, D)

    Raises
    ------
    NumericalError
        If a component has no responsibility left (it is empty).
    """
    return _moments(x, resp, reg_diagonal(reg_covar, x.shape[1]))


def _moments(x: np.ndarray, resp: np.ndarray, reg: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`weighted_moments` with the regulariser ``reg`` (D,) already checked."""
    return _moments_kn(_augmented(x), resp.T, reg)[:3]


def _moments_kn(xt1: np.ndarray, resp_kn: np.ndarray,
                reg: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_moments` from ``xt1`` (:func:`_augmented`) and ``resp_kn`` (K, N), with the deviations.

    Returns E_k, means, covariances and ``xi_j - mu_k`` (K, D, N) for the new means.
    """
    n_dims = xt1.shape[0] - 1
    cumulated = resp_kn.sum(axis=1)
    if (cumulated <= _empty_threshold(resp_kn.shape[1])).any():
        k = int(np.argmin(cumulated))
        raise NumericalError(
            f"component {k + 1} of {resp_kn.shape[0]} lost all its datapoints during EM: "
            "the data do not support that many components; use fewer (--components)"
        )
    if resp_kn.shape[1] >= LONG_ROWS:  # one product for all K, on OpenBLAS's threads
        means = (resp_kn @ xt1[:n_dims].T) / cumulated[:, None]
    else:  # a sum per component and dimension: the same whatever the other components
        means = np.einsum("kn,dn->kd", resp_kn, xt1[:n_dims]) / cumulated[:, None]
    diff = _deviations(xt1, means)
    covs = _scatter_diff(diff, resp_kn, cumulated)
    covs.reshape(resp_kn.shape[0], -1)[:, :: n_dims + 1] += reg
    return cumulated, means, covs, diff


def scatter(x: np.ndarray, resp: np.ndarray, means: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """``sum_j P_kj (xi_j - mu_k)(xi_j - mu_k)^T / w_k`` for every k, one batched product.

    Parameters
    ----------
    x : ndarray, shape (N, D)
    resp : ndarray, shape (N, K)
    means : ndarray, shape (K, D)
    weights : ndarray, shape (K,)

    Returns
    -------
    ndarray, shape (K, D, D)
    """
    return _scatter_diff(_deviations(_augmented(x), means), resp.T, weights)


def _scatter_diff(diff: np.ndarray, resp_kn: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """:func:`scatter` from the deviations ``diff`` (K, D, N) and ``resp_kn`` (K, N)."""
    weighted = diff * resp_kn[:, None, :]
    out = np.matmul(weighted, diff.transpose(0, 2, 1))
    out /= weights[:, None, None]
    return out


def reg_diagonal(reg_covar: float | np.ndarray, n_dims: int) -> np.ndarray:
    """The regulariser as one non-negative value per dimension.

    Parameters
    ----------
    reg_covar : float or array_like, shape (D,)
    n_dims : int
        D.

    Returns
    -------
    ndarray, shape (D,)

    Raises
    ------
    DataError
        If it is negative, not finite or has another length than D.
    """
    reg = np.asarray(reg_covar, dtype=float)
    if reg.ndim == 0:
        reg = np.full(n_dims, float(reg))
    if reg.shape != (n_dims,) or not np.all(np.isfinite(reg)) or np.any(reg < 0):
        raise DataError(
            f"the covariance regulariser must be {n_dims} finite non-negative values "
            f"(one per dimension) or one, got {np.array2string(np.atleast_1d(reg), precision=3)}"
        )
    return reg


def scale_aware_reg_covar(x: np.ndarray, fraction: float) -> np.ndarray:
    """The default regulariser: a fraction of the data's variance in each dimension.

    ``r_d = fraction x var(xi_d)`` over the training points, time included,
    so that it is the same share of the spread whatever the units of each
    dimension (steps, radians, metres or millimetres): a model of the same
    data in other units is the same model in those units. A dimension in
    which the data do not vary gets the absolute :data:`DEFAULT_REG_COVAR`
    instead, with a warning (no share of zero can keep a covariance positive
    definite).

    Parameters
    ----------
    x : ndarray, shape (N, D)
        Training data (the first model's).
    fraction : float
        Share of the variance, >= 0.

    Returns
    -------
    ndarray, shape (D,)
    """
    var = np.var(np.asarray(x, dtype=float), axis=0)
    reg = fraction * var
    flat = var <= 0
    if fraction > 0 and np.any(flat):
        warnings.warn(
            f"the training data do not vary in dimension(s) {[int(d) for d in np.flatnonzero(flat)]}: "
            f"their regulariser is the absolute {DEFAULT_REG_COVAR:g} instead of a share of the variance",
            stacklevel=2,
        )
        reg[flat] = DEFAULT_REG_COVAR
    return reg


def _empty_threshold(n_points: int) -> float:
    """Cumulated responsibility below which a component counts as empty."""
    return 10.0 * _EPS * n_points


@dataclass
class EMResult:
    """Outcome of an EM run.

    Attributes
    ----------
    gmm : GMM
        Final parameters.
    log_likelihoods : list of float
        Average log-likelihood (eq. 3) of the training data after each
        E-step, starting with the initial parameters: non-decreasing up to
        rounding.
    converged : bool
        Whether the convergence test was met before ``max_iter``.
    n_iter : int
        Number of EM iterations (M-steps) run.
    dropped : list of int
        Indices (in the numbering at the time) of components removed as
        empty, with ``drop_empty=True``.
    start_log_likelihoods : list of float
        With :func:`fit_gmm`: the final L of each k-means start (NaN where
        the start collapsed); the result is the best of them.
    """

    gmm: GMM
    log_likelihoods: list[float] = field(default_factory=list)
    converged: bool = False
    n_iter: int = 0
    dropped: list[int] = field(default_factory=list)
    start_log_likelihoods: list[float] = field(default_factory=list)


def has_converged(previous: float | np.ndarray, current: float | np.ndarray, tol: float) -> bool | np.ndarray:
    """The EM convergence test, a relative change of the log-likelihood.

    The paper stops when the ratio of successive average log-likelihoods
    (eq. 3) changes by less than C1 = 0.01, read as
    ``|L(t+1) - L(t)| < C1 |L(t)|``. We use the same test with
    ``max(|L(t)|, 1)`` in place of ``|L(t)|`` so that an average
    log-likelihood near zero does not make it unreachable, and a default
    ``tol`` of 1e-6 (stricter than the paper's 0.01, so results do not
    depend on where a slow climb happened to be stopped); ``--tol 0.01``
    gives the paper's setting. Element-wise on arrays (one test per EM
    start, :func:`em_starts`).
    """
    return np.abs(current - previous) <= tol * np.maximum(np.abs(previous), 1.0)


class MStep(Protocol):
    """The M-step of an EM run (:func:`em`), as scikit-learn's ``BaseMixture._m_step``.

    ``step(x, resp)`` gives the new parameters from the data and the
    responsibilities of the last E-step; ``finish(gmm, resp)`` gives the
    returned model from the last parameters and the responsibilities under
    them. ``label`` names the run in the non-convergence warning. An M-step
    with a ``weights`` attribute, shape (N,), weighs the datapoints: the L
    that the convergence test watches is then ``sum_j w_j log p(xi_j) /
    sum_j w_j`` (``incremental.WeightedMStep``).
    """

    label: ClassVar[str]

    def step(self, x: np.ndarray, resp: np.ndarray) -> GMM:
        """New parameters; ``x`` shape (N, D), ``resp`` shape (N, K)."""
        ...

    def finish(self, gmm: GMM, resp: np.ndarray) -> GMM:
        """The model EM returns, from the last parameters and ``resp`` (N, K) under them."""
        ...


@dataclass(frozen=True, eq=False)  # arrays: == has no truth value, hashing is by identity
class BatchMStep:
    """The batch M-step (paper 2.3): responsibility-weighted moments of the data.

    ``E_k = sum_j P_kj``, ``pi_k = E_k / N``, ``mu_k`` and ``Sigma_k`` the
    weighted mean and covariance plus ``reg_covar`` on the diagonal
    (:func:`weighted_moments`). The returned model's E_k are the posteriors
    under its own parameters.

    Attributes
    ----------
    reg_covar : ndarray, shape (D,)
        The regulariser, as :func:`reg_diagonal` checked it.
    """

    reg_covar: np.ndarray
    label: ClassVar[str] = "EM"

    def step(self, x: np.ndarray, resp: np.ndarray) -> GMM:
        """Priors, means, covariances and E_k from ``x`` (N, D) and ``resp`` (N, K)."""
        cumulated, means, covs = _moments(x, resp, self.reg_covar)
        return GMM(cumulated / x.shape[0], means, covs, cumulated)

    def finish(self, gmm: GMM, resp: np.ndarray) -> GMM:
        """``gmm`` with E_k = sum_j P_kj under its own parameters."""
        return replace(gmm, cumulated_posteriors=resp.sum(axis=0))


class _Batch:
    """EM runs from several starts advanced together: their components side by side.

    ``priors`` (C,), ``means`` (C, D), ``covs`` (C, D, D) and ``post`` (C,) hold the
    components of every active start one after the other (C the sum of their K), ``sizes``
    their number per start, ``ids`` each start's index in the caller's list and ``resp``
    (C, N) the responsibilities of the last E-step, in the same rows. Plain arrays rather
    than a :class:`GMM` (whose checks cost more than a small iteration): the loop changes
    them in place of building new objects.
    """

    __slots__ = ("priors", "means", "covs", "post", "sizes", "ids", "resp", "log_dens", "diff", "first",
                 "runs")

    def __init__(self, priors, means, covs, post, sizes, ids, resp=None) -> None:
        self.priors, self.means, self.covs, self.post = priors, means, covs, post
        self.sizes, self.ids, self.resp, self.log_dens = tuple(sizes), tuple(ids), resp, None
        self.diff = None  # xi_j - mu_k (K, D, N) for the current means, when the M-step left them
        self.first = np.cumsum((0, *self.sizes)).tolist()
        self.runs = [(k, len(list(g))) for k, g in groupby(self.sizes)]

    @staticmethod
    def of(gmms: list[GMM], ids: list[int]) -> _Batch:
        """The starts ``gmms``, numbered ``ids``, side by side."""
        return _Batch(*(np.concatenate([getattr(g, f) for g in gmms])
                        for f in ("priors", "means", "covariances", "cumulated_posteriors")),
                      [g.n_components for g in gmms], ids)

    def rows(self, i: int) -> slice:
        """The rows (components) of the i-th active start."""
        return slice(self.first[i], self.first[i + 1])

    def start(self, i: int) -> GMM:
        """The i-th active start's own GMM."""
        b = self.rows(i)
        return GMM(self.priors[b], self.means[b], self.covs[b], self.post[b])

    def keep(self, keep: list[int]) -> _Batch:
        """Only the active starts at positions ``keep`` (none: an empty batch, ``ids == ()``)."""
        rows = np.concatenate([np.arange(self.first[i], self.first[i + 1]) for i in keep]) if keep \
            else np.zeros(0, dtype=int)
        return _Batch(self.priors[rows], self.means[rows], self.covs[rows], self.post[rows],
                      [self.sizes[i] for i in keep], [self.ids[i] for i in keep],
                      None if self.resp is None else self.resp[rows])


def _batch_e_step(xt1: np.ndarray, b: _Batch) -> None:
    """The E-step (:func:`posteriors`) of every active start, all components at once.

    Sets ``b.resp`` (each column summing to one within a start) and
    ``b.log_dens``, log p(xi_j) under each start, shape (S, N).
    """
    w = _log_gaussian_t(xt1, b.means, b.covs, b.diff)
    with np.errstate(divide="ignore", invalid="ignore"):
        w += np.log(b.priors)[:, None]
        b.resp, b.log_dens = _normalise(w, b.runs)


def _batch_m_step(x: np.ndarray, xt1: np.ndarray, b: _Batch, step: MStep) -> None:
    """The M-step of every active start: the batch one for all at once, a custom one for one start."""
    if not isinstance(step, BatchMStep):
        g = step.step(x, b.resp.T)
        b.priors, b.means, b.covs, b.post = g.priors, g.means, g.covariances, g.cumulated_posteriors
        b.diff = None
        return
    cumulated, means, covs, diff = _moments_kn(xt1, b.resp, step.reg_covar)
    priors = cumulated / x.shape[0]
    if not (np.isfinite(cumulated).all() and np.isfinite(covs).all()):
        GMM(priors, means, covs, cumulated)  # raises the NumericalError that names what is not finite
    b.priors, b.means, b.covs, b.post, b.diff = priors, means, covs, cumulated, diff


def _guarded(fn, b: _Batch, results: list, single: bool) -> _Batch:
    """``fn(b)`` (which updates ``b``), setting aside the starts that make it raise NumericalError.

    Each start is then tried alone: a failing one gets its error in
    ``results`` (the error a run from it alone raises) and leaves the batch,
    and ``fn`` runs again on the others. With ``single`` (the caller gave one
    start) the error propagates.
    """
    try:
        fn(b)
        return b
    except NumericalError:
        if single:
            raise
    ok = []
    for i, s in enumerate(b.ids):
        try:
            fn(b.keep([i]))
            ok.append(i)
        except NumericalError as exc:
            results[s] = exc
    b = b.keep(ok)
    if ok:
        fn(b)
    return b


def _drop_empty(b: _Batch, results: list) -> _Batch:
    """The starts without the components that explain no datapoint, with a warning each."""
    keep = b.resp.sum(axis=1) > _empty_threshold(b.resp.shape[1])
    if keep.all():
        return b
    gmms, parts = [], []
    for i, s in enumerate(b.ids):
        rows = b.rows(i)
        part, kept, g = b.resp[rows].T, keep[rows], b.start(i)
        if not kept.all():
            lost = [int(k) for k in np.flatnonzero(~kept)]
            warnings.warn(
                f"component(s) {[k + 1 for k in lost]} no longer explain any datapoint and were "
                f"removed (K: {part.shape[1]} -> {int(kept.sum())})",
                stacklevel=4,
            )
            results[s].dropped.extend(lost)
            part = part[:, kept] / part[:, kept].sum(axis=1, keepdims=True)
            g = GMM(g.priors[kept], g.means[kept], g.covariances[kept], g.cumulated_posteriors[kept])
        gmms.append(g)
        parts.append(part.T)
    out = _Batch.of(gmms, list(b.ids))
    out.resp = np.vstack(parts)
    return out


def _record(b: _Batch, hist: np.ndarray, it: int, tol: float, step: MStep) -> list[int]:
    """Write each active start's L at iteration ``it``; the positions of those that meet :func:`has_converged`.

    The test is :func:`has_converged` on every start at once. L is the mean
    of log p(xi_j), weighted by the M-step's ``weights`` when it has them.
    """
    ids = list(b.ids)
    current = np.average(b.log_dens, axis=1, weights=getattr(step, "weights", None))  # None: the mean
    hist[ids, it] = current
    if it == 0:
        return []
    return np.flatnonzero(has_converged(hist[ids, it - 1], current, tol)).tolist()


def _finish(b: _Batch, positions: list[int], results: list, hist: np.ndarray, it: int, step: MStep,
            converged: bool) -> None:
    """Fill the results of the active starts at ``positions``, stopped at iteration ``it``."""
    for i in positions:
        res = results[b.ids[i]]
        res.log_likelihoods = hist[b.ids[i], : it + 1].tolist()
        res.n_iter, res.converged = it, converged
        res.gmm = step.finish(b.start(i), b.resp[b.rows(i)].T)


def em_starts(
    x: np.ndarray,
    inits: list[GMM],
    *,
    reg_covar: float | np.ndarray = DEFAULT_REG_COVAR,
    tol: float = DEFAULT_TOL,
    max_iter: int = DEFAULT_MAX_ITER,
    drop_empty: bool = False,
    m_step: MStep | None = None,
) -> list[EMResult | NumericalError]:
    """The EM loop (paper 2.3), from several starts at once: :func:`em` for each.

    Each start's run is the one :func:`em` makes from it alone (the same
    iterations and stop, up to float round-off), but the E-steps and
    M-steps of the starts still running are computed together, their
    components side by side (starts of different K too), so that the fixed
    cost of an iteration is paid once for all. A start stops when it meets
    :func:`has_converged` (the others go on) or at ``max_iter``, with a
    :class:`ConvergenceWarning`.

    Parameters
    ----------
    x : ndarray, shape (N, D)
    inits : list of GMM
        The starts.
    reg_covar, tol, max_iter, drop_empty, m_step
        As in :func:`em`; a custom ``m_step`` runs one start.

    Returns
    -------
    list of EMResult or NumericalError
        Per start, its result or the error that stopped it (a collapsed
        component), the one :func:`em` raises from it; with a single start,
        that error is raised.
    """
    x = np.asarray(x, dtype=float)
    if m_step is not None and len(inits) != 1:
        raise DataError("a custom M-step runs one start at a time")
    step = BatchMStep(reg_diagonal(reg_covar, x.shape[1])) if m_step is None else m_step
    xt1, single = _augmented(x), len(inits) == 1
    results: list = [EMResult(gmm=g) for g in inits]
    hist = np.empty((len(inits), max_iter + 1))
    b = _Batch.of(inits, list(range(len(inits))))
    for it in range(max_iter + 1):
        if it > 0:
            if drop_empty:
                b = _drop_empty(b, results)
            b = _guarded(lambda s: _batch_m_step(x, xt1, s, step), b, results, single)
        if b.ids:
            b = _guarded(lambda s: _batch_e_step(xt1, s), b, results, single)
        if not b.ids:
            break
        done = _record(b, hist, it, tol, step)
        if done:
            _finish(b, done, results, hist, it, step, True)
            b = b.keep(sorted(set(range(len(b.ids))) - set(done)))
        if not b.ids:
            break
    for s in b.ids:  # the starts still running reached max_iter
        h = hist[s]
        warnings.warn(f"{step.label} did not converge in {max_iter} iterations "
                      f"(last change {h[max_iter] - h[max_iter - 1]:.3g}); raise --max-iter or --tol",
                      ConvergenceWarning, stacklevel=3)
    _finish(b, list(range(len(b.ids))), results, hist, max_iter, step, False)
    return results


def em(
    x: np.ndarray,
    init: GMM,
    *,
    reg_covar: float | np.ndarray = DEFAULT_REG_COVAR,
    tol: float = DEFAULT_TOL,
    max_iter: int = DEFAULT_MAX_ITER,
    drop_empty: bool = False,
    m_step: MStep | None = None,
) -> EMResult:
    """Expectation-Maximisation from given initial parameters (paper 2.3).

    E-step (:func:`posteriors`):
    ``P_kj = pi_k N(xi_j; mu_k, Sigma_k) / sum_i pi_i N(xi_j; mu_i, Sigma_i)``.
    M-step: ``m_step``, by default the batch one (:class:`BatchMStep`:
    ``E_k = sum_j P_kj``, ``pi_k = E_k / N``, ``mu_k`` and ``Sigma_k`` the
    responsibility-weighted mean and covariance plus ``reg_covar`` on the
    diagonal); the direct update (paper 2.5.1) passes its own. Stops by
    :func:`has_converged` on the average log-likelihood of ``x``.

    Parameters
    ----------
    x : ndarray, shape (N, D)
        Training data.
    init : GMM
        Starting parameters (for example from :func:`kmeans_init`).
    reg_covar : float or ndarray, shape (D,)
        Non-negative regulariser of the default M-step, added to every
        covariance diagonal (one value, or one per dimension).
    tol : float
        Convergence tolerance of :func:`has_converged`.
    max_iter : int
        Maximum number of iterations; reaching it issues a
        :class:`ConvergenceWarning`.
    drop_empty : bool
        What to do when a component ends up with no responsibility at all:
        ``False`` (batch fits) raises :class:`NumericalError`; ``True``
        (refining an existing model, where a component can become
        redundant) removes it and records its index in
        :attr:`EMResult.dropped`, with a warning.
    m_step : MStep, optional
        The M-step; default ``BatchMStep(reg_covar)``.

    Returns
    -------
    EMResult
    """
    return em_starts(x, [init], reg_covar=reg_covar, tol=tol, max_iter=max_iter, drop_empty=drop_empty,
                     m_step=m_step)[0]


def kmeans(
    x: np.ndarray, n_clusters: int, rng: np.random.Generator, max_iter: int = 100
) -> np.ndarray:
    """Lloyd's k-means with k-means++ seeding, on standardised data.

    Each dimension is scaled to unit variance first so that time (in steps)
    does not outweigh the latent postures. Written here rather than taken
    from ``scipy.cluster.vq`` only because importing that costs 0.8 s, paid
    on every CLI call.

    Parameters
    ----------
    x : ndarray, shape (N, D)
    n_clusters : int
    rng : numpy.random.Generator
        Source of the seeding, for reproducibility.
    max_iter : int

    Returns
    -------
    ndarray of int, shape (N,)
        Cluster label of each point; every cluster is non-empty.
    """
    return kmeans_starts(x, n_clusters, rng, 1, max_iter)[0]


def kmeans_starts(x: np.ndarray, n_clusters: int, rng: np.random.Generator, n_starts: int,
                  max_iter: int = 100) -> np.ndarray:
    """:func:`kmeans` ``n_starts`` times from one generator, the Lloyd iterations of all at once.

    Start i is the clustering :func:`kmeans` gives from ``rng`` after the
    starts before it: the seedings draw from ``rng`` one after the other
    (the Lloyd iterations draw nothing), then every start iterates side by
    side until its labels stop changing.

    Returns
    -------
    ndarray of int, shape (n_starts, N)
    """
    n = x.shape[0]
    if n_clusters > n:
        raise DataError(f"cannot make {n_clusters} clusters from {n} points")
    scale = x.std(axis=0)
    scale[scale == 0] = 1.0
    z = (x - x.mean(axis=0)) / scale
    centres = np.stack([_kmeans_plus_plus(z, n_clusters, rng) for _ in range(n_starts)])  # (S, C, D)
    zt = np.ascontiguousarray(z.T)  # (D, N): the distances below reduce over D along rows
    labels = np.full((n_starts, n), -1)
    going = np.arange(n_starts)
    offsets = (np.arange(n_starts) * n_clusters)[:, None]
    for _ in range(max_iter):
        dist = ((zt[None, None, :, :] - centres[going][:, :, :, None]) ** 2).sum(axis=2)  # (S, C, N)
        new_labels = np.argmin(dist, axis=1)
        counts = np.bincount((new_labels + offsets[: len(going)]).ravel(),
                             minlength=len(going) * n_clusters).reshape(len(going), n_clusters)
        for i in np.flatnonzero((counts == 0).any(axis=1)):
            _reseed_empty(new_labels[i], dist[i], n_clusters)
        moved = ~(new_labels == labels[going]).all(axis=1)
        labels[going] = new_labels
        going, new_labels = going[moved], new_labels[moved]
        if not going.size:
            break
        flat = (new_labels + offsets[: len(going)]).ravel()
        counts = np.bincount(flat, minlength=len(going) * n_clusters)
        sums = np.stack([np.bincount(flat, weights=np.tile(zd, len(going)), minlength=counts.size)
                         for zd in zt], axis=1)
        centres[going] = (sums / counts[:, None]).reshape(len(going), n_clusters, -1)
    return labels


def _kmeans_plus_plus(z: np.ndarray, n_clusters: int, rng: np.random.Generator) -> np.ndarray:
    """k-means++ seeding: the first centre at random, each next one drawn by squared distance.

    ``z`` shape (N, D); returns the centres, shape (C, D).
    """
    n = z.shape[0]
    centres = np.empty((n_clusters, z.shape[1]))
    centres[0] = z[rng.integers(n)]
    closest = np.sum((z - centres[0]) ** 2, axis=1)
    for c in range(1, n_clusters):
        total = closest.sum()
        if total <= 0:  # all remaining points coincide with a centre
            idx = rng.integers(n)
        else:
            idx = int(rng.choice(n, p=closest / total))
        centres[c] = z[idx]
        closest = np.minimum(closest, np.sum((z - centres[c]) ** 2, axis=1))
    return centres


def _reseed_empty(labels: np.ndarray, dist: np.ndarray, n_clusters: int) -> None:
    """Give each empty cluster, in turn, the point farthest from its centre (in place).

    ``labels`` shape (N,), ``dist`` shape (C, N) the squared distances to the centres.
    """
    points = np.arange(labels.shape[0])
    for c in range(n_clusters):
        if not np.any(labels == c):
            far = int(np.argmax(dist[labels, points]))
            labels[far] = c


def kmeans_init(x: np.ndarray, n_components: int, rng: np.random.Generator,
                reg_covar: float | np.ndarray = DEFAULT_REG_COVAR) -> GMM:
    """Initial GMM from a k-means segmentation (paper 2.3).

    Priors, means and covariances are those of the hard k-means clusters
    (an M-step with one-hot responsibilities).

    Parameters
    ----------
    x : ndarray, shape (N, D)
    n_components : int
    rng : numpy.random.Generator
    reg_covar : float or ndarray, shape (D,)

    Returns
    -------
    GMM
    """
    return _clusters_gmm(x, kmeans(x, n_components, rng), n_components, reg_covar)


def _clusters_gmm(x: np.ndarray, labels: np.ndarray, n_components: int,
                  reg_covar: float | np.ndarray) -> GMM:
    """The GMM of hard clusters: :func:`kmeans_init` from the labels (N,)."""
    resp = np.zeros((x.shape[0], n_components))
    resp[np.arange(x.shape[0]), labels] = 1.0
    cumulated, means, covs = weighted_moments(x, resp, reg_covar)
    return GMM(cumulated / x.shape[0], means, covs, cumulated)


def bic(gmm: GMM, x: np.ndarray) -> float:
    """Bayesian information criterion, ``-2 sum_j log p(xi_j) + n_p log N``.

    Lower is better; used to choose K (paper 2.3).
    """
    n = x.shape[0]
    return float(-2.0 * np.sum(log_density(gmm, x)) + n_parameters(gmm.n_components, gmm.n_dims) * np.log(n))


def max_supported_components(n_points: int, n_dims: int) -> int:
    """Largest K whose GMM has fewer free parameters than there are datapoints.

    The upper end of the range BIC may be widened to (:func:`select_by_bic`);
    0 when not even one component qualifies.
    """
    k = 0
    while n_parameters(k + 1, n_dims) < n_points:
        k += 1
    return k


@dataclass
class Selection:
    """Result of choosing K by BIC.

    Attributes
    ----------
    result : EMResult
        EM result of the chosen K.
    ks : list of int
        Candidate K values that could be fitted.
    bics : list of float
        Their BIC.
    log_likelihoods : list of float
        Their average log-likelihood (eq. 3) on the training data.
    skipped : dict of int to str
        K values that could not be fitted, with the reason.
    kmax : int
        Largest K asked for; ``ks`` goes beyond it when the range was widened.
    """

    result: EMResult
    ks: list[int]
    bics: list[float]
    log_likelihoods: list[float]
    skipped: dict[int, str]
    kmax: int = 0

    @property
    def chosen(self) -> int:
        """The chosen number of components."""
        return self.result.gmm.n_components

    @property
    def widened(self) -> bool:
        """Whether K beyond ``kmax`` were tried because the best K was the largest."""
        return bool(self.ks) and max(self.ks) > self.kmax

    @property
    def at_edge(self) -> bool:
        """Whether the lowest BIC is at the largest K fitted (the curve may still fall)."""
        return len(self.ks) > 1 and self.chosen == max(self.ks)


def format_bic_curve(ks: list[int] | tuple[int, ...], bics: list[float] | tuple[float, ...]) -> str:
    """``"K=1: 812.3, K=2: 640.1, ..."``, the BIC curve for messages."""
    return ", ".join(f"K={k}: {b:.1f}" for k, b in zip(ks, bics))


def fit_gmm(
    x: np.ndarray,
    n_components: int,
    *,
    seed: int = 0,
    reg_covar: float | np.ndarray = DEFAULT_REG_COVAR,
    tol: float = DEFAULT_TOL,
    max_iter: int = DEFAULT_MAX_ITER,
    n_init: int = DEFAULT_N_INIT,
) -> EMResult:
    """Fit a K-component GMM by EM from the best of several seeded k-means starts.

    EM is run from ``n_init`` k-means starts drawn one after the other from
    one generator seeded with ``seed`` (so the first start is the one a
    single-start fit uses) and the result with the highest average
    log-likelihood (eq. 3) on ``x`` is kept; ties (equal up to float
    round-off) keep the earliest. The starts' EM runs are computed together
    (:func:`em_starts`). A start
    whose components collapse is skipped; :attr:`EMResult.start_log_likelihoods`
    lists every start's final L (NaN for a skipped one).

    Parameters
    ----------
    x : ndarray, shape (N, D)
    n_components : int
    seed : int
        Seed of the k-means++ seedings.
    reg_covar : float or ndarray, shape (D,)
    tol, max_iter
        As in :func:`em`.
    n_init : int
        Number of k-means starts, >= 1.

    Raises
    ------
    DataError
        When N is smaller than the number of free parameters (``n_init`` >= 1 is trusted).
    NumericalError
        When the components collapse from every start.
    """
    runs = _kmeans_starts(x, n_components, seed, reg_covar, n_init)
    return _best_start(_run_starts(x, [runs], reg_covar=reg_covar, tol=tol, max_iter=max_iter)[0])


def _kmeans_starts(x: np.ndarray, n_components: int, seed: int, reg_covar: float | np.ndarray,
                   n_init: int) -> list[GMM | NumericalError]:
    """The ``n_init`` k-means starts of :func:`fit_gmm` (a NumericalError for one that collapsed).

    Raises
    ------
    DataError
        When N is smaller than the number of free parameters (``n_init`` >= 1 is trusted).
    """
    n, d = x.shape
    n_par = n_parameters(n_components, d)
    if n < n_par:
        raise DataError(
            f"{n} datapoints are fewer than the {n_par} parameters of a {n_components}-component "
            f"GMM in {d} dimensions; use fewer components (--components, --kmax), fewer latent "
            "dimensions (--latent-dims, or a smaller --variance), more points per demonstration "
            "(--steps) or more demonstrations"
        )
    runs: list = []
    for labels in kmeans_starts(x, n_components, np.random.default_rng(seed), n_init):
        try:
            runs.append(_clusters_gmm(x, labels, n_components, reg_covar))  # kmeans_init's, start by start
        except NumericalError as exc:
            runs.append(exc)
    return runs


def _run_starts(x: np.ndarray, groups: list[list], **em_kw) -> list[list]:
    """EM from every start of every group (list of GMM or NumericalError) in one :func:`em_starts` call.

    Returns the groups with each GMM start replaced by its EMResult or NumericalError.
    """
    where = [(g, i) for g, runs in enumerate(groups) for i, r in enumerate(runs) if isinstance(r, GMM)]
    try:
        done = em_starts(x, [groups[g][i] for g, i in where], **em_kw) if where else []
    except NumericalError as exc:  # a single start raises its error
        done = [exc]
    out = [list(runs) for runs in groups]
    for (g, i), r in zip(where, done):
        out[g][i] = r
    return out


def _best_start(runs: list[EMResult | NumericalError]) -> EMResult:
    """The run with the highest final L, with every start's L; if none ran, the first error.

    Starts whose final L are equal up to float round-off (within
    :data:`_TIE` relative) are ties, and the earliest of them is kept: two
    starts that reach the same optimum (often with the components in
    another order) differ by a few units in the last place, and which is
    larger depends on the order of the floating-point operations.
    """
    lls = [r.log_likelihoods[-1] if isinstance(r, EMResult) else float("nan") for r in runs]
    if all(np.isnan(lls)):
        raise next(r for r in runs if isinstance(r, NumericalError))
    top = float(np.nanmax(lls))
    best = next(r for r, ll in zip(runs, lls) if ll >= top - _TIE * max(abs(top), 1.0))
    best.start_log_likelihoods = lls
    return best


def _fit_candidates(x: np.ndarray, ks, fit_kw: dict) -> list[EMResult | DataError | NumericalError]:
    """:func:`fit_gmm` for each K of ``ks``, or the error that K gives, with all their starts in one EM loop.

    Each K's result is the one :func:`fit_gmm` gives for it alone: the same
    k-means starts (each K's from its own generator seeded with ``seed``)
    and the same EM runs, computed side by side (:func:`em_starts`).
    """
    em_kw = {k: fit_kw[k] for k in ("reg_covar", "tol", "max_iter")}
    runs: list = []
    for k in ks:
        try:
            runs.append(_kmeans_starts(x, k, fit_kw["seed"], fit_kw["reg_covar"], fit_kw["n_init"]))
        except (DataError, NumericalError) as exc:
            runs.append(exc)
    todo = [i for i, r in enumerate(runs) if isinstance(r, list)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        done = _run_starts(x, [runs[i] for i in todo], **em_kw)
    for i, group in zip(todo, done):
        try:
            runs[i] = _best_start(group)
        except NumericalError as exc:
            runs[i] = exc
    return runs


def select_by_bic(
    x: np.ndarray,
    kmax: int,
    *,
    kmin: int = 1,
    seed: int = 0,
    reg_covar: float | np.ndarray = DEFAULT_REG_COVAR,
    tol: float = DEFAULT_TOL,
    max_iter: int = DEFAULT_MAX_ITER,
    n_init: int = DEFAULT_N_INIT,
    widen: bool = True,
) -> Selection:
    """Fit K = kmin..kmax components and keep the lowest BIC (paper 2.3).

    A K that the data cannot support (more parameters than points, or a
    component that collapses) is skipped and reported in
    :attr:`Selection.skipped` rather than failing the whole selection.

    When the lowest BIC is at the largest K fitted, the minimum has not been
    seen: with ``widen`` the range goes on, K = kmax+1, kmax+2, ..., while
    the newest K is the best and its model has fewer parameters than there
    are points (:func:`max_supported_components`). If the lowest BIC is
    still at the end of the range, a warning gives the curve.

    Raises
    ------
    DataError
        If no K in the range can be fitted.
    """
    fit_kw = {"seed": seed, "reg_covar": reg_covar, "tol": tol, "max_iter": max_iter,
              "n_init": n_init}
    ks: list[int] = []
    bics: list[float] = []
    lls: list[float] = []
    skipped: dict[int, str] = {}
    best: EMResult | None = None
    best_bic = np.inf

    def attempt(k: int, fitted: EMResult | Exception) -> None:
        nonlocal best, best_bic
        if isinstance(fitted, Exception):
            skipped[k] = str(fitted)
            return
        score = bic(fitted.gmm, x)
        ks.append(k)
        bics.append(score)
        lls.append(fitted.log_likelihoods[-1])
        if score < best_bic:
            best, best_bic = fitted, score

    for k, fitted in zip(range(kmin, kmax + 1), _fit_candidates(x, range(kmin, kmax + 1), fit_kw)):
        attempt(k, fitted)
    if best is None:
        first = next(iter(skipped.values()), "empty range")
        raise DataError(f"no number of components in {kmin}..{kmax} could be fitted: {first}")
    limit = max_supported_components(x.shape[0], x.shape[1])
    k = kmax + 1
    while widen and best.gmm.n_components == max(ks) and ks[-1] == max(ks) and k <= limit:
        attempt(k, _fit_candidates(x, [k], fit_kw)[0])
        k += 1
    sel = Selection(result=best, ks=ks, bics=bics, log_likelihoods=lls, skipped=skipped, kmax=kmax)
    if sel.at_edge:
        if not widen:
            why = f"range {kmin}..{kmax}"
        elif max(ks) >= limit:
            why = f"{x.shape[0]} points support no more components in {x.shape[1]} dimensions"
        else:
            why = f"K = {max(ks) + 1} could not be fitted"
        warnings.warn(
            f"BIC is lowest at the largest K tried (K = {sel.chosen}; {why}): the curve is still "
            f"falling, so K is a lower bound rather than a minimum; fix it with --components. "
            f"BIC: {format_bic_curve(ks, bics)}",
            stacklevel=2,
        )
    return sel
