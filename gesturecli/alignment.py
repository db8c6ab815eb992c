"""Time alignment of a demonstration to a reference by dynamic time warping (DTW).

Linear resampling to T points (:func:`gesturecli.demonstration.resample`) matches step j of
every demonstration with step j of the others: a demonstration that pauses, or is faster in one
part and slower in another, then meets the model's GMR mean at the wrong phase. DTW (Sakoe and
Chiba, 1978) finds the monotone matching of the demonstration's samples to the reference's steps
of least summed squared distance (:func:`dtw_path`); :func:`aligned_indices` turns it into one
(fractional) sample of the demonstration per reference step, and :func:`align_postures`
resamples the demonstration there. See docs/method.md#time-alignment.

Pure numpy, no I/O.
"""

from __future__ import annotations

import numpy as np

from gesturecli.dtw import SYMMETRIC, accumulated_cost, backtrack
from gesturecli.errors import DataError


def dtw_path(x: np.ndarray, y: np.ndarray, band: float | None = None) -> tuple[np.ndarray, float]:
    """The DTW path of least cost between two sequences, with squared Euclidean local costs.

    ``D[i, j] = c[i, j] + min(D[i-1, j-1], D[i-1, j], D[i, j-1])``, ``c[i, j] = |x_i - y_j|^2``,
    ``D[0, 0] = c[0, 0]``; the path runs from (0, 0) to (n-1, m-1): the recursion of
    :func:`gesturecli.dtw.accumulated_cost` with the :data:`gesturecli.dtw.SYMMETRIC` steps and a
    closed start (each row at once, by a running minimum), its path by :func:`gesturecli.dtw.backtrack`
    (ties to the diagonal, then (i-1, j), then (i, j-1)).

    Parameters
    ----------
    x : ndarray, shape (n, d)
    y : ndarray, shape (m, d)
    band : float, optional
        Sakoe-Chiba band as a share of the longer length: cells with
        ``|i / (n-1) - j / (m-1)| > band`` are not used. None: no band.

    Returns
    -------
    path : ndarray of int, shape (L, 2)
        The matched (i, j) pairs, both increasing (by at most 1 per pair).
    cost : float
        ``D[n-1, m-1]``, the summed local cost along the path.
    """
    x, y = np.atleast_2d(np.asarray(x, dtype=float)), np.atleast_2d(np.asarray(y, dtype=float))
    if len(x) < 1 or len(y) < 1 or x.shape[1] != y.shape[1]:
        raise DataError(f"DTW needs two non-empty sequences of the same dimension, got {x.shape} and {y.shape}")
    c = np.sum(x**2, axis=1)[:, None] + np.sum(y**2, axis=1)[None, :] - 2.0 * x @ y.T
    return dtw_cost_path(np.clip(c, 0.0, None), band)


def dtw_cost_path(cost: np.ndarray, band: float | None = None) -> tuple[np.ndarray, float]:
    """:func:`dtw_path` on a table of local costs ``c[i, j]`` (any finite values), shape (n, m).

    Returns
    -------
    path : ndarray of int, shape (L, 2)
    cost : float
    """
    c = np.asarray(cost, dtype=float)
    n, m = c.shape
    bounds = _band_limits(n, m, band)
    last, choices = accumulated_cost(c.__getitem__, n, m, SYMMETRIC, open_start=False, bounds=bounds)
    if not np.isfinite(last[-1]):
        raise DataError(f"no DTW path inside the band {band} between sequences of {n} and {m} samples")
    return backtrack(choices, SYMMETRIC, (n - 1, m - 1)), float(last[-1])


def _band_limits(n: int, m: int, band: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Per row i, the columns ``lo[i] <= j < hi[i]`` inside the Sakoe-Chiba band (all without one)."""
    if band is None:
        return np.zeros(n, dtype=np.intp), np.full(n, m, dtype=np.intp)
    u = np.arange(n) / max(n - 1, 1) * (m - 1)
    width = float(band) * (m - 1)
    lo = np.clip(np.ceil(u - width - 1e-9), 0, m - 1).astype(np.intp)
    hi = np.clip(np.floor(u + width + 1e-9) + 1, 1, m).astype(np.intp)
    return lo, np.maximum(hi, lo + 1)


def aligned_indices(path: np.ndarray, m: int) -> np.ndarray:
    """For each reference step j, the mean index of the demonstration samples DTW matched to it.

    Parameters
    ----------
    path : ndarray of int, shape (L, 2)
        From :func:`dtw_path` (demonstration first, reference second).
    m : int
        Reference length.

    Returns
    -------
    ndarray, shape (m,)
        Fractional sample indices, non-decreasing (the path is monotone).
    """
    sums = np.bincount(path[:, 1], weights=path[:, 0].astype(float), minlength=m)
    counts = np.bincount(path[:, 1], minlength=m)
    return sums / counts


def align_postures(postures: np.ndarray, reference: np.ndarray, band: float | None) -> np.ndarray:
    """A demonstration's postures resampled at the samples DTW matches to each reference step.

    Parameters
    ----------
    postures : ndarray, shape (n, d)
        The demonstration (joint angles), in time order.
    reference : ndarray, shape (m, d)
        What to align to (the model's reproduction at its T steps).
    band : float or None
        :func:`dtw_path`'s band.

    Returns
    -------
    ndarray, shape (m, d)
        Row j is the demonstration linearly interpolated at :func:`aligned_indices` j.
    """
    x = np.asarray(postures, dtype=float)
    path, _ = dtw_path(x, reference, band)
    at = aligned_indices(path, len(reference))
    lo = np.minimum(np.floor(at).astype(np.intp), len(x) - 1)
    hi = np.minimum(lo + 1, len(x) - 1)
    f = (at - lo)[:, None]
    return x[lo] * (1.0 - f) + x[hi] * f
