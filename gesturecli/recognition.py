"""Recognition: the calibrated threshold, the recognition rule and classification (paper 2.3).

A demonstration is recognised by a model when both parts of its average log-likelihood L
(eq. 3 plus the probabilistic PCA's residual term,
:func:`gesturecli.model.demonstration_log_likelihood_parts`) reach the model's thresholds
(:class:`Thresholds`, :func:`threshold_for`, :func:`is_recognised`). They are calibrated on the
model itself (:func:`recognition_threshold`): low quantiles of each part over repetitions of the
gesture the model predicts, with the variation between repetitions it has not seen yet
(:class:`RepetitionSpread`). :func:`classify` ranks models by L, the sum of the parts.

Pure computation; see docs/method.md#recognition.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from gesturecli.defaults import (  # noqa: F401 - re-exported: the defaults' home is gesturecli.defaults
    DEFAULT_RECOGNITION_QUANTILE,
    DEFAULT_RECOGNITION_RESIDUAL_SPREAD,
    DEFAULT_RECOGNITION_SAMPLES,
    DEFAULT_RECOGNITION_SPREAD,
)
from gesturecli.demonstration import Demonstration
from gesturecli.errors import DataError, GestureError
from gesturecli.gmm import LONG_ROWS, log_density
from gesturecli.gmr import gmr
from gesturecli.latent import expected_residual_log_density
from gesturecli.model import GestureModel, demonstration_log_likelihood_parts, model_time


class Thresholds(float):
    """A model's recognition thresholds, one per part of L (:func:`gesturecli.model.log_likelihood_parts`).

    As a number, ``latent + residual`` (``latent`` alone without a residual term): the least L a
    recognised demonstration can have; the rule itself is :func:`threshold_for`. Equal to another
    :class:`Thresholds`, or to a ``(latent, residual)`` pair (a model's ``threshold`` field), with
    the same two parts.

    Attributes
    ----------
    latent : float
        On the GMM part, the discrimination along the latent space (eq. 3).
    residual : float
        On the residual term, the discrimination off it; ``-inf`` for a plain PCA (no residual term).
    """

    latent: float
    residual: float

    def __new__(cls, latent: float, residual: float = -np.inf) -> Thresholds:
        obj = super().__new__(cls, float(latent) + (float(residual) if np.isfinite(residual) else 0.0))
        obj.latent, obj.residual = float(latent), float(residual)
        return obj

    def parts(self) -> tuple[float, float]:
        """``(latent, residual)``, as a model's ``threshold`` field and its file keep them."""
        return self.latent, self.residual

    def __eq__(self, other) -> bool:
        if isinstance(other, (Thresholds, tuple)):
            return self.parts() == tuple(other.parts() if isinstance(other, Thresholds) else other)
        return float(self) == other

    def __ne__(self, other) -> bool:
        return not self == other

    __hash__ = float.__hash__


def threshold_for(thresholds: Thresholds | float, parts):
    """The threshold on L that a demonstration with L's ``parts`` (GMM, residual) is held to.

    With a model's :class:`Thresholds` ``(t_g, t_r)``: ``max(t_g + L_r, L_g + t_r)``, so that
    ``L = L_g + L_r`` reaches it exactly when ``L_g >= t_g`` and ``L_r >= t_r`` (the recognition
    rule), and ``L - threshold = min(L_g - t_g, L_r - t_r)``, the margin of the part nearer its
    threshold. A single number (``--min-loglik``) is a threshold on L itself and is returned as is.

    Parameters
    ----------
    thresholds : Thresholds or float
    parts : pair of float, or of ndarray of shape (n,)
        ``(L_g, L_r)``.

    Returns
    -------
    float, or ndarray of shape (n,) for arrays of parts
    """
    latent_part, residual_part = np.asarray(parts[0], dtype=float), np.asarray(parts[1], dtype=float)
    if isinstance(thresholds, Thresholds):
        out = np.maximum(thresholds.latent + residual_part, latent_part + thresholds.residual)
    else:
        out = np.full(latent_part.shape, float(thresholds))
    return float(out) if out.ndim == 0 else out


def describe_thresholds(thresholds: Thresholds | float) -> str:
    """The recognition rule of ``thresholds`` in words, for tables and ``info``."""
    if not isinstance(thresholds, Thresholds):
        return f"L >= {float(thresholds):.3f}"
    if not np.isfinite(thresholds.residual):
        return f"L >= {thresholds.latent:.3f}"
    return f"GMM part >= {thresholds.latent:.3f} and residual part >= {thresholds.residual:.3f}"


def failed_part(thresholds: Thresholds | float, parts: tuple[float, float]) -> str:
    """Which part of L misses its threshold, in words ("" when none does, or for a number on L)."""
    if not isinstance(thresholds, Thresholds):
        return ""
    why = []
    if parts[0] < thresholds.latent:
        why.append(f"its GMM part {parts[0]:.2f} is below {thresholds.latent:.2f}, along the latent space")
    if parts[1] < thresholds.residual:
        why.append(f"its residual term {parts[1]:.2f} is below {thresholds.residual:.2f}, off the latent space")
    return "; ".join(why)


def thresholds_dict(thresholds: Thresholds | float) -> dict:
    """``thresholds`` for JSON: ``threshold`` (the GMM part's, or the one on L) and
    ``residual_threshold`` (None without one)."""
    if not isinstance(thresholds, Thresholds):
        return {"threshold": float(thresholds), "residual_threshold": None}
    r = thresholds.residual
    return {"threshold": thresholds.latent, "residual_threshold": r if np.isfinite(r) else None}


def is_recognised(log_likelihood: float, threshold: float) -> bool:
    """The recognition rule: L reaches the demonstration's threshold (:func:`threshold_for`), ``L >= threshold``."""
    return bool(log_likelihood >= threshold)


def part_quantile(quantile: float, n_residual: int) -> float:
    """The quantile each part's threshold is taken at, so that a predicted repetition fails either with ``quantile``.

    A predicted repetition's two parts are independent (:func:`predicted_repetition_parts`: the
    latent draws and the residual draws are separate), so it passes both quantiles ``p`` with
    probability ``(1 - p)^2``; ``p = 1 - sqrt(1 - quantile)`` (0.0253 for 0.05) makes that
    ``1 - quantile``. Without a residual term (``n_residual = 0``) the one part takes ``quantile``.
    """
    return float(quantile) if n_residual == 0 else float(1.0 - np.sqrt(1.0 - quantile))


def timing_warps(steps: int, n_warps: int, spread: float, rng: np.random.Generator) -> np.ndarray:
    """Random smooth monotone time warps of the step index 1..T, for recognition calibration.

    ``tau(t) = t + a_1 sin(pi u) + a_2 sin(2 pi u)``, ``u = (t - 1) / (T - 1)``, with
    ``a_i ~ N(0, (spread (T - 1))^2)`` clipped to ``|a_i| <= 0.95 (T - 1) / (3 pi)``,
    which keeps ``tau`` increasing and its ends at 1 and T: a demonstration
    that is early or late by up to about ``spread`` of its duration in its
    middle or its quarters, as a human's repetition is.

    Parameters
    ----------
    steps : int
        T.
    n_warps : int
    spread : float
        Standard deviation of the warp amplitudes as a share of the duration.
    rng : numpy.random.Generator

    Returns
    -------
    ndarray, shape (n_warps, T)
        Warped times, each row increasing from 1 to T.
    """
    t = model_time(steps)
    u = (t - 1.0) / max(steps - 1, 1)
    limit = 0.95 * (steps - 1) / (3.0 * np.pi)
    a = np.clip(rng.normal(0.0, spread * (steps - 1), size=(n_warps, 2)), -limit, limit)
    return t + a[:, :1] * np.sin(np.pi * u) + a[:, 1:] * np.sin(2.0 * np.pi * u)


@dataclass(frozen=True)
class RepetitionSpread:
    """How much a repetition of a gesture varies, as the recognition threshold assumes.

    Standard deviations, for a model learned from one demonstration (a model
    learned from n uses them over sqrt(n), :meth:`for_model`).

    Attributes
    ----------
    timing : float
        Time-warp amplitudes, as a share of the duration (:func:`timing_warps`).
    amplitude : float
        Relative scaling of the motion about its mean posture.
    offset : float
        Shift of every posture, as a share of the reproduction's standard
        deviation over time in each latent dimension.
    residual : float
        Shift of every posture off the latent space, in residual standard deviations sigma
        (:func:`predicted_residual_terms`; a probabilistic PCA only).
    """

    timing: float = DEFAULT_RECOGNITION_SPREAD[0]
    amplitude: float = DEFAULT_RECOGNITION_SPREAD[1]
    offset: float = DEFAULT_RECOGNITION_SPREAD[2]
    residual: float = DEFAULT_RECOGNITION_RESIDUAL_SPREAD

    def for_model(self, n_demonstrations: int) -> RepetitionSpread:
        """The variation a model of n demonstrations has not seen yet: each spread over sqrt(n).

        A model learned from one demonstration holds no variation between
        repetitions at all; one learned from n holds the variation among them
        in its covariances, and what it has not seen shrinks like the
        standard error of a mean.
        """
        f = 1.0 / np.sqrt(max(int(n_demonstrations), 1))
        return RepetitionSpread(self.timing * f, self.amplitude * f, self.offset * f, self.residual * f)


#: Points per step of the time grid on which the calibration evaluates GMR (eq. 4, 5); its mean
#: and the root of its covariance at a warped time are interpolated linearly between grid points.
CALIBRATION_GRID = 8
#: A grid interval is interpolated only where every eigenvector of the GMR covariance keeps its
#: direction and sign across it: ``v_j . v_j+1 >= 1 - SMOOTH_TURN`` (a turn below 2.6 degrees).
SMOOTH_TURN = 1e-3


def predicted_repetition_log_likelihoods(
    model: GestureModel, n_trajectories: int, spread: RepetitionSpread, seed: int = 0
) -> np.ndarray:
    """L of repetitions of the gesture drawn from the model: the sum of :func:`predicted_repetition_parts`.

    Returns
    -------
    ndarray, shape (n_trajectories,)
    """
    return np.sum(predicted_repetition_parts(model, n_trajectories, spread, seed), axis=0)


def predicted_repetition_parts(
    model: GestureModel, n_trajectories: int, spread: RepetitionSpread, seed: int = 0
) -> np.ndarray:
    """L's two parts (eq. 3's GMM part, the residual term) of repetitions drawn from the model (calibration).

    Repetition i follows a random time warp ``tau_i`` (:func:`timing_warps`):
    at step t its posture is ``m^ + c_i + (1 + b_i) (xi^_s(tau_i(t)) - m^) + e_it``
    with ``xi^_s`` the GMR mean (eq. 4, 5), ``e_it ~ N(0, Sigma^_ss(tau_i(t)))``
    drawn from the exact mixture covariance (so the spread between components
    counts), ``m^`` the reproduction's mean over time, an amplitude change
    ``b_i ~ N(0, spread.amplitude^2)`` and an offset ``c_i`` with
    ``c_id ~ N(0, (spread.offset s^_d)^2)`` in each latent dimension d (``s^_d``
    the reproduction's standard deviation over time). Each is scored at
    step t. ``e = R z`` with z standard normal and ``R = V diag(sqrt(w))`` from
    the eigen-decomposition of the covariance (:func:`noise_roots`): the GMM part. A probabilistic
    PCA's residual term of each is drawn independently (:func:`predicted_residual_terms`).

    The mean and R at the warped times come from GMR on a grid
    (:func:`regression_grid`, :func:`regression_at`), which gives the draws of GMR evaluated at every
    warped time to within its interpolation error (docs/method.md#recognition).
    All the random numbers are drawn first, in the order above; the repetitions
    are then built and scored in blocks of whole trajectories of at least 4096
    points (:func:`_trajectory_blocks`), the values of one pass bit for bit, whose
    arrays stay small and are reused.

    Returns
    -------
    ndarray, shape (2, n_trajectories)
        The GMM part, then the residual part (0 for a plain PCA).
    """
    rng = np.random.default_rng(seed)
    steps = model.steps
    tau = timing_warps(steps, n_trajectories, spread.timing, rng)
    grid = regression_grid(model)
    reference = grid[3]
    q = reference.shape[1]
    z = rng.standard_normal((n_trajectories * steps, q)).reshape(n_trajectories, steps, q)
    centre, extent = reference.mean(axis=0)[:, None, None], reference.std(axis=0)[:, None, None]
    b = rng.normal(0.0, spread.amplitude, size=(1, n_trajectories, 1))
    c = rng.normal(0.0, spread.offset, size=(n_trajectories, q)).T[:, :, None] * extent
    out = np.empty(n_trajectories)
    for block in _trajectory_blocks(n_trajectories, steps):
        at = regression_at(model, grid, tau[block].ravel())  # (q + q q, n_block T)
        x = np.empty((q + 1, at.shape[1]))  # the points scored, (t, posture), one row per dimension
        x[0] = np.tile(model_time(steps), len(block))
        _root_products(at[q:], z[block].reshape(-1, q).T, out=x[1:])  # the noise e
        mean = at[:q].reshape(q, len(block), steps)
        postures = x[1:].reshape(q, len(block), steps)
        postures += mean
        postures += b[:, block] * (mean - centre) + c[:, block]
        out[block] = log_density(model.gmm, x.T).reshape(len(block), steps).mean(axis=1)
    return np.stack([out, predicted_residual_terms(model, spread.residual, n_trajectories, rng)])


def predicted_residual_terms(model: GestureModel, spread: float, n_trajectories: int,
                             rng: np.random.Generator) -> np.ndarray:
    """The probabilistic PCA's residual term of each predicted repetition (0 for a plain PCA).

    A repetition's postures leave the latent space by ``c_r + e_r``: noise
    ``e_r ~ N(0, sigma^2 I)`` at each step and an offset ``c_r ~ N(0, (spread sigma)^2 I)``
    over the ``k = n_joints - n_latent`` residual dimensions, the same for the whole
    repetition (a posture the model has not seen, :attr:`RepetitionSpread.residual`). Averaged
    over the steps, the residual term (:func:`gesturecli.latent.residual_log_density`) is
    ``-k/2 (log(2 pi sigma^2) + 1) - |c_r|^2 / (2 sigma^2)``
    (:func:`gesturecli.latent.expected_residual_log_density`, and
    ``|c_r|^2 / sigma^2 = spread^2 chi^2_k``, drawn after every other draw of the calibration, so
    a plain PCA's thresholds are unchanged).

    Returns
    -------
    ndarray, shape (n_trajectories,)
    """
    k = model.latent.n_residual
    if k == 0:
        return np.zeros(n_trajectories)
    return expected_residual_log_density(model.latent) - 0.5 * spread**2 * rng.chisquare(k, size=n_trajectories)


def _trajectory_blocks(n_trajectories: int, steps: int) -> list[np.ndarray]:
    """The calibration's blocks: consecutive trajectories, each of ``LONG_ROWS`` (4096) points or more.

    :data:`gesturecli.gmm.LONG_ROWS` is :func:`gesturecli.gmm.log_density`'s long-row length, so
    each block is scored as in one pass over every trajectory; fewer points in all (below twice
    it) make one block.
    """
    per_block = -(-LONG_ROWS // max(steps, 1))
    n_blocks = max(1, n_trajectories // per_block)
    return np.array_split(np.arange(n_trajectories), n_blocks)


def regression_grid(model: GestureModel) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """GMR (mean, exact covariance, eq. 4, 5) on :func:`time_grid`, :data:`CALIBRATION_GRID` points per step.

    Returns
    -------
    start : ndarray, shape (q + q q, G)
        The mean and the root (:func:`regression_at`'s rows) at each grid point.
    end : ndarray, shape (q + q q, G)
        The same at the next grid point (the last repeated).
    smooth : ndarray of bool, shape (G,)
        :func:`smooth_intervals`.
    reference : ndarray, shape (T, q)
        The GMR mean at the steps 1..T.
    """
    reg = gmr(model.gmm, time_grid(model.steps), covariance="exact")
    w, v = np.linalg.eigh(reg.covariance)
    start = _columns(reg.mean, _roots(w, v))
    end = np.concatenate([start[:, 1:], start[:, -1:]], axis=1)
    return start, end, smooth_intervals(v), reg.mean[::CALIBRATION_GRID]


def regression_at(model: GestureModel, grid, tau: np.ndarray) -> np.ndarray:
    """The GMR mean and covariance root at times in [1, T], from a :func:`regression_grid`.

    At each time the mean and the root of :func:`noise_roots` are interpolated linearly
    between the two grid points around it (:func:`grid_weights`, :func:`interpolate_columns`).
    Where an eigenvector turns or changes sign within the interval (:func:`smooth_intervals`:
    eigenvalues close together, or LAPACK's sign convention flipping) GMR (eq. 4, 5, exact
    covariance) and the eigen-decomposition are evaluated at the time itself instead.

    Parameters
    ----------
    model : GestureModel
        T steps, q latent dimensions.
    grid : tuple
        :func:`regression_grid` of ``model``.
    tau : ndarray, shape (n,)

    Returns
    -------
    ndarray, shape (q + q q, n)
        Rows: the mean, then the root's entries ``R_ir`` in row ``q + q i + r``.
    """
    start, end, smooth, _ = grid
    lo, f = grid_weights(tau, model.steps)
    at = interpolate_columns(start, end, lo, f)
    exact = ~smooth[lo]
    if exact.any():
        there = gmr(model.gmm, tau[exact], covariance="exact")
        at[:, exact] = _columns(there.mean, noise_roots(there.covariance))
    return at


def _columns(mean: np.ndarray, roots: np.ndarray) -> np.ndarray:
    """Means (n, q) and roots (n, q, q) as the columns of one (q + q q, n) array."""
    return np.concatenate([mean, roots.reshape(len(roots), -1)], axis=1).T


def time_grid(steps: int) -> np.ndarray:
    """The calibration's time grid: ``1 + j / G`` from 1 to T (G = :data:`CALIBRATION_GRID`), shape (G (T - 1) + 1,).

    Step t is the grid point ``G (t - 1)``.
    """
    return 1.0 + np.arange(CALIBRATION_GRID * (steps - 1) + 1) / CALIBRATION_GRID


def grid_weights(tau: np.ndarray, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Where times in [1, T] fall on :func:`time_grid` g: ``tau = g[lo] + f (g[lo + 1] - g[lo])``.

    Parameters
    ----------
    tau : ndarray, shape (n,)
        Times in [1, T] (outside, the ends of the grid are used).
    steps : int
        T.

    Returns
    -------
    lo : ndarray of int, shape (n,)
        The grid point at or before each time, below the last one (if there are two or more).
    f : ndarray, shape (n,)
        The share of the way to the next grid point, in [0, 1].
    """
    last = CALIBRATION_GRID * (steps - 1)
    pos = np.clip((np.asarray(tau, dtype=float) - 1.0) * CALIBRATION_GRID, 0.0, last)
    lo = np.minimum(pos.astype(np.intp), max(last - 1, 0))
    return lo, pos - lo


def interpolate_columns(start: np.ndarray, end: np.ndarray, lo: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Linear interpolation across grid intervals: ``start[:, lo] + f (end[:, lo] - start[:, lo])``.

    Parameters
    ----------
    start, end : ndarray, shape (m, G)
        Values at the start and at the end of each grid interval (the end of interval j is grid
        point j + 1, the last repeated).
    lo : ndarray of int, shape (n,)
    f : ndarray, shape (n,)

    Returns
    -------
    ndarray, shape (m, n)
    """
    out = np.take(start, lo, axis=1)
    step = np.take(end - start, lo, axis=1)
    step *= f
    out += step
    return out


def noise_roots(covariances: np.ndarray) -> np.ndarray:
    """Roots ``R = V diag(sqrt(max(w, 0)))`` of covariances, ``R R^T = Sigma``, from ``np.linalg.eigh``.

    Negative eigenvalues (rounding in the exact GMR covariance of a nearly
    degenerate model) are clipped to zero; nothing is added to the diagonal.

    Parameters
    ----------
    covariances : ndarray, shape (n, q, q)

    Returns
    -------
    ndarray, shape (n, q, q)
        Column c is eigenvector c (ascending eigenvalues) times the root of its eigenvalue.
    """
    return _roots(*np.linalg.eigh(covariances))


def _roots(w: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``V diag(sqrt(max(w, 0)))`` from eigenvalues (n, q) and eigenvectors (n, q, q)."""
    return v * np.sqrt(np.clip(w, 0.0, None))[:, None, :]


def smooth_intervals(eigenvectors: np.ndarray) -> np.ndarray:
    """Grid intervals across which every eigenvector keeps its direction and sign, shape (G,).

    Interval j (grid points j, j + 1) is smooth when ``v_j,c . v_j+1,c >= 1 - SMOOTH_TURN`` for
    every column c; the last entry (past the end of the grid) is True.
    """
    dots = np.einsum("jqc,jqc->jc", eigenvectors[:-1], eigenvectors[1:])
    return np.append(np.all(dots >= 1.0 - SMOOTH_TURN, axis=1), True)


def _root_products(roots: np.ndarray, z: np.ndarray, out: np.ndarray) -> None:
    """``out[:, j] = R_j z[:, j]`` for roots as rows (q q, n) (row ``q i + r`` holds ``R_ir``) and z (q, n)."""
    q = z.shape[0]
    for i in range(q):
        np.multiply(roots[q * i], z[0], out=out[i])
        for r in range(1, q):
            out[i] += roots[q * i + r] * z[r]


def recognition_threshold(
    model: GestureModel,
    spread: RepetitionSpread | None = None,
    quantile: float = DEFAULT_RECOGNITION_QUANTILE,
    n_trajectories: int = DEFAULT_RECOGNITION_SAMPLES,
) -> Thresholds:
    """The least GMM part and residual part of L for a demonstration to be recognised, calibrated on the model.

    Over ``n_trajectories`` repetitions of the gesture predicted by the model
    (:func:`predicted_repetition_parts`) with the variation it has not seen yet
    (:meth:`RepetitionSpread.for_model`: the spreads of :data:`DEFAULT_RECOGNITION_SPREAD` and
    :data:`DEFAULT_RECOGNITION_RESIDUAL_SPREAD` for a one-demonstration model, each over sqrt(n)
    after n demonstrations), the :func:`part_quantile` of each part: a demonstration passes both
    (:func:`threshold_for`) unless it is less likely, along the latent space or off it, than all
    but the least likely ``quantile`` (:data:`DEFAULT_RECOGNITION_QUANTILE`) of those repetitions.
    A sum rule (L against one quantile of L) would let a posture that sits on the latent space
    (the residual term at its maximum, as a rest near the mean posture) make up for motion the GMM
    does not know. Deterministic (the sampling is seeded with the model's seed). With the default
    calibration, the model's own ``threshold`` when it holds one (:func:`calibrated`, or read from
    its file).

    The acceptance and refusal rates it gives are measured in
    docs/method.md#recognition (benchmarks/bench_recognition.py).

    Parameters
    ----------
    model : GestureModel
    spread : RepetitionSpread, optional
        Default ``RepetitionSpread()``.
    quantile : float
    n_trajectories : int

    Returns
    -------
    Thresholds
        ``residual`` is ``-inf`` for a plain PCA, whose GMM part takes ``quantile`` itself (as before).
    """
    default = spread is None and quantile == DEFAULT_RECOGNITION_QUANTILE and \
        n_trajectories == DEFAULT_RECOGNITION_SAMPLES
    if default and model.threshold is not None:
        return Thresholds(*model.threshold)
    s = (spread or RepetitionSpread()).for_model(model.n_demonstrations)
    latent_part, residual_part = predicted_repetition_parts(model, n_trajectories, s, seed=model.seed)
    k = model.latent.n_residual
    p = part_quantile(quantile, k)
    return Thresholds(float(np.quantile(latent_part, p)), float(np.quantile(residual_part, p)) if k else -np.inf)


def calibrated(model: GestureModel) -> GestureModel:
    """The model with its default recognition threshold (:func:`recognition_threshold`) in its
    ``threshold`` field, as its file keeps it; unchanged if it holds one already, and without one
    if GMR cannot reproduce it (reading the file again says why)."""
    if model.threshold is not None:
        return model
    try:
        return replace(model, threshold=recognition_threshold(model).parts())
    except GestureError:
        return model


@dataclass(frozen=True)
class Score:
    """A demonstration's score under one model (recognition, paper 2.3).

    ``threshold`` is the one on L the demonstration is held to (:func:`threshold_for`).
    """

    name: str
    log_likelihood: float
    threshold: float

    @property
    def recognised(self) -> bool:
        """Whether the model recognises the demonstration (:func:`is_recognised`)."""
        return is_recognised(self.log_likelihood, self.threshold)

    @property
    def margin(self) -> float:
        """``L - threshold``: how far above (positive) or below the threshold the demonstration is."""
        return self.log_likelihood - self.threshold


def score(name: str, model: GestureModel, demo: Demonstration, thresholds: Thresholds | float | None = None,
          alignment: str | None = None) -> Score:
    """A demonstration's :class:`Score` under one model: L, the sum of its two parts, and the threshold on L
    it is held to (:func:`threshold_for` of ``thresholds``, default the model's :func:`recognition_threshold`).

    Raises
    ------
    DataError
        The model's joints are not the demonstration's.
    """
    parts = demonstration_log_likelihood_parts(model, demo, alignment)
    thr = recognition_threshold(model) if thresholds is None else thresholds
    return Score(name, sum(parts), threshold_for(thr, parts))


def classify(
    demo: Demonstration,
    models: list[tuple[str, GestureModel]],
    min_log_likelihood: float | None = None,
    alignment: str | None = None,
) -> list[Score]:
    """Average log-likelihood (eq. 3) of a demonstration under each model, best first.

    Models whose joints differ from the demonstration's are skipped with a
    :class:`DataError` naming them only if none fits.

    Parameters
    ----------
    demo : Demonstration
    models : list of (name, GestureModel)
    min_log_likelihood : float, optional
        Same threshold on L for every model; default each model's own
        :func:`recognition_threshold` (both parts, :func:`threshold_for`).
    alignment : {"dtw", "none"}, optional
        Time alignment of the demonstration to each model; default each model's own
        (:func:`gesturecli.model.prepare_demonstration`).

    Returns
    -------
    list of Score
        Sorted by decreasing L (eq. 3 plus the residual term: the sum of the two parts).
    """
    scores = []
    errors = []
    for name, model in models:
        try:
            scores.append(score(name, model, demo, min_log_likelihood, alignment))
        except DataError as exc:
            errors.append(f"{name}: {exc}")
    if not scores:
        raise DataError("no model has the demonstration's joints: " + "; ".join(errors))
    return sorted(scores, key=lambda s: -s.log_likelihood)
