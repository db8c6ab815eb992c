"""Spotting: where in a long recording known gestures happen (issue 27).

Each model slides over the recording: windows of :data:`SCALES` times its mean duration, one
every :data:`HOP` of the window's length, each scored with the model's L, the average
log-likelihood of eq. (3) of the window resampled to the model's T steps
(:func:`gesturecli.model.demonstration_log_likelihood`, the score of ``classify``). The
windows whose L reaches the model's threshold (:func:`gesturecli.recognition.is_recognised`)
are candidates; :func:`non_maximum_suppression` keeps, among overlapping candidates of every
model, the one of highest L, as ``classify`` ranks models.

The scoring is vectorised: the recording is projected into each model's latent space once
(the projection is affine, so it commutes with the linear interpolation of the resampling);
for one window length every window's T resampled points sit at the same fractional frame
offsets, so the resampling is one gather and one weighted sum for all windows; the GMM
densities of all the windows' points are computed in blocks (:func:`gesturecli.gmm.log_density`).

Pure computation: no file I/O.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace

import numpy as np

from gesturecli.demonstration import Demonstration, joint_list, recorded_joints, select_joints
from gesturecli.errors import DataError
from gesturecli.gmm import log_density
from gesturecli.latent import residual_basis, residual_log_density_of_energy
from gesturecli.model import GestureModel, model_time, reproduce
from gesturecli.recognition import Thresholds, recognition_threshold, threshold_for

#: Window durations, as multiples of a model's mean duration (about 0.6x to 1.6x, 11 lengths
#: 10 % apart).
SCALES = tuple(float(s) for s in np.geomspace(0.6, 1.6, 11))
#: Window start step, as a share of the window's length.
HOP = 0.05
#: Two candidates overlap when their intersection exceeds this share of the shorter one.
OVERLAP = 0.3
#: Points scored per block (windows x T): the block's arrays stay a few megabytes.
BLOCK_POINTS = 1 << 16
#: A clock is uniform when every step is within this share of the median step.
CLOCK_TOLERANCE = 1e-3


@dataclass(frozen=True)
class Detection:
    """A gesture found in the recording: frames ``start..end`` (both included) and its score.

    Attributes
    ----------
    name : str
        The model's name (its file).
    gesture : str
    start, end : int
        Frames of the recording.
    start_s, end_s : float
        Their times (seconds on the recording's clock).
    log_likelihood : float
        L (eq. 3) of the window under the model.
    threshold : float
        The threshold on L the window is held to (:func:`gesturecli.recognition.threshold_for`).
    """

    name: str
    gesture: str
    start: int
    end: int
    start_s: float
    end_s: float
    log_likelihood: float
    threshold: float

    @property
    def margin(self) -> float:
        """``L - threshold``: how far above the threshold the window is."""
        return self.log_likelihood - self.threshold


@dataclass(frozen=True)
class Candidates:
    """Every window one model recognises: frames, L, the threshold on L each is held to (arrays of shape (n,))."""

    name: str
    gesture: str
    start: np.ndarray
    end: np.ndarray
    log_likelihood: np.ndarray
    threshold: np.ndarray
    windows: int


def uniform_clock(demo: Demonstration) -> Demonstration:
    """The recording itself when its clock is uniform, else resampled onto one, with a warning.

    Uniform: every step within :data:`CLOCK_TOLERANCE` of the median step. Otherwise the angles
    are interpolated linearly at the median step (the scores then differ a little from those of
    the recording's own frames, which the warning says).
    """
    step = float(np.median(np.diff(demo.time)))
    if np.all(np.abs(np.diff(demo.time) - step) <= CLOCK_TOLERANCE * step):
        return demo
    n = int(np.floor(demo.duration / step)) + 1
    warnings.warn(f"{demo.label or 'the recording'}: its samples are not evenly spaced; spotting "
                  f"resamples it to {n} samples at its median step, {step:.4g} s", stacklevel=2)
    time = demo.time[0] + step * np.arange(n)
    angles = np.column_stack([np.interp(time, demo.time, demo.angles[:, j]) for j in range(demo.n_joints)])
    return replace(demo, time=time, angles=angles)


def latent_recording(model: GestureModel, demo: Demonstration) -> tuple[np.ndarray, np.ndarray]:
    """The recording in the model's latent space and off it, and what its unrecorded joints add at each step.

    ``W (theta - m)``, with ``W = [A; B]`` the projection of eq. 6 and the residual directions
    of the probabilistic PCA (:func:`gesturecli.latent.residual_basis`; none for a plain PCA),
    splits into the recorded joints' part, one row per frame, and the unrecorded joints' part,
    which :func:`gesturecli.model.complete_demonstration` fills with the model's reproduction at
    step k: a constant of each step. Both parts are linear in the posture, so they interpolate
    as the postures do (:func:`window_log_likelihoods`).

    Returns
    -------
    frames : ndarray, shape (N, q + k)
        ``W_r (theta_r - m_r)`` of every frame, r the model's joints the recording recorded: the
        latent posture in the first q columns, the residual coordinates in the k others
        (``k = model.latent.n_residual``).
    steps : ndarray, shape (T, q + k)
        ``W_u (theta^_u(k) - m_u)`` at each step k, u the others (zeros if none).

    Raises
    ------
    DataError
        If the recording recorded none of the model's joints.
    """
    try:
        aligned = select_joints(demo, model.joint_names)
    except DataError:
        raise DataError(f"{demo.label or 'the recording'} recorded none of the model's joints "
                        f"({joint_list(model.joint_names)}; it recorded {joint_list(recorded_joints(demo))})"
                        ) from None
    rec = aligned.recorded
    w, m = np.vstack([model.latent.projection, residual_basis(model.latent)]), model.latent.mean
    frames = (aligned.angles[:, rec] - m[rec]) @ w[:, rec].T
    steps = np.zeros((model.steps, w.shape[0]))
    if not rec.all():
        played = reproduce(model).angles
        steps = (played[:, ~rec] - m[~rec]) @ w[:, ~rec].T
    return frames, steps


def window_log_likelihoods(model: GestureModel, frames: np.ndarray, steps: np.ndarray, width: int,
                           starts: np.ndarray, energy=None) -> np.ndarray:
    """L of the windows: the sum of :func:`window_log_likelihood_parts`, shape (n,)."""
    return np.sum(window_log_likelihood_parts(model, frames, steps, width, starts, energy), axis=0)


def window_log_likelihood_parts(model: GestureModel, frames: np.ndarray, steps: np.ndarray, width: int,
                                starts: np.ndarray, energy=None) -> np.ndarray:
    """L's two parts (the GMM's, eq. 3, and the residual term's) of the windows ``a..a + width``
    (frames) of a latent recording, for each start a.

    Each window is resampled to T points at the fractional frames ``a + width k / (T - 1)``
    (what :func:`gesturecli.demonstration.resample` does on an even clock), by linear
    interpolation of ``frames`` (:func:`latent_recording`), ``steps[k]`` added: the latent
    posture ``z_k`` and the residual coordinates ``b_k`` of the resampled posture. The points
    ``(k + 1, z_k)`` are scored with :func:`gesturecli.gmm.log_density`, the residual term
    :func:`gesturecli.latent.residual_log_density_of_energy` of ``|b_k|^2`` the other part (those
    of :func:`gesturecli.model.log_likelihood_parts`), each averaged over k.

    Parameters
    ----------
    model : GestureModel
    frames : ndarray, shape (N, q + k)
    steps : ndarray, shape (T, q + k)
    width : int
        Frames from a window's first to its last, 1 or more.
    starts : ndarray of int, shape (n,)
        ``0 <= a`` and ``a + width < N``.
    energy : callable, optional
        :func:`residual_energies` of ``frames`` and ``steps`` (computed here when not given; one
        per recording serves every width).

    Returns
    -------
    ndarray, shape (2, n)
        The GMM part, then the residual part (0 for a plain PCA).
    """
    n_steps, q = steps.shape[0], model.latent.n_latent
    pos = width * np.arange(n_steps) / max(n_steps - 1, 1)
    lo = np.minimum(np.floor(pos).astype(np.intp), width - 1)
    f = (pos - lo)[None, :, None]
    latent_frames, latent_steps = np.ascontiguousarray(frames[:, :q]), steps[:, :q]
    delta = np.diff(latent_frames, axis=0)  # frame j to j + 1
    energy = residual_energies(frames[:, q:], steps[:, q:]) if energy is None else energy
    per_block = max(1, min(BLOCK_POINTS // n_steps, starts.shape[0]))
    out = np.zeros((2, starts.shape[0]))
    x = np.empty((per_block * n_steps, 1 + q))  # the points (step, latent posture) of a block
    x[:, 0] = np.tile(model_time(n_steps), per_block)
    z = np.empty((per_block, n_steps, q))
    dz = np.empty_like(z)
    for b in range(0, starts.shape[0], per_block):
        idx = starts[b:b + per_block, None] + lo[None, :]  # (n_block, T)
        n = idx.shape[0]
        np.take(latent_frames, idx, axis=0, out=z[:n])
        np.take(delta, idx, axis=0, out=dz[:n])
        dz[:n] *= f
        z[:n] += dz[:n]
        z[:n] += latent_steps
        x[: n * n_steps, 1:] = z[:n].reshape(-1, q)
        out[0, b:b + n] = log_density(model.gmm, x[: n * n_steps]).reshape(n, n_steps).mean(axis=1)
        if energy is not None:  # the probabilistic PCA's residual term (none for a plain PCA)
            out[1, b:b + n] = residual_log_density_of_energy(model.latent, energy(idx, f[0, :, 0])).mean(axis=1)
    return out


def residual_energies(frames: np.ndarray, steps: np.ndarray):
    """``|b|^2`` of the resampled postures' residual coordinates, as a function of their frames.

    The point k of a window starting at ``a`` is ``b = b_j + f_k (b_{j+1} - b_j) + s_k``,
    ``j = a + lo_k`` (:func:`window_log_likelihoods`). When the recording recorded every joint
    (``s = 0``), ``|b|^2 = |b_j|^2 + 2 f_k b_j . d_j + f_k^2 |d_j|^2`` with ``d_j = b_{j+1} - b_j``:
    three numbers per frame, computed once, gathered per point instead of the k coordinates.
    Otherwise the coordinates are gathered and the squared norm taken.

    Parameters
    ----------
    frames : ndarray, shape (N, k)
        Residual coordinates of every frame (:func:`latent_recording`'s last k columns).
    steps : ndarray, shape (T, k)
        What the unrecorded joints add at each step.

    Returns
    -------
    callable or None
        ``energy(idx, f)``: ``|b|^2`` of shape (n, T) for the frames ``idx`` (n, T) and the
        interpolation weights ``f`` (T,) of the T points; None when k = 0 (a plain PCA, no
        residual term).
    """
    if frames.shape[1] == 0:
        return None
    d = np.diff(frames, axis=0)
    if not np.any(steps):
        sq, cross, dsq = (np.einsum("jk,jk->j", u, v) for u, v in ((frames, frames), (frames[:-1], 2.0 * d), (d, d)))
        buffers: list[np.ndarray] = []  # reused from block to block: fresh temporaries are slower

        def energy_of_scalars(idx: np.ndarray, f: np.ndarray) -> np.ndarray:
            if not buffers or buffers[0].shape != idx.shape:
                buffers[:] = [np.empty(idx.shape) for _ in range(3)]
            e, c, q = buffers
            np.take(sq, idx, out=e)
            np.take(cross, idx, out=c)
            np.take(dsq, idx, out=q)
            q *= f
            c += q
            c *= f
            e += c  # |b_j|^2 + f (2 b_j . d_j + f |d_j|^2)
            return e

        return energy_of_scalars

    def energy(idx: np.ndarray, f: np.ndarray) -> np.ndarray:
        b = frames[idx] + f[None, :, None] * d[idx] + steps
        return np.einsum("wtk,wtk->wt", b, b)

    return energy


def window_widths(model: GestureModel, step: float, n_frames: int, scales=SCALES) -> list[int]:
    """Window lengths in frames (``scale x`` the model's mean duration over the frame step), distinct,
    at least 2 and shorter than the recording."""
    widths = sorted({int(round(s * model.mean_duration / step)) for s in scales})
    return [w for w in widths if 2 <= w < n_frames]


def window_starts(n_frames: int, width: int, hop: float = HOP) -> np.ndarray:
    """First frames of the windows of ``width`` frames: one every ``hop`` of the width from 0,
    and the last window ending on the recording's last frame, shape (n,)."""
    last = n_frames - 1 - width
    return np.unique(np.append(np.arange(0, last + 1, max(1, int(round(hop * width)))), last))


def scan(name: str, model: GestureModel, demo: Demonstration, threshold: Thresholds | float,
         scales=SCALES, hop: float = HOP) -> Candidates:
    """Every window of :func:`window_widths` and :func:`window_starts` scored; those the model
    recognises (both parts of L reach ``threshold``'s, :func:`gesturecli.recognition.threshold_for`)
    kept (:class:`Candidates`)."""
    frames, steps = latent_recording(model, demo)
    q = model.latent.n_latent
    energy = residual_energies(frames[:, q:], steps[:, q:])
    step = float(np.median(np.diff(demo.time)))
    kept_start, kept_end, kept_ll, kept_thr, total = [], [], [], [], 0
    for width in window_widths(model, step, demo.n_samples, scales):
        starts = window_starts(demo.n_samples, width, hop)
        parts = window_log_likelihood_parts(model, frames, steps, width, starts, energy)
        ll, thr = parts.sum(axis=0), threshold_for(threshold, parts)
        total += starts.size
        above = ll >= thr  # the recognition rule (recognition.is_recognised), for every window
        kept_start.append(starts[above])
        kept_end.append(starts[above] + width)
        kept_ll.append(ll[above])
        kept_thr.append(thr[above])
    cat = (lambda xs, dt: np.concatenate(xs) if xs else np.zeros(0, dt))  # noqa: E731
    return Candidates(name, model.gesture, cat(kept_start, np.intp), cat(kept_end, np.intp),
                      cat(kept_ll, float), cat(kept_thr, float), total)


def non_maximum_suppression(start: np.ndarray, end: np.ndarray, score: np.ndarray,
                            overlap: float = OVERLAP) -> np.ndarray:
    """Greedy non-maximum suppression of time spans: the indices kept, best score first.

    The span of highest score is kept; every span whose intersection with a kept one exceeds
    ``overlap`` times the shorter of the two is dropped; and so on.

    Parameters
    ----------
    start, end : ndarray, shape (n,)
        Span ends (frames, both included).
    score : ndarray, shape (n,)
    overlap : float

    Returns
    -------
    ndarray of int
    """
    order = np.argsort(-score, kind="stable")
    kept: list[int] = []
    alive = np.ones(score.shape[0], dtype=bool)
    length = end - start
    for i in order:
        if not alive[i]:
            continue
        kept.append(int(i))
        inter = np.minimum(end, end[i]) - np.maximum(start, start[i])
        alive &= ~(inter > overlap * np.minimum(length, length[i]))
    return np.array(kept, dtype=np.intp)


def spot(demo: Demonstration, models: list[tuple[str, GestureModel]],
         min_log_likelihood: float | None = None, scales=SCALES, hop: float = HOP) -> tuple[list[Detection], int]:
    """The gestures of ``models`` found in a long recording, in time order.

    Parameters
    ----------
    demo : Demonstration
        The recording (any length; an uneven clock is resampled, :func:`uniform_clock`).
    models : list of (name, GestureModel)
    min_log_likelihood : float, optional
        One threshold for every model; default each model's own
        (:func:`gesturecli.recognition.recognition_threshold`), as ``classify``.
    scales : sequence of float
        Window durations, in mean durations of each model (:data:`SCALES`).
    hop : float
        Start step as a share of the window (:data:`HOP`).

    Returns
    -------
    detections : list of Detection
        Sorted by start.
    windows : int
        Windows scored, over every model.

    Warns
    -----
    UserWarning
        For a model that aligns demonstrations in time by DTW: the windows are scored without it.

    Raises
    ------
    DataError
        No model has the recording's joints (each model's reason given), or the recording is
        shorter than every model's shortest window.
    """
    demo = uniform_clock(demo)
    found, errors = [], []
    for name, model in models:
        if model.alignment == "dtw":
            warnings.warn(f"{name}: the model aligns a demonstration in time (--align dtw) before classify "
                          "scores it; spotting scores each window without that alignment (the L of "
                          "classify --align none)", stacklevel=2)
        thr = recognition_threshold(model) if min_log_likelihood is None else float(min_log_likelihood)
        try:
            found.append(scan(name, model, demo, thr, scales, hop))
        except DataError as exc:
            errors.append(f"{name}: {exc}")
    if not found:
        raise DataError("no model has the recording's joints: " + "; ".join(errors))
    windows = sum(c.windows for c in found)
    if windows == 0:
        raise DataError(f"{demo.label or 'the recording'} ({demo.duration:.3g} s) is shorter than the "
                        "shortest window of every model (0.6 x its mean duration)")
    return _suppressed(found, demo.time), windows


def _suppressed(found: list[Candidates], time: np.ndarray) -> list[Detection]:
    """The candidates of every model after :func:`non_maximum_suppression`, as detections by start."""
    which = np.concatenate([np.full(c.start.shape[0], i) for i, c in enumerate(found)])
    start = np.concatenate([c.start for c in found])
    end = np.concatenate([c.end for c in found])
    ll = np.concatenate([c.log_likelihood for c in found])
    thr = np.concatenate([c.threshold for c in found])
    keep = non_maximum_suppression(start, end, ll - thr)
    out = [Detection(found[which[i]].name, found[which[i]].gesture, int(start[i]), int(end[i]),
                     float(time[start[i]]), float(time[end[i]]), float(ll[i]), float(thr[i]))
           for i in keep]
    return sorted(out, key=lambda d: d.start)
