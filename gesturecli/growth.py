"""Components grown in an update for a demonstration the model's K cannot explain (paper 2.5, issue 26).

The direct update (2.5.1) and the generative method (2.5.2) refine the K components of the
model; a demonstration that goes where no component is (a shape drawn from another starting
point) is then explained by stretching them. :func:`grow_components` adds components one at a
time, greedily (as the greedy EM of Verbeek, Vlassis and Kröse, Neural Computation 2003): each
candidate is seeded on the new demonstration's points the current mixture explains worst
(:func:`worst_explained_seed`), refined by the update's own EM (a callable of the caller), and kept
only when the update's objective gains more than BIC's penalty on its extra parameters
(:func:`growth_bic_change`). For the direct update the objective is
:func:`direct_update_objective`: the new data's log-likelihood plus the old data's expected
complete-data log-likelihood under their fixed responsibilities, which the stored ``E_k``,
``mu_k``, ``Sigma_k`` give without the data; a new component has ``E_k^(0) = 0``. Pure numpy,
no file I/O; see docs/method.md#growing-components.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from gesturecli.errors import DataError, GestureError
from gesturecli.gmm import GMM, cholesky_factors, log_density, n_parameters, reg_diagonal


@dataclass(frozen=True, eq=False)  # arrays: == has no truth value, hashing is by identity
class Grown:
    """What :func:`grow_components` returns.

    Attributes
    ----------
    result : object
        What the refine callable returned with the kept mixture (``first``'s when nothing was
        added).
    gmm : GMM
        Its mixture.
    added : int
        Components added (0: growth did not pay).
    bic_changes : tuple of float
        :func:`growth_bic_change` of each candidate refined, in order: all negative but the last
        when growth stopped because a candidate did not pay.
    """

    result: object
    gmm: GMM
    added: int
    bic_changes: tuple[float, ...]


def worst_explained_seed(gmm: GMM, x: np.ndarray, n_neighbours: int,
                         reg_covar: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The mean and covariance a new component starts from: the points around the worst-explained one.

    ``j* = argmin_j log p(xi_j)`` under ``gmm`` (eq. 1); its ``n_neighbours`` nearest points
    of ``x`` (itself included), by Euclidean distance on each dimension divided by its standard
    deviation over ``x`` (time and latent coordinates have different units), give the mean and
    the covariance (biased, plus ``reg_covar`` on the diagonal, as the batch M-step adds it).

    Parameters
    ----------
    gmm : GMM
    x : ndarray, shape (n, D)
        The new demonstration's datapoints (time, latent posture).
    n_neighbours : int
        At least 1, at most n.
    reg_covar : ndarray, shape (D,)

    Returns
    -------
    mean : ndarray, shape (D,)
    covariance : ndarray, shape (D, D)
    """
    worst = int(np.argmin(log_density(gmm, x)))
    scale = x.std(axis=0)
    scale[scale <= 0] = 1.0
    dist = np.sum(((x - x[worst]) / scale) ** 2, axis=1)
    near = x[np.argsort(dist, kind="stable")[: max(1, min(int(n_neighbours), x.shape[0]))]]
    mean = near.mean(axis=0)
    diff = near - mean
    return mean, diff.T @ diff / near.shape[0] + np.diag(reg_covar)


def with_component(gmm: GMM, mean: np.ndarray, covariance: np.ndarray, prior: float) -> GMM:
    """``gmm`` with one more component ``(prior, mean, covariance)`` and ``E_{K+1} = 0``.

    The old priors are scaled by ``1 - prior`` (they still sum to one with it); the cumulated
    posteriors are kept and the new one is 0: the new component has explained no earlier data
    (the direct update's ``E_k^(0)`` of a component that did not exist).
    """
    if not 0.0 < prior < 1.0:
        raise DataError(f"the prior of a new component must be in (0, 1), got {prior}")
    return GMM(np.append(gmm.priors * (1.0 - prior), prior), np.vstack([gmm.means, mean]),
               np.concatenate([gmm.covariances, covariance[None]]), np.append(gmm.cumulated_posteriors, 0.0))


def expected_old_log_likelihood(stored: GMM, gmm: GMM) -> float:
    """The old data's expected complete-data log-likelihood under ``gmm``, from ``stored``'s statistics alone.

    The direct update (2.5.1) holds the old data's responsibilities fixed: component k has
    explained ``E_k^(0)`` points with mean ``mu_k^(0)`` and scatter ``Sigma_k^(0)``. Their
    ``sum_j sum_k p_kj log(pi_k N(xi_j; mu_k, Sigma_k))`` under any ``gmm`` is then
    ``sum_k E_k^(0) [log pi_k - 1/2 (D log 2 pi + log|Sigma_k| + tr(Sigma_k^-1 Sigma_k^(0))
    + (mu_k^(0) - mu_k)^T Sigma_k^-1 (mu_k^(0) - mu_k))]``, a lower bound of their
    log-likelihood up to the responsibilities' entropy, a constant. The first K components of
    ``gmm`` are ``stored``'s; components beyond have ``E_k^(0) = 0`` and add nothing.

    Parameters
    ----------
    stored : GMM
        The model before the update, K components.
    gmm : GMM
        K or more components.

    Returns
    -------
    float
        Nats, summed over the old data.
    """
    k, d = stored.n_components, stored.n_dims
    e0 = stored.cumulated_posteriors
    chol = cholesky_factors(gmm.covariances[:k])
    log_det = 2.0 * np.sum(np.log(np.diagonal(chol, axis1=1, axis2=2)), axis=1)
    inv = np.linalg.inv(gmm.covariances[:k])
    dm = stored.means - gmm.means[:k]
    trace = np.einsum("kij,kji->k", inv, stored.covariances)
    mahal = np.einsum("ki,kij,kj->k", dm, inv, dm)
    with np.errstate(divide="ignore"):
        log_pi = np.where(e0 > 0, np.log(gmm.priors[:k]), 0.0)
    return float(np.sum(e0 * (log_pi - 0.5 * (d * np.log(2.0 * np.pi) + log_det + trace + mahal))))


def direct_update_objective(stored: GMM, gmm: GMM, x_new: np.ndarray) -> float:
    """What the direct update's EM increases: ``sum_j log p(tilde xi_j) + Q_old`` (paper 2.5.1).

    The new data's log-likelihood (eq. 1) under ``gmm`` plus the old data's expected
    complete-data log-likelihood with their responsibilities fixed
    (:func:`expected_old_log_likelihood`). Its M-step (:class:`gesturecli.incremental.DirectMStep`,
    without the regulariser) maximises it, so two mixtures of different K refined by it compare
    on it as two batch fits compare on their log-likelihood.
    """
    return float(np.sum(log_density(gmm, x_new))) + expected_old_log_likelihood(stored, gmm)


def growth_bic_change(gain: float, k: int, n_dims: int, n_points: float) -> float:
    """BIC's change when a mixture of K components becomes one of K + 1: ``-2 gain + Delta n_p log N``.

    ``gain`` is the increase of the (log-likelihood) objective, ``Delta n_p = n_p(K + 1) - n_p(K)
    = 1 + D + D (D + 1) / 2`` (:func:`gesturecli.gmm.n_parameters`), N the points the
    mixture stands for. Negative: the component pays for itself (:func:`gesturecli.gmm.bic`'s
    rule, on a change).
    """
    extra = n_parameters(k + 1, n_dims) - n_parameters(k, n_dims)
    return float(-2.0 * gain + extra * np.log(n_points))


def grow_components(
    first,
    x_new: np.ndarray,
    refine: Callable[[GMM], tuple[object, GMM, float]],
    *,
    n_points: float,
    reg_covar: float | np.ndarray,
    max_components: int,
) -> Grown:
    """Greedy growth of a refined mixture by BIC: one component at a time while it pays.

    From the update's result for K components, ``first = (result, gmm, objective)``, each
    round seeds one more component (:func:`worst_explained_seed` on ``x_new`` under the current
    mixture, ``ceil(T / (K + 1))`` neighbours, its prior the share ``T / ((K + 1) N)`` those
    points would be of the N points), refines it (``refine(init)`` returns the new ``(result, gmm, objective)``:
    the update's own EM from ``init``) and keeps it when :func:`growth_bic_change` of the
    objective's gain is negative. It stops at the first candidate that does not pay, that
    collapses (a :class:`~gesturecli.errors.GestureError` of its EM), that EM left with fewer
    components, or at ``max_components``.

    Parameters
    ----------
    first : tuple (result, GMM, float)
    x_new : ndarray, shape (T, D)
    refine : callable
        ``refine(init: GMM) -> (result, GMM, objective)``.
    n_points : float
        N, the points the mixture stands for after the update (BIC's log N).
    reg_covar : float or ndarray, shape (D,)
    max_components : int

    Returns
    -------
    Grown
    """
    result, gmm, objective = first
    reg = reg_diagonal(reg_covar, x_new.shape[1])
    added, changes = 0, []
    while gmm.n_components < max_components:
        k = gmm.n_components
        mean, cov = worst_explained_seed(gmm, x_new, -(-x_new.shape[0] // (k + 1)), reg)
        try:
            cand, cand_gmm, cand_obj = refine(with_component(gmm, mean, cov, x_new.shape[0] / (k + 1) / n_points))
        except GestureError:
            break
        if cand_gmm.n_components != k + 1:
            break
        change = growth_bic_change(cand_obj - objective, k, x_new.shape[1], n_points)
        changes.append(change)
        if not change < 0:
            break
        result, gmm, objective, added = cand, cand_gmm, cand_obj, added + 1
    return Grown(result, gmm, added, tuple(changes))
