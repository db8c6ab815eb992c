"""The one home of gesturecli's default settings, and the settings of a batch fit.

Light on purpose (no numpy): the command line takes its option defaults from here before it
imports anything heavy. The numerical modules (:mod:`gesturecli.gmm`, :mod:`gesturecli.latent`,
:mod:`gesturecli.model`, :mod:`gesturecli.incremental`) re-export the values they use under the
same names, and :mod:`gesturecli.storage` falls back on them for fields older model files lack.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

#: T, points every demonstration is resampled to (paper 3.1).
DEFAULT_STEPS = 100
#: The paper's PCA variance threshold: keep the components covering 98% of the spread (2.2).
DEFAULT_VARIANCE = 0.98
#: Largest K tried first by BIC (paper: 1..10).
DEFAULT_KMAX = 10
#: Share of the training data's variance, per dimension, added to every covariance diagonal
#: (chosen by measurement on the sample gestures, docs/evaluation.md#regulariser).
DEFAULT_REG_FRACTION = 3e-3
#: Absolute regulariser of models written before the scale-aware one (data units squared).
DEFAULT_REG_COVAR = 1e-6
#: k-means starts of a fit (the best by log-likelihood is kept).
DEFAULT_N_INIT = 10
#: k-means starts recorded for models written before ``n_init`` was stored (they had one).
LEGACY_N_INIT = 1
#: EM convergence tolerance on the relative change of the average log-likelihood.
DEFAULT_TOL = 1e-6
#: Maximum number of EM iterations.
DEFAULT_MAX_ITER = 500
#: Seed of the k-means starts and of the generative sampling.
DEFAULT_SEED = 0
#: n, trajectories of the generative method's training set (paper 2.5.2: n = 5).
DEFAULT_SAMPLES = 5
#: Recognition: variation of the repetitions a one-demonstration model predicts, standard
#: deviations of timing (share of the duration), amplitude (relative) and offset (share of the
#: motion's extent); see ``model.RepetitionSpread`` and ``model.recognition_threshold``.
DEFAULT_RECOGNITION_SPREAD = (0.15, 0.4, 0.3)
#: Recognition: share of the model's predicted repetitions the threshold may refuse.
DEFAULT_RECOGNITION_QUANTILE = 0.05
#: Recognition: number of predicted repetitions drawn to calibrate the threshold.
DEFAULT_RECOGNITION_SAMPLES = 200
#: Largest change of every joint (degrees) below which a recording never moves: ingest refuses such
#: a joint log (``--allow-constant``), fit warns that it would learn encoder noise.
CONSTANT_SPREAD_DEG = 0.01


@dataclass(frozen=True)
class FitSettings:
    """Settings of a batch fit (paper 2.2, 2.3): ``model.fit_model`` and ``fit_model_in_latent``.

    Attributes
    ----------
    steps : int
        T, points each demonstration is resampled to.
    variance : float
        PCA variance threshold (0.98 in the paper).
    n_latent : int, optional
        Fixed latent dimension instead of the threshold.
    n_components : int, optional
        Fixed K instead of BIC over 1..kmax.
    kmax : int
        Largest K tried first by BIC (widened when the best K is the largest).
    seed : int
        Seed of the k-means initialisations.
    reg_covar : float or array of shape (D,), optional
        Absolute regulariser of the covariance diagonals; None (the default): ``reg_fraction``
        times the variance of the training datapoints in each dimension.
    tol, max_iter : float, int
        EM convergence tolerance and iteration limit.
    reg_fraction : float
        Share of the variance used when ``reg_covar`` is None.
    n_init : int
        k-means starts per K; the best by log-likelihood is kept.
    """

    steps: int = DEFAULT_STEPS
    variance: float = DEFAULT_VARIANCE
    n_latent: int | None = None
    n_components: int | None = None
    kmax: int = DEFAULT_KMAX
    seed: int = DEFAULT_SEED
    reg_covar: Any = None
    tol: float = DEFAULT_TOL
    max_iter: int = DEFAULT_MAX_ITER
    reg_fraction: float = DEFAULT_REG_FRACTION
    n_init: int = DEFAULT_N_INIT
