"""Recognition: the calibrated threshold, the recognition rule and classification (paper 2.3).

A demonstration is recognised by a model when its average log-likelihood L
(eq. 3, :func:`gesturecli.model.demonstration_log_likelihood`) reaches the
model's threshold (:func:`is_recognised`). The threshold is calibrated on the
model itself (:func:`recognition_threshold`): a low quantile of L over
repetitions of the gesture the model predicts, with the variation between
repetitions it has not seen yet (:class:`RepetitionSpread`). :func:`classify`
ranks models by L.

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
from gesturecli.model import GestureModel, demonstration_log_likelihood, model_time


def is_recognised(log_likelihood: float, threshold: float) -> bool:
    """The recognition rule: L (eq. 3) reaches the threshold, ``L >= threshold``."""
    return bool(log_likelihood >= threshold)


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
    """L (eq. 3) of repetitions of the gesture drawn from the model (recognition calibration).

    Repetition i follows a random time warp ``tau_i`` (:func:`timing_warps`):
    at step t its posture is ``m^ + c_i + (1 + b_i) (xi^_s(tau_i(t)) - m^) + e_it``
    with ``xi^_s`` the GMR mean (eq. 4, 5), ``e_it ~ N(0, Sigma^_ss(tau_i(t)))``
    drawn from the exact mixture covariance (so the spread between components
    counts), ``m^`` the reproduction's mean over time, an amplitude change
    ``b_i ~ N(0, spread.amplitude^2)`` and an offset ``c_i`` with
    ``c_id ~ N(0, (spread.offset s^_d)^2)`` in each latent dimension d (``s^_d``
    the reproduction's standard deviation over time). Each is scored at
    step t. ``e = R z`` with z standard normal and ``R = V diag(sqrt(w))`` from
    the eigen-decomposition of the covariance (:func:`noise_roots`). A probabilistic PCA's
    residual term is added to each (:func:`predicted_residual_terms`).

    The mean and R at the warped times come from GMR on a grid
    (:func:`regression_grid`, :func:`regression_at`), which gives the draws of GMR evaluated at every
    warped time to within its interpolation error (docs/method.md#recognition).
    All the random numbers are drawn first, in the order above; the repetitions
    are then built and scored in blocks of whole trajectories of at least 4096
    points (:func:`_trajectory_blocks`), the values of one pass bit for bit, whose
    arrays stay small and are reused.

    Returns
    -------
    ndarray, shape (n_trajectories,)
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
    return out + predicted_residual_terms(model, spread.residual, n_trajectories, rng)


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
) -> float:
    """Least average log-likelihood for a demonstration to be recognised, calibrated on the model.

    The ``quantile`` (:data:`DEFAULT_RECOGNITION_QUANTILE`) of L (eq. 3) over
    ``n_trajectories`` repetitions of the gesture predicted by the model
    (:func:`predicted_repetition_log_likelihoods`) with the variation it has
    not seen yet (:meth:`RepetitionSpread.for_model`: the spreads of
    :data:`DEFAULT_RECOGNITION_SPREAD` for a one-demonstration model, each
    over sqrt(n) after n demonstrations). A demonstration at the threshold is
    as likely under the model as the least likely ``quantile`` of those
    repetitions. Deterministic (the sampling is seeded with the model's seed).
    With the default calibration, the model's own ``threshold`` when it holds
    one (:func:`calibrated`, or read from its file).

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
    float
    """
    default = spread is None and quantile == DEFAULT_RECOGNITION_QUANTILE and \
        n_trajectories == DEFAULT_RECOGNITION_SAMPLES
    if default and model.threshold is not None:
        return model.threshold
    s = (spread or RepetitionSpread()).for_model(model.n_demonstrations)
    lls = predicted_repetition_log_likelihoods(model, n_trajectories, s, seed=model.seed)
    return float(np.quantile(lls, quantile))


def calibrated(model: GestureModel) -> GestureModel:
    """The model with its default recognition threshold (:func:`recognition_threshold`) in its
    ``threshold`` field, as its file keeps it; unchanged if it holds one already, and without one
    if GMR cannot reproduce it (reading the file again says why)."""
    if model.threshold is not None:
        return model
    try:
        return replace(model, threshold=recognition_threshold(model))
    except GestureError:
        return model


@dataclass(frozen=True)
class Score:
    """A demonstration's score under one model (recognition, paper 2.3)."""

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
        Same threshold for every model; default each model's own
        :func:`recognition_threshold`.
    alignment : {"dtw", "none"}, optional
        Time alignment of the demonstration to each model; default each model's own
        (:func:`gesturecli.model.prepare_demonstration`).

    Returns
    -------
    list of Score
        Sorted by decreasing log-likelihood.
    """
    scores = []
    errors = []
    for name, model in models:
        try:
            ll = demonstration_log_likelihood(model, demo, alignment)
        except DataError as exc:
            errors.append(f"{name}: {exc}")
            continue
        thr = recognition_threshold(model) if min_log_likelihood is None else min_log_likelihood
        scores.append(Score(name, ll, thr))
    if not scores:
        raise DataError("no model has the demonstration's joints: " + "; ".join(errors))
    return sorted(scores, key=lambda s: -s.log_likelihood)
