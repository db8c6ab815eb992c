"""The recognition calibration as it was before it evaluated GMR on a grid: the reference it must match.

:func:`straightforward_repetition_log_likelihoods` is
:func:`gesturecli.recognition.predicted_repetition_log_likelihoods` as written until session 13: GMR
(exact covariance) at each of the 200 x T warped times and ``np.linalg.eigh`` of each covariance.
Used by tests/test_recognition_calibration.py and benchmarks/bench_recognition.py (importing it does
not import pytest, so a benchmark's fresh process pays only what the calibration imports).
"""

from __future__ import annotations

import numpy as np

from gesturecli.gmm import log_density
from gesturecli.gmr import gmr
from gesturecli.model import model_time
from gesturecli.recognition import timing_warps


def straightforward_repetition_log_likelihoods(model, n_trajectories, spread, seed=0):
    """predicted_repetition_log_likelihoods before the grid: GMR at each warped time, np.linalg.eigh roots."""
    rng = np.random.default_rng(seed)
    steps = model.steps
    t = model_time(steps)
    tau = timing_warps(steps, n_trajectories, spread.timing, rng)
    reg = gmr(model.gmm, tau.ravel(), covariance="exact")
    w, v = np.linalg.eigh(reg.covariance)
    root = v * np.sqrt(np.clip(w, 0.0, None))[:, None, :]
    noise = np.einsum("tqr,tr->tq", root, rng.standard_normal(reg.mean.shape))
    mean = reg.mean.reshape(n_trajectories, steps, -1)
    reference = gmr(model.gmm, t, covariance="exact").mean
    centre, extent = reference.mean(axis=0), reference.std(axis=0)
    b = rng.normal(0.0, spread.amplitude, size=(n_trajectories, 1, 1))
    c = rng.normal(0.0, spread.offset, size=(n_trajectories, 1, mean.shape[2])) * extent
    postures = mean + b * (mean - centre) + c + noise.reshape(mean.shape)
    x = np.column_stack([np.tile(t, n_trajectories), postures.reshape(n_trajectories * steps, -1)])
    return log_density(model.gmm, x).reshape(n_trajectories, steps).mean(axis=1)
