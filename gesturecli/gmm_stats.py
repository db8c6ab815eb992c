"""EM's sufficient statistics: one matrix product per E-step and one per M-step (paper 2.3).

For the centred data ``y = x - c`` (c their mean), ``t(x) = [vech(y y^T), y, 1]`` holds every
number EM needs of a point: ``log(pi_k N(x; mu_k, Sigma_k))`` (eq. 1's terms, eq. 2) is linear
in it, ``w_k . t(x)`` (:func:`log_weighted_statistics`), and the M-step's sums are
``sum_j P_kj t(x_j)`` (:func:`moments_statistics`). Made once per EM run
(:func:`moment_statistics`), the statistics replace the (K, D, N) deviations of every
iteration, their triangular solves and their weighted products by two products of (K, M) and
(M, N) arrays, ``M = D (D + 1) / 2 + D + 1``.

Raw moments cancel: about the centre, the sums lose ``m_k^T Sigma_k^-1 m_k`` units in the last
place (``m_k = mu_k - c``). A component for which that exceeds :data:`RAW_MOMENT_LIMIT` is
computed from its deviations, in two passes, by itself (:mod:`gesturecli.gmm_density`'s
:func:`~gesturecli.gmm_density.log_gaussian` and
:func:`~gesturecli.gmm_density.weighted_moments`). Every operation is per component (below
:data:`~gesturecli.gmm_density.LONG_ROWS` points), so EM starts computed side by side each get
the run they make alone, bit for bit. Pure numpy, no file I/O; the EM loop is
:mod:`gesturecli.gmm_em`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from gesturecli.errors import NumericalError
from gesturecli.gmm_density import LONG_ROWS, check_not_empty, cholesky_factors, log_gaussian, weighted_moments

_LOG_2PI = np.log(2.0 * np.pi)

#: Largest ``m_k^T Sigma_k^-1 m_k`` (``m_k = mu_k - c``, c the data's mean) for which EM takes a
#: component's log-densities and moments from the sufficient statistics (:class:`MomentStatistics`):
#: the expansion about the centre loses about that many units in the last place, at this limit
#: about 1e-10 absolute in log N and relative in Sigma_k's thinnest direction (the centred forms:
#: a few units); beyond it the component is computed from its deviations, in two passes.
RAW_MOMENT_LIMIT = 1e6
#: Largest D for the sufficient statistics: they hold D (D + 1) / 2 + D + 1 rows per point.
STATISTICS_MAX_DIMS = 12


@dataclass(frozen=True, eq=False)  # arrays: == has no truth value, hashing is by identity
class MomentStatistics:
    """The Gaussian's sufficient statistics of every point, ``t(x) = [vech(y y^T), y, 1]``, ``y = x - c``.

    Made once per EM run (:func:`moment_statistics`), so that each E-step is one product
    (:func:`log_weighted_statistics`) and each M-step another (:func:`moments_statistics`).

    Attributes
    ----------
    centre : ndarray, shape (D,)
        c, the data's mean: the statistics are those of the centred data, so that the raw
        moments they sum cancel as little as they can.
    t : ndarray, shape (M, N)
        ``M = D (D + 1) / 2 + D + 1`` rows: ``y_a y_b`` for every pair ``a <= b`` (row-major
        upper triangle, :func:`numpy.triu_indices`), then ``y_d``, then 1.
    pairs : PairIndex
        Where the pairs ``a <= b`` sit in a flattened (D, D) matrix and the reverse.
    """

    centre: np.ndarray
    t: np.ndarray
    pairs: PairIndex

    @property
    def upper(self) -> np.ndarray:
        """Where each pair ``(a, b)``, ``a <= b``, sits in a flattened (D, D) matrix (:class:`PairIndex`)."""
        return self.pairs.upper

    @property
    def pair_weight(self) -> np.ndarray:
        """-1/2 for a diagonal pair, -1 for the others (:class:`PairIndex`)."""
        return self.pairs.weight

    @property
    def n_pairs(self) -> int:
        """D (D + 1) / 2, the rows of ``t`` that hold products."""
        return int(self.upper.shape[0])

    @property
    def centred(self) -> np.ndarray:
        """The centred data ``y``, shape (D, N) (a view of ``t``)."""
        return self.t[self.n_pairs: -1]


class PairIndex(NamedTuple):
    """The pairs ``a <= b`` of D dimensions and a flattened symmetric (D, D) matrix's entries, both ways.

    Attributes
    ----------
    rows, cols : ndarray of int, shape (D (D + 1) / 2,)
        a and b of each pair, row-major upper triangle (:func:`numpy.triu_indices`).
    upper : ndarray of int, shape (D (D + 1) / 2,)
        Where each pair ``(a, b)`` sits in a flattened (D, D) matrix, ``a D + b``.
    symmetric : ndarray of int, shape (D D,)
        The pair of each entry ``(a, b)`` of a flattened (D, D) matrix, ``(min(a, b), max(a, b))``:
        ``vech(S)[..., symmetric]`` is ``S`` flattened, both triangles.
    weight : ndarray, shape (D (D + 1) / 2,)
        -1/2 for a diagonal pair, -1 for the others (which stand for both halves of y^T P y).
    """

    rows: np.ndarray
    cols: np.ndarray
    upper: np.ndarray
    symmetric: np.ndarray
    weight: np.ndarray


@lru_cache(maxsize=STATISTICS_MAX_DIMS)
def pair_index(n_dims: int) -> PairIndex:
    """:class:`PairIndex` of D dimensions, made once per D (read-only arrays, shared by every EM run)."""
    rows, cols = np.triu_indices(n_dims)
    position = np.empty((n_dims, n_dims), dtype=np.intp)
    position[rows, cols] = position[cols, rows] = np.arange(rows.shape[0])
    out = PairIndex(rows, cols, rows * n_dims + cols, position.ravel(), np.where(rows == cols, -0.5, -1.0))
    for a in out:
        a.flags.writeable = False
    return out


def moment_statistics(x: np.ndarray) -> MomentStatistics | None:
    """``t(x_j)`` of every point (:class:`MomentStatistics`); None when D > :data:`STATISTICS_MAX_DIMS`.

    Parameters
    ----------
    x : ndarray, shape (N, D)
    """
    n, n_dims = x.shape
    if n_dims > STATISTICS_MAX_DIMS or n == 0:
        return None
    centre = np.add.reduce(x, axis=0) / n  # x.mean(axis=0), without its Python wrapper
    pairs = pair_index(n_dims)
    n_pairs = pairs.rows.shape[0]
    t = np.empty((n_pairs + n_dims + 1, n))
    y = t[n_pairs: n_pairs + n_dims]
    np.subtract(x.T, centre[:, None], out=y)
    np.multiply(y[pairs.rows], y[pairs.cols], out=t[:n_pairs])
    t[-1] = 1.0
    return MomentStatistics(centre, t, pairs)


class GaussianTerms(NamedTuple):  # made every M-step: a tuple is cheaper to build than a dataclass
    """Row k of W without its prior: ``log N(x; mu_k, Sigma_k) = w_k . t(x)`` (:func:`gaussian_terms`).

    With ``m_k = mu_k - c`` and ``P_k = Sigma_k^-1``, the Mahalanobis term is ``y^T P_k y - 2
    (P_k m_k)^T y + m_k^T P_k m_k``, linear in ``t(x)``: ``w_k = -1/2 [P_k,aa and 2 P_k,ab
    (a < b); -2 P_k m_k; m_k^T P_k m_k + D log 2 pi + log|Sigma_k|]`` (eq. 2), ``log|Sigma_k|``
    twice the sum of the log of the Cholesky factor's diagonal.

    Attributes
    ----------
    weights : ndarray, shape (K, M)
        The rows ``w_k``.
    distance : ndarray, shape (K,)
        ``m_k^T P_k m_k``, the centre's squared Mahalanobis distance from the component: sums of
        raw moments about the centre cancel about that many units in the last place.
    far : ndarray of bool, shape (K,)
        Components whose distance exceeds :data:`RAW_MOMENT_LIMIT` (or is NaN): their
        log-densities and moments are computed from their deviations instead.
    """

    weights: np.ndarray
    distance: np.ndarray
    far: np.ndarray


def gaussian_terms(stats: MomentStatistics, means: np.ndarray, covariances: np.ndarray) -> GaussianTerms:
    """:class:`GaussianTerms` of every component: one stacked Cholesky factorisation and one inverse.

    Parameters
    ----------
    stats : MomentStatistics
    means : ndarray, shape (K, D)
    covariances : ndarray, shape (K, D, D)

    Raises
    ------
    NumericalError
        If a covariance is not positive definite (:func:`cholesky_factors`).
    """
    n_comp, n_dims = means.shape
    n_pairs = stats.n_pairs
    chol = cholesky_factors(covariances)
    prec = np.linalg.inv(covariances)
    m = means - stats.centre  # contiguous: einsum's sums below then do not depend on K
    w = np.empty((n_comp, stats.t.shape[0]))
    np.multiply(prec.reshape(n_comp, -1)[:, stats.upper], stats.pair_weight, out=w[:, :n_pairs])
    shifted = np.einsum("kab,kb->ka", prec, m, out=w[:, n_pairs:-1])  # P_k m_k, times -1/2 (-2)
    distance = np.einsum("ka,ka->k", shifted, m)
    const = w[:, -1]  # -1/2 (m_k^T P_k m_k + D log 2 pi + log|Sigma_k|)
    np.multiply(distance, -0.5, out=const)
    const -= np.add.reduce(np.log(chol.reshape(n_comp, -1)[:, :: n_dims + 1]), axis=1)  # log|Sigma_k| / 2
    const -= 0.5 * n_dims * _LOG_2PI
    return GaussianTerms(w, distance, ~(distance <= RAW_MOMENT_LIMIT))


def log_weighted_statistics(stats: MomentStatistics, log_priors: np.ndarray, means: np.ndarray,
                            covariances: np.ndarray, terms: GaussianTerms | None = None) -> np.ndarray:
    """``log(pi_k) + log N(x_j; mu_k, Sigma_k)`` (eq. 1's terms, eq. 2) as one product ``W t(x)``, shape (K, N).

    Row k of W is :class:`GaussianTerms`' ``w_k`` with ``log pi_k`` added to its last entry (the
    one that multiplies 1). One (K, M) by (M, N) product replaces the (K, D, N) deviations,
    their triangular solves and the sum of their squares.

    Parameters
    ----------
    stats : MomentStatistics
    log_priors : ndarray, shape (K,)
        ``log pi_k`` (-inf for a prior of 0).
    means : ndarray, shape (K, D)
    covariances : ndarray, shape (K, D, D)
    terms : GaussianTerms, optional
        Those of ``means`` and ``covariances`` when known (:func:`moments_statistics` made them).

    Returns
    -------
    ndarray, shape (K, N)
        A component whose ``m_k^T P_k m_k`` exceeds :data:`RAW_MOMENT_LIMIT` (the expansion would
        cancel more digits than the centred form) is computed from its deviations instead
        (:func:`log_gaussian`'s way, on the centred data).

    Raises
    ------
    NumericalError
        If a covariance is not positive definite.
    """
    if terms is None:
        terms = gaussian_terms(stats, means, covariances)
    w = terms.weights.copy()
    w[:, -1] += log_priors
    out = _row_products(w, stats.t)
    far = terms.far
    if far.any():  # those components the centred way: each component's path depends on it alone
        out[far] = log_gaussian(stats.centred.T, means[far] - stats.centre, covariances[far]).T
        out[far] += log_priors[far, None]
    return out


def _row_products(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b``, shape (K, P) by (P, Q): below :data:`LONG_ROWS` columns of ``a`` or ``b``, row by row.

    Row by row (a stacked product of K (1, P) by (P, Q) products), each row's result is the same
    whatever the other rows, so that EM starts computed side by side give each the run it makes
    alone, bit for bit; from :data:`LONG_ROWS` on, one product, which OpenBLAS spreads over its threads.
    """
    if max(a.shape[1], b.shape[1]) >= LONG_ROWS:
        return a @ b
    return np.matmul(a[:, None, :], b)[:, 0, :]


def moments_statistics(stats: MomentStatistics, resp_kn: np.ndarray,
                       reg: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, GaussianTerms | None]:
    """:func:`weighted_moments` from the sufficient statistics: ``sum_j P_kj t(x_j)`` in one product.

    ``[vech(S_k), s_k, E_k] = sum_j P_kj t(x_j)`` gives ``E_k``, ``mu_k = c + m_k`` with
    ``m_k = s_k / E_k`` and ``Sigma_k = S_k / E_k - m_k m_k^T + diag(r)`` (about the centred
    data's mean, so that the subtraction cancels as little as it can). The subtraction loses
    about ``m_k^T Sigma_k^-1 m_k`` units in the last place along Sigma_k's thinnest direction:
    a component for which that exceeds :data:`RAW_MOMENT_LIMIT`, or whose raw-moment covariance
    is not positive definite, is computed again in two passes (deviations from its new mean,
    :func:`weighted_moments`), by itself.

    Parameters
    ----------
    stats : MomentStatistics
    resp_kn : ndarray, shape (K, N)
    reg : ndarray, shape (D,)

    Returns
    -------
    cumulated : ndarray, shape (K,)
    means : ndarray, shape (K, D)
    covariances : ndarray, shape (K, D, D)
    terms : GaussianTerms or None
        Those of the new parameters, for the next E-step; None when a covariance is not finite
        (the caller says so).

    Raises
    ------
    NumericalError
        If a component is empty (as :func:`weighted_moments`), or a covariance is not positive
        definite even in two passes.
    """
    n_comp, n_pairs, n_dims = resp_kn.shape[0], stats.n_pairs, stats.centre.shape[0]
    sums = _row_products(resp_kn, stats.t.T)  # (K, M)
    cumulated = sums[:, -1]
    check_not_empty(cumulated, resp_kn.shape[1])
    sums[:, :-1] /= cumulated[:, None]
    m = sums[:, n_pairs:-1]
    flat = np.take(sums, stats.pairs.symmetric, axis=1)  # S_k / E_k, both triangles, (K, D D)
    flat -= (m[:, :, None] * m[:, None, :]).reshape(n_comp, -1)  # m_a m_b == m_b m_a: still symmetric
    flat[:, :: n_dims + 1] += reg
    covs = flat.reshape(n_comp, n_dims, n_dims)
    means = m + stats.centre
    if not np.isfinite(covs).all():
        return cumulated, means, covs, None
    redone = None
    while True:
        try:
            terms = gaussian_terms(stats, means, covs)
            if not terms.far.any():  # the common case: no component far from the centre
                return cumulated, means, covs, terms
            redone = np.zeros(n_comp, dtype=bool) if redone is None else redone
            again = terms.far & ~redone
        except NumericalError:
            redone = np.zeros(n_comp, dtype=bool) if redone is None else redone
            again = _not_positive_definite(covs) & ~redone
            if not again.any():
                raise
        if not again.any():
            return cumulated, means, covs, terms
        _, m_again, covs[again] = weighted_moments(stats.centred.T, resp_kn[again].T, reg)
        means[again] = m_again + stats.centre
        redone |= again


def _not_positive_definite(covariances: np.ndarray) -> np.ndarray:
    """Which covariances (K, D, D) have no Cholesky factor, shape (K,)."""
    bad = np.zeros(covariances.shape[0], dtype=bool)
    for k, cov in enumerate(covariances):
        try:
            np.linalg.cholesky(cov)
        except np.linalg.LinAlgError:
            bad[k] = True
    return bad
