"""Gaussian mixture densities: log N(x; mu_k, Sigma_k), log p(x), posteriors, weighted moments (paper 2.3).

All densities are computed in log space from Cholesky factors of the
covariances and combined with log-sum-exp, so hundreds of points in several
dimensions never underflow (the responsibilities of a point far from every
component are still well defined). A covariance that is not positive definite
raises :class:`~gesturecli.errors.NumericalError` with the component's index:
no jitter is ever added silently; the only regulariser is the documented
``reg_covar`` added to every covariance's diagonal in the M-step: one value
for every dimension, or one per dimension (by default a fraction of the
training data's variance in each dimension, :func:`scale_aware_reg_covar`).

Pure numpy (no scipy import), no file I/O. The EM loop is :mod:`gesturecli.gmm_em`,
the k-means start :mod:`gesturecli.gmm_kmeans`, BIC selection :mod:`gesturecli.gmm`.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from gesturecli.defaults import DEFAULT_REG_COVAR
from gesturecli.errors import DataError, NumericalError

_LOG_2PI = np.log(2.0 * np.pi)
_EPS = float(np.finfo(float).eps)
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


def finite_points(x: np.ndarray) -> np.ndarray:
    """The datapoints of a fit or an update as a float (N, D) array, checked once before EM.

    Raises
    ------
    DataError
        If there is no point, or a value is NaN or infinite (naming the first such datapoint and
        dimension): EM would otherwise spread it into every responsibility and fail deep inside
        with a message about probabilities, not about the data.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or x.shape[0] == 0:
        raise DataError(f"the GMM needs datapoints as a non-empty (N, D) array, got shape {x.shape}")
    if not np.isfinite(x).all():
        j, d = (int(i[0]) for i in np.nonzero(~np.isfinite(x)))
        raise DataError(f"datapoint {j + 1} of {x.shape[0]} is {x[j, d]} in dimension {d + 1} "
                        "(time is dimension 1): the GMM needs finite values")
    return x


def logsumexp(a: np.ndarray, axis: int = -1) -> np.ndarray:
    """``log(sum(exp(a), axis))`` without overflow or underflow.

    Rows that are all ``-inf`` give ``-inf``.
    """
    amax = np.max(a, axis=axis, keepdims=True)
    amax = np.where(np.isfinite(amax), amax, 0.0)
    shifted = a - amax
    exp_shifted(shifted)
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


def exp_shifted(w: np.ndarray) -> None:
    """``exp(w)`` in place for log-sum-exp's shifted terms (``w <= 0``), as +0.0 below :data:`_FAR`.

    Terms below exp(-600) beside exp(0) = 1 change no sum: as 0, neither exp nor the M-step's
    products take the processor's slow path for subnormal numbers (up to a hundred times slower).
    One pass finds whether any is (``np.fmin``, which skips NaN: a NaN term stays NaN and the
    others are still guarded); the far terms, when there are some, are overwritten where they
    are (``np.copyto``: they come in runs along the points, which a masked copy takes faster
    than ``np.maximum`` takes every entry).

    Parameters
    ----------
    w : ndarray
        The shifted terms ``log(pi_k N_k) - max_i log(pi_i N_i)``, overwritten.
    """
    if not np.fmin.reduce(w, axis=None, initial=0.0) < _FAR:  # the common case: none is far
        np.exp(w, out=w)
        return
    far = np.less(w, _FAR)
    np.copyto(w, _FAR, where=far)
    np.exp(w, out=w)
    np.copyto(w, 0.0, where=far)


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
    return log_gaussian_augmented(augmented_data(x), means, covariances)


def augmented_data(x: np.ndarray) -> np.ndarray:
    """``[x^T; 1]``, shape (D + 1, N), C-contiguous: the data as :func:`_deviations` takes them."""
    out = np.empty((x.shape[1] + 1, x.shape[0]))
    out[:-1] = x.T
    out[-1] = 1.0
    return out


def _deviations(xt1: np.ndarray, means: np.ndarray) -> np.ndarray:
    """``xi_j - mu_k`` for every component and point, shape (K, D, N), from ``xt1`` = :func:`augmented_data`.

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


def log_gaussian_augmented(xt1: np.ndarray, means: np.ndarray, covariances: np.ndarray,
                           diff: np.ndarray | None = None) -> np.ndarray:
    """:func:`_log_gaussian_kn` from ``xt1`` (:func:`augmented_data`) and, if known, ``diff`` = :func:`_deviations`.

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
    :data:`LONG_ROWS` (so every block is on the long-row path of :func:`log_gaussian_augmented`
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
        The points xi_j.

    Returns
    -------
    resp : ndarray, shape (N, K)
        P_{k,j}, each row summing to one.
    log_dens : ndarray, shape (N,)
        log p(xi_j), for the log-likelihood.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        resp, log_dens = normalise_responsibilities(_log_weighted_kn(gmm, x), [(gmm.n_components, 1)])
    return resp.T, log_dens[0]


def normalise_responsibilities(weighted: np.ndarray, runs: list[tuple[int, int]]) -> tuple[np.ndarray, np.ndarray]:
    """Responsibilities from ``log(pi_k) + log N``, in place, by log-sum-exp within each start.

    The caller ignores numpy's divide and invalid warnings (``np.errstate``): a point no
    component explains has log p = -inf and no responsibilities, not a warning.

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
    for k, count in runs:
        w = weighted[row: row + k * count].reshape(count, k, n)  # (S, K, N), a view
        _normalise_run(w, log_dens[first: first + count])
        row, first = row + k * count, first + count
    return weighted, log_dens


def _normalise_run(w: np.ndarray, log_dens: np.ndarray) -> None:
    """:func:`normalise_responsibilities` of S mixtures of the same K: ``w`` (S, K, N) in place,
    ``log_dens`` (S, N) filled."""
    if w.shape[1] == 1 and np.isfinite(w).all():  # one component: P = 1, log p = log(pi N)
        log_dens[:] = w[:, 0, :]
        w.fill(1.0)
        return
    # The ufuncs' own reductions: np.max and ndarray.sum compute the same through a Python
    # wrapper of about a microsecond, as long as the reduction of a (6, 600) block itself.
    top = np.maximum.reduce(w, axis=1)  # (S, N)
    if not np.logical_and.reduce(np.isfinite(top), axis=None):
        top[~np.isfinite(top)] = 0.0
    w -= top[:, None, :]
    exp_shifted(w)
    total = np.add.reduce(w, axis=1)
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
    return checked_weighted_moments(x, resp, reg_diagonal(reg_covar, x.shape[1]))


def checked_weighted_moments(x: np.ndarray, resp: np.ndarray,
                             reg: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`weighted_moments` with the regulariser ``reg`` (D,) already checked."""
    return weighted_moments_kn(augmented_data(x), resp.T, reg)[:3]


def weighted_moments_kn(xt1: np.ndarray, resp_kn: np.ndarray,
                        reg: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`checked_weighted_moments` from ``xt1`` (:func:`augmented_data`) and ``resp_kn`` (K, N),
    with the deviations.

    Returns E_k, means, covariances and ``xi_j - mu_k`` (K, D, N) for the new means.
    """
    n_dims = xt1.shape[0] - 1
    cumulated = resp_kn.sum(axis=1)
    check_not_empty(cumulated, resp_kn.shape[1])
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
    return _scatter_diff(_deviations(augmented_data(x), means), resp.T, weights)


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


def empty_component_threshold(n_points: int) -> float:
    """Cumulated responsibility below which a component counts as empty."""
    return 10.0 * _EPS * n_points


def check_not_empty(cumulated: np.ndarray, n_points: int) -> None:
    """The M-step's check that no component is empty: E_k (K,) above ``10 eps N``.

    Raises
    ------
    NumericalError
        Naming the component with the least E_k, when one is at or below the threshold.
    """
    if np.fmin.reduce(cumulated, initial=np.inf) <= empty_component_threshold(n_points):  # fmin skips NaN
        k = int(np.argmin(cumulated))
        raise NumericalError(
            f"component {k + 1} of {cumulated.shape[0]} lost all its datapoints during EM: "
            "the data do not support that many components; use fewer (--components)"
        )
