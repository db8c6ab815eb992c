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


class ConvergenceWarning(UserWarning):
    """EM stopped at ``max_iter`` before meeting the convergence test."""


@dataclass(frozen=True)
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
            if not np.all(np.isfinite(arr)):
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
    with np.errstate(divide="ignore"):
        out = np.log(np.sum(np.exp(a - amax), axis=axis, keepdims=True)) + amax
    return np.squeeze(out, axis=axis)


def cholesky_factors(covariances: np.ndarray) -> np.ndarray:
    """Lower Cholesky factors of each covariance matrix.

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
        If a covariance is not symmetric positive definite, naming it.
    """
    out = np.empty_like(covariances)
    for k, cov in enumerate(covariances):
        try:
            out[k] = np.linalg.cholesky(cov)
        except np.linalg.LinAlgError:
            eig = np.linalg.eigvalsh(0.5 * (cov + cov.T))
            raise NumericalError(
                f"covariance of component {k + 1} is not positive definite "
                f"(smallest eigenvalue {eig[0]:.3g}): the component has collapsed onto "
                "too few points; use fewer components or a larger --reg-covar"
            ) from None
    return out


def log_gaussian(x: np.ndarray, means: np.ndarray, covariances: np.ndarray) -> np.ndarray:
    """Log of the Gaussian densities N(x_j; mu_k, Sigma_k) of eq. (2).

    Computed as ``-1/2 (D log 2 pi + log|Sigma_k| + ||L_k^-1 (x_j - mu_k)||^2)``
    from the Cholesky factor L_k, so it neither underflows nor overflows.

    Parameters
    ----------
    x : ndarray, shape (N, D)
    means : ndarray, shape (K, D)
    covariances : ndarray, shape (K, D, D)

    Returns
    -------
    ndarray, shape (N, K)
        ``log N(x_j; mu_k, Sigma_k)``.
    """
    x = np.atleast_2d(np.asarray(x, dtype=float))
    n_dims = means.shape[1]
    chol = cholesky_factors(covariances)
    out = np.empty((x.shape[0], means.shape[0]))
    for k in range(means.shape[0]):
        # Inverse of a small triangular factor: cheaper than a general solve per point.
        inv_l = np.linalg.inv(chol[k])
        z = (x - means[k]) @ inv_l.T
        log_det = 2.0 * np.sum(np.log(np.diag(chol[k])))
        out[:, k] = -0.5 * (n_dims * _LOG_2PI + log_det + np.einsum("ij,ij->i", z, z))
    return out


def log_weighted_densities(gmm: GMM, x: np.ndarray) -> np.ndarray:
    """``log(pi_k) + log N(x_j; mu_k, Sigma_k)``, the terms of eq. (1).

    Parameters
    ----------
    gmm : GMM
    x : ndarray, shape (N, D)

    Returns
    -------
    ndarray, shape (N, K)
    """
    with np.errstate(divide="ignore"):
        log_priors = np.log(gmm.priors)
    return log_gaussian(x, gmm.means, gmm.covariances) + log_priors


def log_density(gmm: GMM, x: np.ndarray) -> np.ndarray:
    """Log of the mixture density p(xi_j) of eq. (1), per point.

    Parameters
    ----------
    gmm : GMM
    x : ndarray, shape (N, D)

    Returns
    -------
    ndarray, shape (N,)
    """
    return logsumexp(log_weighted_densities(gmm, x), axis=1)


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
    weighted = log_weighted_densities(gmm, x)
    log_dens = logsumexp(weighted, axis=1)
    resp = np.exp(weighted - log_dens[:, None])
    return resp, log_dens


def weighted_moments(
    x: np.ndarray, resp: np.ndarray, reg_covar: float | np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The sums of the M-step: E_k, means and covariances (paper 2.3).

    ``E_k = sum_j P_kj``, ``mu_k = sum_j P_kj xi_j / E_k`` and
    ``Sigma_k = sum_j P_kj (xi_j - mu_k)(xi_j - mu_k)^T / E_k + diag(r)``.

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
    cumulated = resp.sum(axis=0)
    if np.any(cumulated <= _empty_threshold(x.shape[0])):
        k = int(np.argmin(cumulated))
        raise NumericalError(
            f"component {k + 1} of {resp.shape[1]} lost all its datapoints during EM: "
            "the data do not support that many components; use fewer (--components)"
        )
    means = (resp.T @ x) / cumulated[:, None]
    n_dims = x.shape[1]
    reg = reg_diagonal(reg_covar, n_dims)
    covs = np.empty((resp.shape[1], n_dims, n_dims))
    for k in range(resp.shape[1]):
        diff = x - means[k]
        covs[k] = (resp[:, k, None] * diff).T @ diff / cumulated[k]
        covs[k].flat[:: n_dims + 1] += reg
    return cumulated, means, covs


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
    if not np.isfinite(fraction) or fraction < 0:
        raise DataError(f"--reg-fraction must be a non-negative number, got {fraction}")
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
    return 10.0 * np.finfo(float).eps * n_points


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


def has_converged(previous: float, current: float, tol: float) -> bool:
    """The EM convergence test, a relative change of the log-likelihood.

    The paper stops when the ratio of successive average log-likelihoods
    (eq. 3) changes by less than C1 = 0.01, read as
    ``|L(t+1) - L(t)| < C1 |L(t)|``. We use the same test with
    ``max(|L(t)|, 1)`` in place of ``|L(t)|`` so that an average
    log-likelihood near zero does not make it unreachable, and a default
    ``tol`` of 1e-6 (stricter than the paper's 0.01, so results do not
    depend on where a slow climb happened to be stopped); ``--tol 0.01``
    gives the paper's setting.
    """
    return abs(current - previous) <= tol * max(abs(previous), 1.0)


def em(
    x: np.ndarray,
    init: GMM,
    *,
    reg_covar: float | np.ndarray = DEFAULT_REG_COVAR,
    tol: float = DEFAULT_TOL,
    max_iter: int = DEFAULT_MAX_ITER,
    drop_empty: bool = False,
) -> EMResult:
    """Batch Expectation-Maximisation from given initial parameters (paper 2.3).

    E-step: ``P_kj = pi_k N(xi_j; mu_k, Sigma_k) / sum_i pi_i N(xi_j; mu_i, Sigma_i)``.
    M-step: ``E_k = sum_j P_kj``, ``pi_k = E_k / N``, ``mu_k`` and
    ``Sigma_k`` the responsibility-weighted mean and covariance (plus
    ``reg_covar`` on the diagonal). Stops by :func:`has_converged`.

    Parameters
    ----------
    x : ndarray, shape (N, D)
        Training data.
    init : GMM
        Starting parameters (for example from :func:`kmeans_init`).
    reg_covar : float or ndarray, shape (D,)
        Non-negative regulariser added to every covariance diagonal (one
        value, or one per dimension).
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

    Returns
    -------
    EMResult
    """
    x = np.asarray(x, dtype=float)
    n = x.shape[0]
    gmm = init
    resp, log_dens = posteriors(gmm, x)
    history = [float(np.mean(log_dens))]
    result = EMResult(gmm=gmm, log_likelihoods=history)
    for it in range(1, max_iter + 1):
        if drop_empty:
            keep = resp.sum(axis=0) > _empty_threshold(n)
            if not keep.all():
                lost = [int(k) for k in np.flatnonzero(~keep)]
                warnings.warn(
                    f"component(s) {[k + 1 for k in lost]} no longer explain any datapoint and were "
                    f"removed (K: {resp.shape[1]} -> {int(keep.sum())})",
                    stacklevel=2,
                )
                result.dropped.extend(lost)
                resp = resp[:, keep]
                resp = resp / resp.sum(axis=1, keepdims=True)
        cumulated, means, covs = weighted_moments(x, resp, reg_covar)
        gmm = GMM(cumulated / n, means, covs, cumulated)
        resp, log_dens = posteriors(gmm, x)
        history.append(float(np.mean(log_dens)))
        result.n_iter = it
        result.gmm = gmm
        if has_converged(history[-2], history[-1], tol):
            result.converged = True
            break
    if not result.converged:
        warnings.warn(
            f"EM did not converge in {max_iter} iterations "
            f"(last change {history[-1] - history[-2]:.3g}); raise --max-iter or --tol",
            ConvergenceWarning,
            stacklevel=2,
        )
    # E_k of the returned parameters: posteriors under the final model.
    result.gmm = replace(gmm, cumulated_posteriors=resp.sum(axis=0))
    return result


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
    n = x.shape[0]
    if n_clusters > n:
        raise DataError(f"cannot make {n_clusters} clusters from {n} points")
    scale = x.std(axis=0)
    scale[scale == 0] = 1.0
    z = (x - x.mean(axis=0)) / scale
    centres = np.empty((n_clusters, x.shape[1]))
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
    labels = np.full(n, -1)
    for _ in range(max_iter):
        dist = ((z[:, None, :] - centres[None, :, :]) ** 2).sum(axis=2)
        new_labels = np.argmin(dist, axis=1)
        # Re-seed an empty cluster with the point farthest from its centre.
        for c in range(n_clusters):
            if not np.any(new_labels == c):
                far = int(np.argmax(dist[np.arange(n), new_labels]))
                new_labels[far] = c
        if np.array_equal(new_labels, labels):
            break
        labels = new_labels
        for c in range(n_clusters):
            centres[c] = z[labels == c].mean(axis=0)
    return labels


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
    labels = kmeans(x, n_components, rng)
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
    log-likelihood (eq. 3) on ``x`` is kept; ties keep the earliest. A start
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
        When N is smaller than the number of free parameters, or n_init < 1.
    NumericalError
        When the components collapse from every start.
    """
    n, d = x.shape
    n_par = n_parameters(n_components, d)
    if n < n_par:
        raise DataError(
            f"{n} datapoints are fewer than the {n_par} parameters of a {n_components}-component "
            f"GMM in {d} dimensions; use fewer components, fewer latent dimensions or more "
            "demonstrations"
        )
    if n_init < 1:
        raise DataError(f"--n-init must be at least 1, got {n_init}")
    rng = np.random.default_rng(seed)
    best: EMResult | None = None
    first_error: NumericalError | None = None
    lls: list[float] = []
    for _ in range(n_init):
        try:
            init = kmeans_init(x, n_components, rng, reg_covar)
            res = em(x, init, reg_covar=reg_covar, tol=tol, max_iter=max_iter)
        except NumericalError as exc:
            first_error = first_error or exc
            lls.append(float("nan"))
            continue
        lls.append(res.log_likelihoods[-1])
        if best is None or lls[-1] > best.log_likelihoods[-1]:
            best = res
    if best is None:
        assert first_error is not None
        raise first_error
    best.start_log_likelihoods = lls
    return best


def _fit_candidate(x: np.ndarray, k: int, fit_kw: dict) -> EMResult:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return fit_gmm(x, k, **fit_kw)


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

    def attempt(k: int) -> None:
        nonlocal best, best_bic
        try:
            res = _fit_candidate(x, k, fit_kw)
        except (DataError, NumericalError) as exc:
            skipped[k] = str(exc)
            return
        score = bic(res.gmm, x)
        ks.append(k)
        bics.append(score)
        lls.append(res.log_likelihoods[-1])
        if score < best_bic:
            best, best_bic = res, score

    for k in range(kmin, kmax + 1):
        attempt(k)
    if best is None:
        first = next(iter(skipped.values()), "empty range")
        raise DataError(f"no number of components in {kmin}..{kmax} could be fitted: {first}")
    limit = max_supported_components(x.shape[0], x.shape[1])
    k = kmax + 1
    while widen and best.gmm.n_components == max(ks) and ks[-1] == max(ks) and k <= limit:
        attempt(k)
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
