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
from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np

from gesturecli.defaults import DEFAULT_GROW, DEFAULT_SAMPLES
from gesturecli.demonstration import Demonstration
from gesturecli.errors import DataError, NotRecognisedError, NumericalError, SettingError
from gesturecli.gmm import (
    GMM,
    EMResult,
    em,
    finite_points,
    log_density,
    max_supported_components,
    reg_diagonal,
    scatter,
    weighted_moments,
)
from gesturecli.gmr import gmr
from gesturecli.growth import Grown, direct_update_objective, grow_components
from gesturecli.latent import updated_residual_variance
from gesturecli.model import (
    GestureModel,
    HistoryEntry,
    log_likelihood_parts,
    model_time,
    now_iso,
    posture_log_likelihood,
    prepare_demonstration,
    to_latent_data,
    unrecorded_joints,
)
from gesturecli.recognition import failed_part, is_recognised, noise_roots, recognition_threshold, threshold_for

METHODS = ("direct", "generative")


@dataclass(frozen=True, eq=False)  # arrays: == has no truth value, hashing is by identity
class DirectMStep:
    """The M-step of the direct update (paper 2.5.1), an :class:`~gesturecli.gmm.MStep`.

    With the stored parameters ``{pi_k^(0), mu_k^(0), Sigma_k^(0), E_k^(0)}``
    of a model trained on N points, ``E_k^(0)`` held fixed, and the
    responsibilities ``p_kj`` of the ``tilde N`` new points ``tilde xi_j``
    (``tilde E_k = sum_j p_kj``):
    ``pi_k = (E_k^(0) + tilde E_k) / (N + tilde N)``,
    ``mu_k = (E_k^(0) mu_k^(0) + sum_j p_kj tilde xi_j) / (E_k^(0) + tilde E_k)``,
    ``Sigma_k = [E_k^(0) (Sigma_k^(0) + (mu_k^(0) - mu_k)(mu_k^(0) - mu_k)^T)
    + sum_j p_kj (tilde xi_j - mu_k)(tilde xi_j - mu_k)^T] / (E_k^(0) + tilde E_k)``.

    The regulariser is added with the weight of the new data only,
    ``reg_covar tilde E_k / (E_k^(0) + tilde E_k)``, so that, as
    ``Sigma_k^(0)`` already holds it, the total stays ``reg_covar`` however
    many updates are made. The returned model's E_k are the totals
    ``E_k^(0) + tilde E_k`` of the last M-step.

    Attributes
    ----------
    stored : GMM
        The model before the update; its ``cumulated_posteriors`` are E_k^(0).
    n_points : int
        N.
    reg_covar : ndarray, shape (D,)
    """

    stored: GMM
    n_points: int
    reg_covar: np.ndarray
    label: ClassVar[str] = "direct update"

    def step(self, x: np.ndarray, resp: np.ndarray) -> GMM:
        """Updated parameters from the new points ``x`` (tilde N, D) and ``resp`` (tilde N, K)."""
        e0, mu0, sigma0 = self.stored.cumulated_posteriors, self.stored.means, self.stored.covariances
        e_new = resp.sum(axis=0)
        total = e0 + e_new
        if np.any(total <= 0):
            k = int(np.argmin(total))
            raise NumericalError(f"component {k + 1} of {total.size} has no weight left in the direct update: "
                                 "it held no earlier data and takes none of the new points")
        means = (e0[:, None] * mu0 + resp.T @ x) / total[:, None]
        d = x.shape[1]
        dm = mu0 - means
        # the new points' part is the batch M-step's scatter (gmm.scatter), over the pooled weight
        covs = (e0[:, None, None] * (sigma0 + dm[:, :, None] * dm[:, None, :])) / total[:, None, None]
        covs += scatter(x, resp, means, total)
        covs[:, range(d), range(d)] += self.reg_covar * (e_new / total)[:, None]
        return GMM(total / (self.n_points + x.shape[0]), means, covs, total)

    def finish(self, gmm: GMM, resp: np.ndarray) -> GMM:  # noqa: ARG002 (MStep's signature)
        """``gmm`` as the last M-step made it (E_k = E_k^(0) + tilde E_k)."""
        return gmm


def direct_update_em(
    gmm: GMM,
    n_points: int,
    x_new: np.ndarray,
    *,
    reg_covar: float | np.ndarray,
    tol: float,
    max_iter: int,
    init: GMM | None = None,
) -> EMResult:
    """EM of the direct update method, paper 2.5.1: :func:`gesturecli.gmm.em` with :class:`DirectMStep`.

    The E-step is the usual one on the new points; iterations stop by
    :func:`gesturecli.gmm.has_converged` on the new data's average
    log-likelihood (the paper's C2 test). With ``init`` of more components than ``gmm``
    (:mod:`gesturecli.growth`), EM starts from it and the components beyond ``gmm``'s K
    have ``E_k^(0) = 0``: they hold no earlier data, and their first M-step is the batch
    one on the new points they take.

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
    init : GMM, optional
        Where EM starts, default ``gmm``; K or more components, the first K ``gmm``'s.

    Returns
    -------
    EMResult
        ``gmm.cumulated_posteriors`` are the totals ``E_k^(0) + tilde E_k``
        and sum to ``N + tilde N``; ``log_likelihoods`` are the new data's.
    """
    x = finite_points(x_new)
    start = gmm if init is None else init
    stored = gmm if start.n_components == gmm.n_components else GMM(
        start.priors, np.vstack([gmm.means, start.means[gmm.n_components:]]),
        np.concatenate([gmm.covariances, start.covariances[gmm.n_components:]]),
        np.append(gmm.cumulated_posteriors, np.zeros(start.n_components - gmm.n_components)))
    step = DirectMStep(stored, n_points, reg_diagonal(reg_covar, x.shape[1]))
    return em(x, start, tol=tol, max_iter=max_iter, m_step=step)


def direct_update_grown(gmm: GMM, n_points: int, x_new: np.ndarray, *, max_components: int,
                        **settings) -> tuple[EMResult, Grown]:
    """The direct update (:func:`direct_update_em`) with components grown while BIC says they pay.

    :func:`gesturecli.growth.grow_components` on the update of K components: each candidate of
    K + j components is :func:`direct_update_em` from the kept mixture plus one seeded
    component (``E^(0) = 0``), compared on the direct update's own objective
    (:func:`gesturecli.growth.direct_update_objective`) with BIC's penalty at ``N + tilde N``
    points. With ``max_components <= K`` it is :func:`direct_update_em`.

    Parameters
    ----------
    gmm, n_points, x_new
        As in :func:`direct_update_em`.
    max_components : int
        K the growth stops at.
    **settings
        ``reg_covar``, ``tol``, ``max_iter`` of :func:`direct_update_em`.

    Returns
    -------
    EMResult
        The kept run.
    Grown
    """
    x = np.asarray(x_new, dtype=float)

    def refine(init: GMM | None) -> tuple[tuple[EMResult, list], GMM, float]:
        res, caught = _recorded(lambda: direct_update_em(gmm, n_points, x, init=init, **settings))
        return (res, caught), res.gmm, direct_update_objective(gmm, res.gmm, x)

    grown = grow_components(refine(None), x, refine, n_points=n_points + x.shape[0],
                            reg_covar=settings["reg_covar"], max_components=max_components)
    return _replayed(*grown.result), grown


def _recorded(run) -> tuple:
    """``run()`` and the warnings it issued, held back: only the kept candidate's reach the user."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = run()
    return res, [w.message for w in caught]


def _replayed(res, caught: list):
    """``res`` after the warnings :func:`_recorded` held back are issued again."""
    for message in caught:
        warnings.warn(message, stacklevel=3)
    return res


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
        raise SettingError("alpha", alpha, "must be in (0, 1]")
    if n_samples < 1:
        raise SettingError("n_samples", n_samples, "must be at least 1")
    return int(math.floor(n_samples * alpha + 0.5))


def generative_counts(n_samples: int, alpha: float) -> tuple[int, int, float]:
    """Generated trajectories ``n_2``, copies ``n_1`` and the copies' weight of a generative update.

    ``n_1 = [n alpha]`` (:func:`n_copies`) and ``n_2 = n - n_1``, each copy
    of weight 1. With the paper's n = 5 and the recursive alpha = 1 / (number
    of demonstrations), ``n alpha`` is below 1/2 from the 11th demonstration
    on and ``n_1`` would be 0: the new demonstration would be ignored. In that
    case n stays fixed (``n_2 = n`` trajectories generated, as the paper's
    ``n_1 = 0`` gives) and the new demonstration enters as one copy of the
    fractional weight :func:`copy_weight`, so that its share of the training
    set is alpha and EM sees ``(n + 1) T`` points however many
    demonstrations came before.

    Returns
    -------
    n_generated : int
        n_2.
    n_copies : int
        n_1, or 1 when ``n alpha < 1/2``.
    weight : float
        Weight of each copy: 1, or :func:`copy_weight` when ``n alpha < 1/2``.
    """
    n1 = n_copies(n_samples, alpha)
    if n1 >= 1:
        return n_samples - n1, n1, 1.0
    return n_samples, 1, copy_weight(n_samples, alpha)


def copy_weight(n_generated: int, alpha: float) -> float:
    """Weight w of one copy of the new demonstration beside ``n_2`` generated trajectories.

    The solution of ``w / (n_2 + w) = alpha``, ``w = alpha n_2 / (1 - alpha)``:
    the new demonstration's share of the weighted training set is alpha
    (paper 2.5.2), as ``n_1 / n`` is when ``n alpha`` is an integer.

    Parameters
    ----------
    n_generated : int
        n_2, at least 1.
    alpha : float
        In (0, 1).
    """
    if not 0.0 < alpha < 1.0 or n_generated < 1:
        raise DataError(f"a weighted copy needs alpha in (0, 1) and generated trajectories, got "
                        f"alpha = {alpha}, n_2 = {n_generated}")
    return alpha * n_generated / (1.0 - alpha)


@dataclass(frozen=True, eq=False)  # arrays: == has no truth value, hashing is by identity
class WeightedMStep:
    """The batch M-step (paper 2.3) with a weight per datapoint, an :class:`~gesturecli.gmm.MStep`.

    With the responsibilities ``P_kj`` of the E-step and the weights ``w_j``:
    ``E_k = sum_j w_j P_kj``, ``pi_k = E_k / sum_j w_j``,
    ``mu_k = sum_j w_j P_kj xi_j / E_k`` and
    ``Sigma_k = sum_j w_j P_kj (xi_j - mu_k)(xi_j - mu_k)^T / E_k`` plus
    ``reg_covar`` on the diagonal (:func:`gesturecli.gmm.weighted_moments` of
    ``w_j P_kj``). EM then maximises the weighted average log-likelihood
    ``sum_j w_j log p(xi_j) / sum_j w_j``, the L that :func:`gesturecli.gmm.em`
    watches for an M-step with ``weights``. With integer weights it is the
    batch EM on the data with point j repeated ``w_j`` times. The returned
    model's E_k are the weighted posteriors under its own parameters.

    Attributes
    ----------
    weights : ndarray, shape (N,)
        Positive.
    reg_covar : ndarray, shape (D,)
    """

    weights: np.ndarray
    reg_covar: np.ndarray
    label: ClassVar[str] = "EM"

    def __post_init__(self) -> None:
        w = self.weights
        if w.ndim != 1 or not np.all(np.isfinite(w)) or np.any(w <= 0):
            raise DataError("the weights of a weighted M-step must be finite positive numbers, one per datapoint")

    def step(self, x: np.ndarray, resp: np.ndarray) -> GMM:
        """Priors, means, covariances and E_k from ``x`` (N, D), ``resp`` (N, K) and the weights."""
        cumulated, means, covs = weighted_moments(x, resp * self.weights[:, None], self.reg_covar)
        return GMM(cumulated / self.weights.sum(), means, covs, cumulated)

    def finish(self, gmm: GMM, resp: np.ndarray) -> GMM:
        """``gmm`` with E_k = sum_j w_j P_kj under its own parameters."""
        return replace(gmm, cumulated_posteriors=self.weights @ resp)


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
    root = noise_roots(reg.covariance)  # (T, q, q), R R^T = hat Sigma_j
    out = []
    for _ in range(n_trajectories):
        z = rng.standard_normal(reg.mean.shape)
        out.append(np.column_stack([t, reg.mean + np.einsum("tqr,tr->tq", root, z)]))
    return np.vstack(out) if out else np.empty((0, gmm.n_dims))


@dataclass(frozen=True, eq=False)  # arrays: == has no truth value, hashing is by identity
class GenerativeResult:
    """Outcome of :func:`generative_update_em`.

    Attributes
    ----------
    em : EMResult
        The EM run; ``em.gmm.cumulated_posteriors`` are in units of real
        datapoints, ``pi_k (N + tilde N)``.
    alpha : float
        The learning rate used.
    n_copies : int
        n_1, copies of the new demonstration in the training set.
    n_samples : int
        n, as asked.
    n_generated : int
        n_2, trajectories drawn from the GMR.
    copy_weight : float
        Weight of each copy in EM: 1, or below 1 when ``n alpha < 1/2``
        (see :func:`generative_counts`).
    grown : Grown or None
        The growth of the mixture (:func:`gesturecli.growth.grow_components`), None when not
        asked for.
    """

    em: EMResult
    alpha: float
    n_copies: int
    n_samples: int
    n_generated: int
    copy_weight: float
    grown: Grown | None = None


def generative_update_em(
    gmm: GMM,
    n_points: int,
    x_new: np.ndarray,
    *,
    alpha: float,
    n_samples: int,
    steps: int,
    seed: int,
    sample_covariance: str,
    reg_covar: float | np.ndarray,
    tol: float,
    max_iter: int,
    max_components: int = 0,
) -> GenerativeResult:
    """The generative update method, paper 2.5.2.

    The training set is ``n_1 = [n alpha]`` copies of the new demonstration
    and ``n_2 = n - n_1`` trajectories drawn from the current model's GMR
    (:func:`generative_counts`, :func:`sample_gmr_trajectories`, seeded with
    ``seed``); batch EM (:func:`gesturecli.gmm.em`) refines the current
    model on it, removing components that no longer explain any point. When
    ``n alpha < 1/2`` (``n_1`` would be 0), the new demonstration is one copy
    beside ``n`` generated trajectories, weighted so that its share is alpha
    (:func:`copy_weight`, EM with :class:`WeightedMStep`). The cumulated
    posteriors are then put in units of real datapoints,
    ``E_k = pi_k (N + tilde N)``, for the next direct update.

    With ``max_components`` above K, components are grown on the same training set
    (:func:`gesturecli.growth.grow_components`: each candidate is this EM from the kept
    mixture plus one component seeded on the new demonstration, compared on the training set's
    (weighted) log-likelihood with BIC's penalty at its ``sum_j w_j`` points), which is the
    choice of K by BIC on the regenerated and new data, starting from the model's own K.

    Parameters
    ----------
    gmm : GMM
        The current model.
    n_points : int
        N, datapoints it was trained on.
    x_new : ndarray, shape (T, D)
        The new demonstration as the model's datapoints.
    alpha : float
        Learning rate, in (0, 1] (the paper's recursion: :func:`next_alpha`).
    n_samples : int
        n.
    steps : int
        T.
    seed : int
    sample_covariance : {"paper", "exact"}
    reg_covar : float or ndarray, shape (D,)
    tol : float
    max_iter : int
    max_components : int
        Growth's limit on K; K or below (default): no growth.

    Returns
    -------
    GenerativeResult
    """
    n2, n1, weight = generative_counts(n_samples, alpha)
    rng = np.random.default_rng(seed)
    generated = sample_gmr_trajectories(gmm, steps, n2, rng, sample_covariance)
    data = np.vstack([np.tile(x_new, (n1, 1)), generated])
    weights = np.concatenate([np.full(n1 * x_new.shape[0], weight), np.ones(generated.shape[0])])
    m_step = None if weight == 1.0 else WeightedMStep(weights, reg_diagonal(reg_covar, data.shape[1]))

    def refine(init: GMM) -> tuple[tuple[EMResult, list], GMM, float]:
        res, caught = _recorded(lambda: em(data, init, reg_covar=reg_covar, tol=tol, max_iter=max_iter,
                                           drop_empty=True, m_step=m_step))
        return (res, caught), res.gmm, float(weights @ log_density(res.gmm, data))

    grown = None
    if max_components > gmm.n_components:
        grown = grow_components(refine(gmm), x_new, refine, n_points=float(weights.sum()), reg_covar=reg_covar,
                                max_components=max_components)
        res = _replayed(*grown.result)
    else:
        res = em(data, gmm, reg_covar=reg_covar, tol=tol, max_iter=max_iter, drop_empty=True, m_step=m_step)
    res.gmm = replace(res.gmm, cumulated_posteriors=res.gmm.priors * (n_points + x_new.shape[0]))
    return GenerativeResult(res, alpha, n1, n_samples, n2, weight, grown)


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
        The threshold on L it was checked against (:func:`gesturecli.recognition.threshold_for`).
    forced : bool
        Whether the recognition check was overridden.
    alpha : float or None
        Learning rate used (generative).
    n_copies : int or None
        n_1 (generative).
    n_samples : int or None
        n (generative).
    n_generated : int or None
        n_2, trajectories drawn from the GMR (generative); EM sees
        ``(n_generated + n_copies) T`` datapoints.
    copy_weight : float or None
        Weight of each copy of the new demonstration (generative): 1, or
        below 1 when ``n alpha`` would round to 0 copies (see
        :func:`generative_counts`).
    n_iter : int
    converged : bool
    filled_joints : tuple of str
        Joints not recorded by the demonstration, filled from the model.
    components_before : int
        K before the update.
    components_added : int
        Components grown (:mod:`gesturecli.growth`; 0 without growth or when it did not pay).
    """

    method: str
    log_likelihood_before: float
    log_likelihood_after: float
    threshold: float
    forced: bool
    alpha: float | None
    n_copies: int | None
    n_samples: int | None
    n_generated: int | None
    copy_weight: float | None
    n_iter: int
    converged: bool
    filled_joints: tuple[str, ...]
    components_before: int = 0
    components_added: int = 0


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
    alignment: str | None = None,
    grow: bool = DEFAULT_GROW,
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
        :func:`gesturecli.recognition.recognition_threshold`.
    sample_covariance : {"paper", "exact"}
        GMR covariance the generative method samples from (see
        :func:`sample_gmr_trajectories`).
    alignment : {"dtw", "none"}, optional
        Time alignment of the demonstration to the model
        (:func:`gesturecli.model.prepare_demonstration`); default the model's. Recorded in the
        history.
    grow : bool
        Let the update add components to learn a demonstration the model does not recognise
        (``force``), as many as BIC says it needs (:func:`direct_update_grown`,
        :func:`generative_update_em`'s ``max_components``), up to the K the data support
        (:func:`gesturecli.gmm.max_supported_components` of N + T points). A recognised
        demonstration is a repetition the K components explain: it never grows them; nor does
        a model whose K was fixed (``bic`` None: ``fit --components``). Recorded in the history.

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
        raise SettingError("method", method, f"must be one of {', '.join(METHODS)}")
    prepared = prepare_demonstration(model, demo, alignment)
    x_new = to_latent_data(model.latent, prepared, model.steps)
    parts = log_likelihood_parts(model.gmm, model.latent, x_new, prepared.angles)  # demonstration_log_likelihood_parts
    before = sum(parts)
    thr = recognition_threshold(model) if min_log_likelihood is None else min_log_likelihood
    threshold = threshold_for(thr, parts)
    if not is_recognised(before, threshold) and not force:
        raise NotRecognisedError(
            f"the model '{model.gesture or 'unnamed'}' does not recognise {demo.label or 'the demonstration'}: "
            f"its average log-likelihood {before:.2f} is below the threshold {threshold:.2f} "
            f"({failed_part(thr, parts) or 'L'}; is it the same gesture?); use --force to update anyway"
        )
    recursive_alpha = next_alpha(model.alpha)
    settings = {"reg_covar": model.reg_covar, "tol": model.tol, "max_iter": model.max_iter}
    gen: GenerativeResult | None = None
    # A recognised demonstration is one the K components explain; a K the user fixed (no BIC table) is kept.
    needs = grow and model.bic is not None and not is_recognised(before, threshold)
    cap = max_supported_components(model.n_points + x_new.shape[0], x_new.shape[1]) if needs else 0
    if method == "direct" and cap > model.n_components:
        res, _ = direct_update_grown(model.gmm, model.n_points, x_new, max_components=cap, **settings)
    elif method == "direct":
        res = direct_update_em(model.gmm, model.n_points, x_new, **settings)
    else:
        gen = generative_update_em(
            model.gmm, model.n_points, x_new, alpha=recursive_alpha if alpha is None else float(alpha),
            n_samples=n_samples, steps=model.steps, seed=seed, sample_covariance=sample_covariance,
            max_components=cap, **settings)
        res = gen.em
    new_model = _with_update(model, demo, (x_new, prepared.angles), res.gmm, method, recursive_alpha, before,
                             (model.alignment if alignment is None else alignment, "bic" if grow else "off"))
    after = new_model.reference_log_likelihoods[-1]
    report = UpdateReport(
        method=method, log_likelihood_before=before, log_likelihood_after=after,
        threshold=threshold, forced=force and not is_recognised(before, threshold),
        alpha=gen.alpha if gen else None, n_copies=gen.n_copies if gen else None,
        n_samples=gen.n_samples if gen else None, n_generated=gen.n_generated if gen else None,
        copy_weight=gen.copy_weight if gen else None, n_iter=res.n_iter, converged=res.converged,
        filled_joints=unrecorded_joints(model, demo), components_before=model.n_components,
        components_added=max(res.gmm.n_components - model.n_components, 0),
    )
    return new_model, report


def _with_update(model: GestureModel, demo: Demonstration, learned: tuple[np.ndarray, np.ndarray], gmm: GMM,
                 method: str, alpha: float, before: float, recorded: tuple[str, str]) -> GestureModel:
    """The model after an update: GMM, residual variance, counts, alpha, mean duration, references, history.

    ``learned`` is the prepared demonstration's datapoints (T, D) and postures (T, n_joints); its L under the new model
    (:func:`gesturecli.model.posture_log_likelihood`) is the last reference and the history's
    ``log_likelihood``. ``recorded`` is the alignment and the growth setting the history keeps.
    """
    alignment, growth = recorded
    n_new = model.steps  # a demonstration is T datapoints (demonstration_data)
    n_demos = model.n_demonstrations + 1
    x_new, postures = learned
    latent = replace(model.latent, residual_variance=updated_residual_variance(model.latent, model.n_points, postures))
    after = posture_log_likelihood(gmm, latent, x_new, postures)
    entry = HistoryEntry(
        timestamp=now_iso(),
        method=method,
        source=demo.source,
        sha256=str(demo.metadata.get("file_sha256", "")),
        n_points_added=n_new,
        n_points=model.n_points + n_new,
        n_demonstrations=n_demos,
        log_likelihood=after,
        log_likelihood_before=before,
        alignment=alignment,
        n_components=gmm.n_components,
        growth=growth,
    )
    return replace(
        model,
        gmm=gmm,
        latent=latent,
        n_points=model.n_points + n_new,
        n_demonstrations=n_demos,
        alpha=alpha,
        mean_duration=(model.mean_duration * model.n_demonstrations + demo.duration) / n_demos,
        reference_log_likelihoods=model.reference_log_likelihoods + (after,),
        history=model.history + (entry,),
        threshold=None,  # the old model's: the new one is calibrated on its own
    )
