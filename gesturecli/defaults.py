"""The one home of gesturecli's default settings, the settings of a batch fit and their ranges.

Light on purpose (no numpy): the command line takes its option defaults from here before it
imports anything heavy. The numerical modules (:mod:`gesturecli.gmm`, :mod:`gesturecli.latent`,
:mod:`gesturecli.model`, :mod:`gesturecli.incremental`) re-export the values they use under the
same names, and :mod:`gesturecli.storage` falls back on them for fields older model files lack.

The settings objects (:class:`FitSettings` here, ``evaluate.ProtocolSettings``,
``ingest.pipeline.IngestOptions``) are the one door of validation: each checks its values
against :data:`SETTING_LIMITS` when it is made (:func:`check_setting`) and raises a
:class:`~gesturecli.errors.SettingError` naming the setting; the numerical code trusts them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, fields
from numbers import Integral, Real
from typing import Any

from gesturecli.errors import SettingError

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
#: Whether an update may add components where BIC says the new demonstration needs them
#: (``update --grow/--no-grow``, docs/method.md#growing-components).
DEFAULT_GROW = True
#: Recognition: variation of the repetitions a one-demonstration model predicts, standard
#: deviations of timing (share of the duration), amplitude (relative) and offset (share of the
#: motion's extent); see ``model.RepetitionSpread`` and ``model.recognition_threshold``.
DEFAULT_RECOGNITION_SPREAD = (0.15, 0.4, 0.3)
#: Recognition: offset off the latent space of the repetitions a one-demonstration model with a
#: probabilistic PCA predicts, in residual standard deviations (``recognition.RepetitionSpread``).
DEFAULT_RECOGNITION_RESIDUAL_SPREAD = 5.0
#: Recognition: share of the model's predicted repetitions the threshold may refuse.
DEFAULT_RECOGNITION_QUANTILE = 0.05
#: Recognition: number of predicted repetitions drawn to calibrate the threshold.
DEFAULT_RECOGNITION_SAMPLES = 200
#: Time alignment of a new demonstration to the model (docs/method.md#time-alignment): ``"dtw"``
#: (dynamic time warping to the model's reproduction) or ``"none"`` (linear resampling only; the
#: default: DTW did not improve recognition on LASA or the styled sample data, evaluation.md).
ALIGNMENTS = ("dtw", "none")
DEFAULT_ALIGNMENT = "none"
#: Alignment of models written before it was stored: linear resampling only.
LEGACY_ALIGNMENT = "none"
#: Sakoe-Chiba band of the time alignment, as a share of the duration.
DEFAULT_ALIGNMENT_BAND = 0.25
#: Whether the latent space is a probabilistic PCA whose residual variance enters L
#: (docs/method.md#22-latent-space-pca); models written before hold none.
DEFAULT_RESIDUAL = True
#: The calibration the default recognition threshold depends on; a model file keeps its threshold
#: with this tag, and a file whose tag differs has its threshold computed again. The grid the
#: repetitions are interpolated on (``recognition.CALIBRATION_GRID``) is not part of it: it moves
#: the thresholds by at most 4e-4 nat on the sample gestures (docs/method.md#recognition).
RECOGNITION_CALIBRATION = (f"spread={','.join(map(str, DEFAULT_RECOGNITION_SPREAD))};"
                           f"quantile={DEFAULT_RECOGNITION_QUANTILE};samples={DEFAULT_RECOGNITION_SAMPLES};"
                           f"residual={DEFAULT_RECOGNITION_RESIDUAL_SPREAD};rule=both-parts")


#: The one progress callback signature of the library's long functions (the protocol, ingest,
#: render, sample-data): ``progress(done, total, what)``, ``done`` of ``total`` steps done so far,
#: the last one described by ``what`` ("" when there is nothing to say).
ProgressCallback = Callable[[int, int, str], None]

#: The range of each numeric setting, inclusive, checked by the settings objects: what the
#: commands can do in a few minutes on a laptop (docs/cli.md#limits). An integer lower bound
#: makes the setting an integer. ``None`` as a value means "not given" where the field allows it.
SETTING_LIMITS: dict[str, tuple[float, float]] = {
    "steps": (2, 10_000),
    "variance": (1e-9, 1.0),
    "n_latent": (1, 1_000),
    "n_components": (1, 100),
    "kmax": (1, 100),
    "seed": (0, 2**64 - 1),
    "reg_covar": (0.0, 1e6),
    "tol": (0.0, 1.0),
    "max_iter": (1, 100_000),
    "reg_fraction": (0.0, 1e6),
    "n_init": (1, 10_000),
    "n_samples": (1, 1_000),
}


def check_setting(name: str, value: Any, limits: tuple[float, float] | None = None) -> Any:
    """``value`` of the setting ``name``, checked and normalised (an ``int`` or a ``float``).

    Parameters
    ----------
    name : str
        The setting's name, as its settings object calls it.
    value : int, float or sequence of them
        A sequence (``reg_covar`` per dimension) is checked value by value and returned as given.
    limits : (low, high), optional
        Default ``SETTING_LIMITS[name]``.

    Raises
    ------
    SettingError
        Not a number (an integer where the low limit is one), not finite, or outside the limits.
    """
    lo, hi = limits if limits is not None else SETTING_LIMITS[name]
    if not isinstance(value, (str, bytes)) and hasattr(value, "__iter__"):
        for v in value:
            check_setting(name, v, (lo, hi))
        return value
    whole = isinstance(lo, int)
    if isinstance(value, bool) or not isinstance(value, Integral if whole else Real):
        raise SettingError(name, value, "must be an integer" if whole else "must be a number")
    if not whole and not math.isfinite(value):
        raise SettingError(name, value, "must be a finite number")
    if not lo <= value <= hi:
        raise SettingError(name, value, f"must be between {lo:g} and {hi:g}" if not whole
                           else f"must be between {lo} and {hi}")
    return int(value) if whole else float(value)


def check_settings(settings: Any, names: tuple[str, ...]) -> None:
    """:func:`check_setting` on the fields ``names`` of a frozen settings dataclass, each one
    normalised in place (fields whose value is None are optional and left out)."""
    for name in names:
        value = getattr(settings, name)
        if value is not None:
            object.__setattr__(settings, name, check_setting(name, value))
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
    alignment : {"dtw", "none"}
        Time alignment of demonstrations 2.. to the first (fit) and of new ones to the model.
    residual : bool
        Keep the PCA's residual variance, so that L counts postures off the latent space.

    Raises
    ------
    SettingError
        When a value is outside :data:`SETTING_LIMITS` (checked once, here).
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
    alignment: str = DEFAULT_ALIGNMENT
    residual: bool = DEFAULT_RESIDUAL

    def __post_init__(self) -> None:
        check_settings(self, tuple(f.name for f in fields(FitSettings) if f.name in SETTING_LIMITS))
        if self.alignment not in ALIGNMENTS:
            raise SettingError("alignment", self.alignment, f"must be one of {', '.join(ALIGNMENTS)}")
