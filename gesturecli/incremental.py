"""Incremental training: the direct update and the generative method (paper 2.5).

Both refine a :class:`~gesturecli.model.GestureModel` with one new
demonstration and no earlier one. The latent space stays as fitted: the new
demonstration is resampled to the model's T, its unrecorded joints are filled
from the model's current reproduction (kinesthetic teaching, paper 3.2) and it
is projected with the stored mean and matrix.

Pure computation; the CLI reads and writes the model around it.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from gesturecli.defaults import DEFAULT_SAMPLES
from gesturecli.demonstration import Demonstration
from gesturecli.errors import DataError, NotRecognisedError, NumericalError
from gesturecli.gmm import (
    GMM,
    ConvergenceWarning,
    average_log_likelihood,
    em,
    has_converged,
    posteriors,
    reg_diagonal,
)
from gesturecli.gmr import gmr
from gesturecli.model import (
    GestureModel,
    HistoryEntry,
    demonstration_data,
    model_time,
    now_iso,
    recognition_threshold,
    unrecorded_joints,
)

METHODS = ("direct", "generative")


@dataclass
class DirectResult:
    """Outcome of :func:`direct_update_em`.

    Attributes
    ----------
    gmm : GMM
        Updated parameters; ``cumulated_posteriors`` are the totals
        ``E_k^(0) + tilde E_k`` and sum to ``N + tilde N``.
    log_likelihoods : list of float
        Average log-likelihood (eq. 3) of the new data at each iteration.
    converged : bool
    n_iter : int
    """

    gmm: GMM
    log_likelihoods: list[float] = field(default_factory=list)
    converged: bool = False
    n_iter: int = 0


def direct_update_em(
    gmm: GMM,
    n_points: int,
    x_new: np.ndarray,
    *,
    reg_covar: float | np.ndarray,
    tol: float,
    max_iter: int,
) -> DirectResult:
    """EM of the direct update method, paper 2.5.1.

    With the stored parameters ``{pi_k^(0), mu_k^(0), Sigma_k^(0), E_k^(0)}``
    of a model trained on N points and ``tilde N`` new points ``tilde xi_j``,
    the cumulated posteriors ``E_k^(0)`` are held fixed and EM alternates

    * E-step: ``p_kj = pi_k N(tilde xi_j; mu_k, Sigma_k) / sum_i pi_i N(tilde xi_j; mu_i, Sigma_i)``,
      ``tilde E_k = sum_j p_kj``;
    * M-step: ``pi_k = (E_k^(0) + tilde E_k) / (N + tilde N)``,
      ``mu_k = (E_k^(0) mu_k^(0) + sum_j p_kj tilde xi_j) / (E_k^(0) + tilde E_k)``,
      ``Sigma_k = [E_k^(0) (Sigma_k^(0) + (mu_k^(0) - mu_k)(mu_k^(0) - mu_k)^T)
      + sum_j p_kj (tilde xi_j - mu_k)(tilde xi_j - mu_k)^T] / (E_k^(0) + tilde E_k)``.

    The regulariser is added with the weight of the new data only,
    ``reg_covar tilde E_k / (E_k^(0) + tilde E_k)``, so that, as
    ``Sigma_k^(0)`` already holds it, the total stays ``reg_covar`` however
    many updates are made. Iterations stop by
    :func:`gesturecli.gmm.has_converged` on the new data's average
    log-likelihood (the paper's C2 test).

    Parameters
    ----------
    gmm : GMM
        Stored model; its ``cumulated_posteriors`` are E_k^(0).
    n_points : int
        N, datapoints the stored model was trained on.
    x_new : ndarray, shape (tilde N, D)
    reg_covar : float or ndarray, shape (D,)
        The model's regulariser (one value per dimension, or one for all).
    tol : float
    max_iter : int

    Returns
    -------
    DirectResult
    """
    x = np.asarray(x_new, dtype=float)
    e0 = gmm.cumulated_posteriors
    mu0 = gmm.means
    sigma0 = gmm.covariances
    n_new = x.shape[0]
    d = x.shape[1]
    reg = reg_diagonal(reg_covar, d)
    cur = gmm
    resp, log_dens = posteriors(cur, x)
    result = DirectResult(gmm=gmm, log_likelihoods=[float(np.mean(log_dens))])
    for it in range(1, max_iter + 1):
        e_new = resp.sum(axis=0)
        total = e0 + e_new
        if np.any(total <= 0):
            raise NumericalError("a component has no weight left in the direct update")
        priors = total / (n_points + n_new)
        means = (e0[:, None] * mu0 + resp.T @ x) / total[:, None]
        covs = np.empty_like(sigma0)
        for k in range(cur.n_components):
            dm = mu0[k] - means[k]
            diff = x - means[k]
            new_part = (resp[:, k, None] * diff).T @ diff
            covs[k] = (e0[k] * (sigma0[k] + np.outer(dm, dm)) + new_part) / total[k]
            covs[k].flat[:: d + 1] += reg * (e_new[k] / total[k])
        cur = GMM(priors, means, covs, total)
        resp, log_dens = posteriors(cur, x)
        result.log_likelihoods.append(float(np.mean(log_dens)))
        result.gmm = cur
        result.n_iter = it
        if has_converged(result.log_likelihoods[-2], result.log_likelihoods[-1], tol):
            result.converged = True
            break
    if not result.converged:
        warnings.warn(f"direct update did not converge in {max_iter} iterations",
                      ConvergenceWarning, stacklevel=2)
    return result


def next_alpha(alpha: float) -> float:
    """The paper's recursive learning rate ``alpha^(t+1) = alpha^(t) / (alpha^(t) + 1)`` (2.5.2).

    From ``alpha^(0) = 1`` it gives 1/2, 1/3, 1/4, ...: the share
    ``tilde N / (N + tilde N)`` of a new demonstration when all have the same
    number of points.
    """
    return alpha / (alpha + 1.0)


def n_copies(n_samples: int, alpha: float) -> int:
    """``n_1 = [n alpha]``, the copies of the new demonstration (paper 2.5.2).

    The paper's nearest-integer function, with halves rounded up (so n = 5,
    alpha = 1/2 gives 3). May be 0 for a small alpha: see
    :func:`generative_counts`.
    """
    if not 0.0 < alpha <= 1.0:
        raise DataError(f"alpha must be in (0, 1], got {alpha}")
    if n_samples < 1:
        raise DataError(f"--samples must be at least 1, got {n_samples}")
    return int(math.floor(n_samples * alpha + 0.5))


def generative_counts(n_samples: int, alpha: float) -> tuple[int, int]:
    """Trajectories ``n`` and copies ``n_1`` of a generative update.

    ``n_1 = [n alpha]`` (:func:`n_copies`). With the paper's n = 5 and the
    recursive alpha = 1 / (number of demonstrations), ``n alpha`` rounds to 0
    from the 11th demonstration on, and the new demonstration would be
    ignored. In that case n is raised to ``[1 / alpha]`` so that one copy
    carries the share alpha; the caller reports it.

    Returns
    -------
    n : int
    n_1 : int
        At least 1.
    """
    n1 = n_copies(n_samples, alpha)
    if n1 >= 1:
        return n_samples, n1
    n = int(math.floor(1.0 / alpha + 0.5))
    return n, max(1, n_copies(n, alpha))


def sample_gmr_trajectories(
    gmm: GMM, steps: int, n_trajectories: int, rng: np.random.Generator, covariance: str = "paper"
) -> np.ndarray:
    """Trajectories drawn from the current GMR, ``xi_{i,j} ~ N(hat mu_j, hat Sigma_j)`` (2.5.2).

    Each point j of each trajectory i is drawn independently from the GMR
    mean and covariance at time step j: the paper's ``sum_k beta_k^2
    Sigma_k`` by default, or the exact mixture covariance (``"exact"``, see
    :func:`gesturecli.gmr.gmr`), which is wider and keeps more of the
    spread of the demonstrations learned so far.

    Parameters
    ----------
    gmm : GMM
    steps : int
        T.
    n_trajectories : int
    rng : numpy.random.Generator
    covariance : {"paper", "exact"}

    Returns
    -------
    ndarray, shape (n_trajectories * steps, D)
        Time step in the first column, trajectory after trajectory.
    """
    t = model_time(steps)
    reg = gmr(gmm, t, covariance=covariance)
    w, v = np.linalg.eigh(reg.covariance)  # (T, q), (T, q, q)
    root = v * np.sqrt(np.clip(w, 0.0, None))[:, None, :]
    out = []
    for _ in range(n_trajectories):
        z = rng.standard_normal(reg.mean.shape)
        out.append(np.column_stack([t, reg.mean + np.einsum("tqr,tr->tq", root, z)]))
    return np.vstack(out) if out else np.empty((0, gmm.n_dims))


@dataclass
class UpdateReport:
    """What an update did, for the history and the user.

    Attributes
    ----------
    method : str
    log_likelihood_before : float
        L (eq. 3) of the new demonstration under the model before the update.
    log_likelihood_after : float
        Its L under the updated model.
    threshold : float
        The recognition threshold it was checked against.
    forced : bool
        Whether the recognition check was overridden.
    alpha : float or None
        Learning rate used (generative).
    n_copies : int or None
        n_1 (generative).
    n_samples : int or None
        n actually used (generative); larger than asked when ``n alpha``
        would round to 0 (see :func:`generative_counts`).
    n_iter : int
    converged : bool
    filled_joints : tuple of str
        Joints not recorded by the demonstration, filled from the model.
    """

    method: str
    log_likelihood_before: float
    log_likelihood_after: float
    threshold: float
    forced: bool
    alpha: float | None
    n_copies: int | None
    n_samples: int | None
    n_iter: int
    converged: bool
    filled_joints: tuple[str, ...]


def update_model(
    model: GestureModel,
    demo: Demonstration,
    method: str = "direct",
    *,
    alpha: float | None = None,
    n_samples: int = DEFAULT_SAMPLES,
    seed: int = 0,
    force: bool = False,
    min_log_likelihood: float | None = None,
    sample_covariance: str = "paper",
) -> tuple[GestureModel, UpdateReport]:
    """Refine a model with one new demonstration (paper 2.5), without past data.

    Parameters
    ----------
    model : GestureModel
    demo : Demonstration
        With the model's joints; partial demonstrations are completed from
        the model's reproduction.
    method : {"direct", "generative"}
    alpha : float, optional
        Fixed learning rate of the generative method; default the paper's
        recursion from the stored alpha.
    n_samples : int
        n, trajectories of the generative training set.
    seed : int
        Seed of the generative sampling.
    force : bool
        Update even when the model does not recognise the demonstration.
    min_log_likelihood : float, optional
        Recognition threshold; default
        :func:`gesturecli.model.recognition_threshold`.
    sample_covariance : {"paper", "exact"}
        GMR covariance the generative method samples from (see
        :func:`sample_gmr_trajectories`).

    Returns
    -------
    model : GestureModel
        The updated model, with E_k, N, the demonstration count, alpha,
        the mean duration, the reference log-likelihoods and the history
        brought up to date.
    report : UpdateReport

    Raises
    ------
    NotRecognisedError
        When the demonstration's L is below the threshold and not ``force``.
    """
    if method not in METHODS:
        raise DataError(f"--method must be one of {', '.join(METHODS)}, got {method!r}")
    x_new = demonstration_data(model, demo)
    before = average_log_likelihood(model.gmm, x_new)
    threshold = recognition_threshold(model) if min_log_likelihood is None else min_log_likelihood
    if before < threshold and not force:
        which = demo.label or "the demonstration"
        raise NotRecognisedError(
            f"the model '{model.gesture or 'unnamed'}' does not recognise {which}: "
            f"its average log-likelihood {before:.2f} is below the threshold {threshold:.2f} "
            "(is it the same gesture?); use --force to update anyway"
        )
    n_new = x_new.shape[0]
    recursive_alpha = next_alpha(model.alpha)
    used_alpha: float | None = None
    n1: int | None = None
    n_used: int | None = None
    if method == "direct":
        res = direct_update_em(model.gmm, model.n_points, x_new, reg_covar=model.reg_covar,
                               tol=model.tol, max_iter=model.max_iter)
        gmm, n_iter, converged = res.gmm, res.n_iter, res.converged
    else:
        used_alpha = recursive_alpha if alpha is None else float(alpha)
        n_used, n1 = generative_counts(n_samples, used_alpha)
        rng = np.random.default_rng(seed)
        generated = sample_gmr_trajectories(model.gmm, model.steps, n_used - n1, rng, sample_covariance)
        data = np.vstack([np.tile(x_new, (n1, 1)), generated])
        res = em(data, model.gmm, reg_covar=model.reg_covar, tol=model.tol, max_iter=model.max_iter,
                 drop_empty=True)
        # Bookkeeping in units of real datapoints: E_k = pi_k (N + tilde N).
        total = model.n_points + n_new
        gmm = replace(res.gmm, cumulated_posteriors=res.gmm.priors * total)
        n_iter, converged = res.n_iter, res.converged
    after = average_log_likelihood(gmm, x_new)
    n_total = model.n_points + n_new
    n_demos = model.n_demonstrations + 1
    entry = HistoryEntry(
        timestamp=now_iso(),
        method=method,
        source=demo.source,
        sha256=str(demo.metadata.get("file_sha256", "")),
        n_points_added=n_new,
        n_points=n_total,
        n_demonstrations=n_demos,
        log_likelihood=after,
        log_likelihood_before=before,
    )
    new_model = replace(
        model,
        gmm=gmm,
        n_points=n_total,
        n_demonstrations=n_demos,
        alpha=recursive_alpha,
        mean_duration=(model.mean_duration * model.n_demonstrations + demo.duration) / n_demos,
        reference_log_likelihoods=model.reference_log_likelihoods + (after,),
        history=model.history + (entry,),
    )
    report = UpdateReport(
        method=method,
        log_likelihood_before=before,
        log_likelihood_after=after,
        threshold=threshold,
        forced=force and before < threshold,
        alpha=used_alpha,
        n_copies=n1,
        n_samples=n_used,
        n_iter=n_iter,
        converged=converged,
        filled_joints=unrecorded_joints(model, demo),
    )
    return new_model, report


@dataclass(frozen=True)
class Score:
    """A demonstration's score under one model (recognition, paper 2.3)."""

    name: str
    log_likelihood: float
    threshold: float

    @property
    def recognised(self) -> bool:
        """Whether L reaches the threshold."""
        return self.log_likelihood >= self.threshold

    @property
    def margin(self) -> float:
        """``L - threshold``: how far above (positive) or below the threshold the demonstration is."""
        return self.log_likelihood - self.threshold


def classify(
    demo: Demonstration,
    models: list[tuple[str, GestureModel]],
    min_log_likelihood: float | None = None,
) -> list[Score]:
    """Average log-likelihood (eq. 3) of a demonstration under each model, best first.

    Models whose joints differ from the demonstration's are skipped with a
    :class:`DataError` naming them only if none fits.

    Parameters
    ----------
    demo : Demonstration
    models : list of (name, GestureModel)
    min_log_likelihood : float, optional
        Same threshold for every model; default each model's own
        :func:`gesturecli.model.recognition_threshold`.

    Returns
    -------
    list of Score
        Sorted by decreasing log-likelihood.
    """
    scores = []
    errors = []
    for name, model in models:
        try:
            ll = average_log_likelihood(model.gmm, demonstration_data(model, demo))
        except DataError as exc:
            errors.append(f"{name}: {exc}")
            continue
        thr = recognition_threshold(model) if min_log_likelihood is None else min_log_likelihood
        scores.append(Score(name, ll, thr))
    if not scores:
        raise DataError("no model has the demonstration's joints: " + "; ".join(errors))
    return sorted(scores, key=lambda s: -s.log_likelihood)
