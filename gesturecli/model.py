"""A gesture model: latent space plus GMM, fitted and reproduced (paper 2.1 to 2.4).

:func:`fit_model` runs the paper's batch pipeline: resample every
demonstration to T points, PCA of the postures, GMM of (time, latent
posture) with K chosen by BIC. :func:`reproduce` runs GMR and projects the
result back to joint angles (eq. 6). :func:`demonstration_log_likelihood` is
the recognition score of eq. (3).

The model's time variable is the step index ``1..T`` (as in the paper): every
demonstration is resampled to T points, so step j of one demonstration is
matched with step j of another whatever their durations. The mean duration
of the training demonstrations is kept to give the reproduction in seconds.

Pure computation: :mod:`gesturecli.storage` reads and writes models.
"""

from __future__ import annotations

import datetime as _dt
import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from gesturecli import __version__
from gesturecli.alignment import align_postures
from gesturecli.defaults import (  # noqa: F401 - DEFAULT_KMAX, DEFAULT_STEPS re-exported
    ALIGNMENTS,
    CONSTANT_SPREAD_DEG,
    DEFAULT_ALIGNMENT_BAND,
    DEFAULT_KMAX,
    DEFAULT_MAX_ITER,
    DEFAULT_REG_COVAR,
    DEFAULT_STEPS,
    DEFAULT_TOL,
    LEGACY_ALIGNMENT,
    LEGACY_N_INIT,
    FitSettings,
)
from gesturecli.demonstration import (
    Demonstration,
    check_same_joints,
    common_recorded_joints,
    joint_list,
    recorded_joints,
    resample,
    select_joints,
    warn_if_repeated,
)
from gesturecli.errors import DataError, SettingError
from gesturecli.gmm import (
    GMM,
    average_log_likelihood,
    fit_gmm,
    reg_diagonal,
    scale_aware_reg_covar,
    select_by_bic,
)
from gesturecli.gmr import gmr, gmr_mean_derivative
from gesturecli.latent import LatentSpace, fit_latent_space, residual_log_density


@dataclass(frozen=True)
class HistoryEntry:
    """One fit or update in a model's training history.

    Attributes
    ----------
    timestamp : str
        ISO 8601 UTC time of the operation.
    method : str
        ``"batch"``, ``"direct"`` or ``"generative"``.
    source : str
        Demonstration file(s) used, ``;``-separated.
    sha256 : str
        SHA-256 of those files, ``;``-separated, empty when unknown.
    n_points_added : int
        Datapoints the operation added.
    n_points : int
        Total datapoints N after it.
    n_demonstrations : int
        Total demonstrations after it.
    log_likelihood : float
        Average log-likelihood (eq. 3) of the added data under the new model.
    version : str
        gesturecli version that did it.
    log_likelihood_before : float or None
        For an update, L (eq. 3) of the new demonstration under the model before it: what the
        recognition check accepted (None for a batch fit and in files written before it was recorded).
    alignment : str
        The time alignment the operation used (``"dtw"``, ``"none"``; empty in files before it was recorded).
    n_components, growth : int, str
        K after it; for an update, ``"bic"`` or ``"off"``: whether it could grow components (0, "" in older files).
    """

    timestamp: str
    method: str
    source: str
    sha256: str
    n_points_added: int
    n_points: int
    n_demonstrations: int
    log_likelihood: float
    version: str = __version__
    log_likelihood_before: float | None = None
    alignment: str = ""
    n_components: int = 0
    growth: str = ""


@dataclass(frozen=True)
class BICTable:
    """The BIC model selection: candidates, scores and the chosen K."""

    ks: tuple[int, ...]
    bics: tuple[float, ...]
    log_likelihoods: tuple[float, ...]
    chosen: int
    skipped: dict = field(default_factory=dict)

    @property
    def at_edge(self) -> bool:
        """Whether the lowest BIC is at the largest K fitted (the curve may still fall)."""
        return len(self.ks) > 1 and self.chosen == max(self.ks)


@dataclass(frozen=True, eq=False)  # arrays: == has no truth value, hashing is by identity
class GestureModel:
    """A learned gesture: everything needed to reproduce, recognise and update it.

    It holds no demonstration: only the latent space, the GMM with its
    cumulated posteriors E_k and the counts the incremental updates need.

    Attributes
    ----------
    joint_names : tuple of str, length n_joints
    latent : LatentSpace
    gmm : GMM
        Over D = 1 + n_latent dimensions, time first.
    steps : int
        T, the number of time steps of every demonstration.
    mean_duration : float
        Mean duration in seconds of the demonstrations learned so far.
    n_points : int
        N, datapoints learned so far (T per demonstration).
    n_demonstrations : int
    alpha : float
        Learning rate of the last generative update (1 / n_demonstrations
        after a batch fit); the next recursive update uses
        ``alpha / (alpha + 1)``.
    gesture : str
    bic : BICTable or None
        None when K was fixed.
    reference_log_likelihoods : tuple of float
        Average log-likelihood (eq. 3) of each learned demonstration under the
        model when it was learned; the recognition threshold derives from it.
    history : tuple of HistoryEntry
    reg_covar : ndarray, shape (D,)
        Regulariser added to the covariance diagonals, one value per
        dimension (time first), fixed when the model was first fitted and
        reused by every update.
    reg_fraction : float
        The share of model 1's training-data variance ``reg_covar`` was
        computed from (:func:`gesturecli.gmm.scale_aware_reg_covar`); NaN
        when an absolute value was given (and in files written before).
    tol : float
        EM tolerance, reused by updates.
    seed : int
    n_init : int
        k-means starts of the fit.
    alignment : {"dtw", "none"}
        Time alignment of a new demonstration to the model before it is scored or learned
        (:func:`prepare_demonstration`); ``"none"`` in files written before it was stored.
    threshold : tuple of float or None
        The default recognition thresholds (GMM part, residual part) calibrated on this model
        (:func:`gesturecli.recognition.recognition_threshold`, with
        :data:`gesturecli.defaults.RECOGNITION_CALIBRATION`), or None when it
        was not calibrated yet (it is then computed when asked for). Set by
        :func:`gesturecli.recognition.calibrated`; a model made from another
        (``dataclasses.replace`` with new parameters) must not keep it.
    """

    joint_names: tuple[str, ...]
    latent: LatentSpace
    gmm: GMM
    steps: int
    mean_duration: float
    n_points: int
    n_demonstrations: int
    alpha: float = 1.0
    gesture: str = ""
    bic: BICTable | None = None
    reference_log_likelihoods: tuple[float, ...] = ()
    history: tuple[HistoryEntry, ...] = ()
    reg_covar: float | np.ndarray = DEFAULT_REG_COVAR
    tol: float = DEFAULT_TOL
    max_iter: int = DEFAULT_MAX_ITER
    seed: int = 0
    reg_fraction: float = float("nan")
    n_init: int = LEGACY_N_INIT
    alignment: str = LEGACY_ALIGNMENT
    threshold: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "reg_covar", reg_diagonal(self.reg_covar, self.gmm.n_dims))
        check_alignment(self.alignment)

    @property
    def n_components(self) -> int:
        """Number of Gaussian components K."""
        return self.gmm.n_components

    @property
    def n_latent(self) -> int:
        """Latent dimension D - 1."""
        return self.latent.n_latent

    @property
    def time_steps(self) -> np.ndarray:
        """The model's time variable at its T steps: ``1, 2, ..., T``."""
        return model_time(self.steps)


def check_alignment(alignment: str) -> str:
    """``alignment`` if it is one of :data:`gesturecli.defaults.ALIGNMENTS`, else a DataError naming ``--align``."""
    if alignment not in ALIGNMENTS:
        raise DataError(f"the time alignment (--align) must be one of {', '.join(ALIGNMENTS)}, got {alignment!r}")
    return alignment


def model_time(steps: int) -> np.ndarray:
    """Time variable xi_t of the model at T steps: the step index 1..T."""
    return np.arange(1, steps + 1, dtype=float)


def now_iso() -> str:
    """Current UTC time, ISO 8601 to the second."""
    return _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat()


def _complete_postures(demo: Demonstration) -> np.ndarray:
    """Joint angles of a resampled demonstration that a batch fit can use."""
    if demo.is_partial:
        missing = [n for n, r in zip(demo.joint_names, demo.recorded) if not r]
        if not np.all(np.isfinite(demo.angles)):
            raise DataError(
                f"{demo.label or 'a demonstration'} did not record joints {joint_list(missing)}; "
                "a batch fit needs every joint it learns: leave them out of --joints (by default "
                "fit learns the joints every demonstration recorded), or fit without this "
                "demonstration and `gesturecli update` with it (the model fills its missing joints)"
            )
    return demo.angles


def model_joints(demos: list[Demonstration], joints=None) -> tuple[str, ...]:
    """The joint set a batch fit learns: ``joints``, or those every demonstration recorded.

    Parameters
    ----------
    demos : list of Demonstration
    joints : sequence of str, optional
        Joints chosen by the user (``fit --joints``); every demonstration must have recorded
        them.

    Returns
    -------
    tuple of str
        In the order of ``joints``, else of the first demonstration. Without ``joints``,
        joints some but not all demonstrations recorded are left out with a warning.

    Raises
    ------
    DataError
        No joint in common, an empty or repeated ``joints``, or a joint of ``joints`` that a
        demonstration did not record; the message lists the joints and the option that fixes it.
    """
    if not demos:
        raise DataError("no demonstration given")
    if joints is None:
        names = common_recorded_joints(demos)
        left = list(dict.fromkeys(n for d in demos for n in recorded_joints(d) if n not in names))
        if left:
            warnings.warn(
                f"fitting the {len(names)} joints every demonstration recorded; left out "
                f"{joint_list(left)} (recorded by only some of them; --joints chooses the set)",
                stacklevel=2,
            )
        return names
    names = tuple(str(n).strip() for n in joints)
    if not names or "" in names:
        raise SettingError("joints", ",".join(names), "must name at least one joint, e.g. a,b,c")
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise SettingError("joints", ",".join(names), f"names {joint_list(dup)} more than once")
    for i, d in enumerate(demos):
        have = set(recorded_joints(d))
        missing = [n for n in names if n not in have]
        if missing:
            raise DataError(
                f"{d.label or f'demonstration {i + 1}'} did not record "
                f"{joint_list(missing)} (it recorded {joint_list(recorded_joints(d))}); leave "
                "them out of --joints, or rename the demonstration's joints when ingesting "
                "(gesturecli ingest --rename OLD=NEW)"
            )
    return names


def unrecorded_joints(model: GestureModel, demo: Demonstration) -> tuple[str, ...]:
    """The model's joints that a demonstration did not record (the model fills them)."""
    have = set(recorded_joints(demo))
    return tuple(n for n in model.joint_names if n not in have)


def to_latent_data(latent: LatentSpace, demo: Demonstration, steps: int) -> np.ndarray:
    """Datapoints xi_j = (xi_t, A (theta_s - m)) of one resampled demonstration.

    Parameters
    ----------
    latent : LatentSpace
    demo : Demonstration
        Already resampled to ``steps`` points, every joint finite.
    steps : int

    Returns
    -------
    ndarray, shape (steps, 1 + n_latent)
    """
    return np.column_stack([model_time(steps), latent.project(demo.angles)])


def fit_settings(settings: FitSettings | None = None, **overrides) -> FitSettings:
    """``settings`` (default :class:`gesturecli.defaults.FitSettings`) with ``overrides`` replaced.

    Raises
    ------
    TypeError
        For a keyword that is no setting.
    """
    return replace(settings if settings is not None else FitSettings(), **overrides)


def fit_model(
    demos: list[Demonstration],
    settings: FitSettings | None = None,
    *,
    gesture: str | None = None,
    joints=None,
    **overrides,
) -> GestureModel:
    """Batch training of a gesture model (paper 2.2 and 2.3).

    Parameters
    ----------
    demos : list of Demonstration
        One or more demonstrations; the model learns the joints they all recorded (see
        :func:`model_joints`), whatever their source's joint names.
    settings : FitSettings, optional
        T, the PCA variance threshold or latent dimension, K or BIC's kmax, the regulariser, EM
        and k-means settings (:class:`gesturecli.defaults.FitSettings`; default its defaults).
    gesture : str, optional
        Label; default the first demonstration's.
    joints : sequence of str, optional
        The joints to learn (``fit --joints``), default those every demonstration recorded.
    **overrides
        Fields of :class:`~gesturecli.defaults.FitSettings` replaced in ``settings``
        (``fit_model(demos, seed=1, n_components=3)``).

    Returns
    -------
    GestureModel
    """
    s = fit_settings(settings, **overrides)
    chosen = model_joints(demos, joints)
    demos = [select_joints(d, chosen) for d in demos]
    names = check_same_joints(demos)
    resampled = aligned_to_first(warn_if_repeated([resample(d, s.steps) for d in demos]), check_alignment(s.alignment))
    postures = np.vstack([_complete_postures(d) for d in resampled])
    warn_if_still(postures, names)
    latent = fit_latent_space(postures, variance=s.variance, n_latent=s.n_latent, residual=s.residual)
    return _fit_gmm_in_latent(demos, resampled, names, latent, s, gesture)


def aligned_to_first(resampled: list[Demonstration], alignment: str) -> list[Demonstration]:
    """A batch fit's demonstrations, each after the first aligned in time to it (``alignment="dtw"``).

    :func:`gesturecli.alignment.align_postures` of each resampled demonstration to the first, on
    the joints both recorded (a partial demonstration is checked, and refused, afterwards).
    """
    if alignment == "none" or len(resampled) < 2:
        return resampled
    first = resampled[0]
    out = [first]
    for d in resampled[1:]:
        both = d.recorded & first.recorded
        warped = align_postures(d.angles[:, both], first.angles[:, both], DEFAULT_ALIGNMENT_BAND)
        angles = d.angles.copy()
        angles[:, both] = warped
        out.append(d.with_angles(angles))
    return out


def warn_if_still(postures: np.ndarray, names) -> bool:
    """Warn when no joint of the training postures changes by :data:`~gesturecli.defaults.CONSTANT_SPREAD_DEG`.

    Parameters
    ----------
    postures : ndarray, shape (N, n_joints)
        Radians.
    names : sequence of str

    Returns
    -------
    bool
        Whether it warned: the latent space and the GMM would be fitted to encoder noise.
    """
    spread = np.degrees(np.ptp(postures, axis=0)) if postures.size else np.zeros(0)
    if spread.size == 0 or spread.max() >= CONSTANT_SPREAD_DEG or spread.max() == 0.0:
        return False
    k = int(np.argmax(spread))
    warnings.warn(f"no joint of the demonstrations moves: the largest change is {spread[k]:.2g} deg ({names[k]}), "
                  f"under {CONSTANT_SPREAD_DEG:g} deg; the latent space and the mixture are fitted to noise, not "
                  "motion (record a movement, or check that the right joints were read)", stacklevel=3)
    return True


def fit_model_in_latent(
    demos: list[Demonstration],
    latent: LatentSpace,
    n_components: int | None,
    settings: FitSettings | None = None,
    *,
    gesture: str | None = None,
    **overrides,
) -> GestureModel:
    """Batch GMM training (paper 2.3) in a given latent space, with K given or by BIC.

    :func:`fit_model` without its PCA step: the demonstrations are
    resampled to T points and projected with ``latent`` as it is. The
    evaluation protocol (paper 3.3) uses it to retrain a batch model on the
    first k demonstrations in the latent space and with the K of model 1, so
    that the log-likelihoods of every model are comparable, and with model
    1's regulariser (``reg_covar=model1.reg_covar``) so that every method
    shares it.

    Parameters
    ----------
    demos : list of Demonstration
        With ``latent``'s joints (``latent.n_joints`` columns), every joint
        recorded.
    latent : LatentSpace
    n_components : int or None
        K; None chooses it by BIC over 1..kmax.
    settings, gesture, **overrides
        As in :func:`fit_model` (``variance`` and ``n_latent`` are not used).

    Returns
    -------
    GestureModel
        Its ``latent`` is ``latent``.
    """
    s = fit_settings(settings, **overrides, n_components=n_components)
    names = check_same_joints(demos)
    if len(names) != latent.n_joints:
        raise DataError(
            f"the demonstrations have {len(names)} joints, the latent space {latent.n_joints}"
        )
    resampled = [resample(d, s.steps) for d in demos]
    for d in resampled:
        _complete_postures(d)
    return _fit_gmm_in_latent(demos, resampled, names, latent, s, gesture)


def _regulariser(data: np.ndarray, s: FitSettings) -> tuple[np.ndarray, float]:
    """The covariance regulariser, shape (D,), and the share of variance it is (NaN: absolute)."""
    if s.reg_covar is None:
        return scale_aware_reg_covar(data, s.reg_fraction), float(s.reg_fraction)
    return reg_diagonal(s.reg_covar, data.shape[1]), float("nan")


def _fit_gmm(data: np.ndarray, reg: np.ndarray, s: FitSettings):
    """EM fit of K given, or chosen by BIC: the fit result and the BIC table (None for K given)."""
    if s.n_components is None:
        selection = select_by_bic(data, s.kmax, seed=s.seed, reg_covar=reg, tol=s.tol,
                                  max_iter=s.max_iter, n_init=s.n_init)
        table = BICTable(tuple(selection.ks), tuple(selection.bics),
                         tuple(selection.log_likelihoods), selection.chosen,
                         dict(selection.skipped))
        return selection.result, table
    return fit_gmm(data, s.n_components, seed=s.seed, reg_covar=reg, tol=s.tol,
                   max_iter=s.max_iter, n_init=s.n_init), None


def _fit_gmm_in_latent(
    demos: list[Demonstration],
    resampled: list[Demonstration],
    names: tuple[str, ...],
    latent: LatentSpace,
    s: FitSettings,
    gesture: str | None,
) -> GestureModel:
    """The GMM part of a batch fit, shared by :func:`fit_model` and :func:`fit_model_in_latent`."""
    data = np.vstack([to_latent_data(latent, d, s.steps) for d in resampled])
    reg, fraction = _regulariser(data, s)
    result, table = _fit_gmm(data, reg, s)
    gmm = result.gmm
    refs = tuple(
        posture_log_likelihood(gmm, latent, to_latent_data(latent, d, s.steps), d.angles) for d in resampled
    )
    n_points = data.shape[0]
    entry = HistoryEntry(
        timestamp=now_iso(),
        method="batch",
        source=";".join(d.source for d in demos),
        sha256=";".join(str(d.metadata.get("file_sha256", "")) for d in demos),
        n_points_added=n_points,
        n_points=n_points,
        n_demonstrations=len(demos),
        log_likelihood=posture_log_likelihood(gmm, latent, data, np.vstack([d.angles for d in resampled])),
        alignment=s.alignment, n_components=gmm.n_components,
    )
    return GestureModel(
        joint_names=names,
        latent=latent,
        gmm=gmm,
        steps=s.steps,
        mean_duration=float(np.mean([d.duration for d in demos])),
        n_points=n_points,
        n_demonstrations=len(demos),
        alpha=1.0 / len(demos),
        gesture=gesture if gesture is not None else demos[0].gesture,
        bic=table,
        reference_log_likelihoods=refs,
        history=(entry,),
        reg_covar=reg,
        tol=s.tol,
        max_iter=s.max_iter,
        seed=s.seed,
        reg_fraction=fraction,
        n_init=s.n_init,
        alignment=check_alignment(s.alignment),
    )


@dataclass(frozen=True, eq=False)  # arrays: == has no truth value, hashing is by identity
class Trajectory:
    """A reproduced gesture in latent and joint space.

    Attributes
    ----------
    time : ndarray, shape (T,)
        Seconds from the start (step index scaled by the mean duration).
    steps : ndarray, shape (T,)
        The model's time variable at each point.
    angles : ndarray, shape (T, n_joints)
        Expected joint angles, radians.
    angle_covariances : ndarray, shape (T, n_joints, n_joints)
        Their covariance, ``A^T hat Sigma_ss A`` (eq. 6).
    latent_mean : ndarray, shape (T, n_latent)
    latent_covariances : ndarray, shape (T, n_latent, n_latent)
    joint_names : tuple of str
    covariance_kind : str
        ``"paper"`` or ``"exact"``.
    velocities, accelerations : ndarray, shape (T, n_joints), optional
        rad/s and rad/s^2 at ``time`` (:mod:`gesturecli.robot.ready` fills them).
    """

    time: np.ndarray
    steps: np.ndarray
    angles: np.ndarray
    angle_covariances: np.ndarray
    latent_mean: np.ndarray
    latent_covariances: np.ndarray
    joint_names: tuple[str, ...]
    covariance_kind: str = "paper"
    velocities: np.ndarray | None = None
    accelerations: np.ndarray | None = None

    @property
    def angle_std(self) -> np.ndarray:
        """Standard deviation of each joint angle, shape (T, n_joints)."""
        return np.sqrt(np.clip(np.einsum("tii->ti", self.angle_covariances), 0.0, None))

    @property
    def rates(self) -> list[tuple[str, str, np.ndarray]]:
        """``(name, units, array)`` of the velocities and accelerations it has (for the file writers)."""
        pairs = (("velocities", "rad/s", self.velocities), ("accelerations", "rad/s^2", self.accelerations))
        return [(k, u, a) for k, u, a in pairs if a is not None]

    def columns(self) -> tuple[list[str], np.ndarray]:
        """Names and values of a trajectory table's columns after ``time``, shape (T, n_columns).

        The angles, ``<joint>_std``, then ``<joint>_vel`` and ``<joint>_acc`` when it has them.
        """
        parts = [("", self.angles), ("_std", self.angle_std), ("_vel", self.velocities),
                 ("_acc", self.accelerations)]
        parts = [(k, a) for k, a in parts if a is not None]
        return [f"{n}{k}" for k, _ in parts for n in self.joint_names], np.hstack([a for _, a in parts])


def reproduce(model: GestureModel, steps: int | None = None, covariance: str = "paper") -> Trajectory:
    """Reproduce the gesture by GMR (eq. 4, 5) and project it to joint space (eq. 6).

    Parameters
    ----------
    model : GestureModel
    steps : int, optional
        Number of output points, default the model's T. Other values sample
        the same time span more or less densely.
    covariance : {"paper", "exact"}
        See :func:`gesturecli.gmr.gmr`.

    Returns
    -------
    Trajectory
    """
    n = model.steps if steps is None else int(steps)
    if n < 2:
        raise SettingError("steps", n, "must be at least 2")
    t = np.linspace(1.0, float(model.steps), n)
    reg = gmr(model.gmm, t, covariance=covariance)
    angles = model.latent.back_project(reg.mean)
    angle_cov = model.latent.back_project_covariance(reg.covariance)
    _refuse_non_finite_reproduction(model, angles, angle_cov)
    seconds = (t - 1.0) / max(model.steps - 1, 1) * model.mean_duration
    return Trajectory(
        time=seconds,
        steps=t,
        angles=angles,
        angle_covariances=angle_cov,
        latent_mean=reg.mean,
        latent_covariances=reg.covariance,
        joint_names=model.joint_names,
        covariance_kind=covariance,
    )


def _refuse_non_finite_reproduction(model: GestureModel, angles: np.ndarray, angle_cov: np.ndarray) -> None:
    """Refuse a reproduction (eq. 4-6) holding NaN or infinity: no such trajectory is ever written.

    A valid model gives finite values; a model file whose values are finite but huge (means of
    1e300) overflows in the Gaussians of eq. 4. The message names the model's largest values.

    Raises
    ------
    DataError
    """
    if np.all(np.isfinite(angles)) and np.all(np.isfinite(angle_cov)):
        return
    g = model.gmm
    raise DataError(
        f"the model's values are too large to reproduce it (GMR, eq. 4-5, overflows to NaN or infinity): "
        f"largest |GMM mean| {float(np.max(np.abs(g.means))):.3g}, largest |covariance| "
        f"{float(np.max(np.abs(g.covariances))):.3g}, largest |latent mean| "
        f"{float(np.max(np.abs(model.latent.mean))):.3g}; no trajectory written")


def joint_velocities(model: GestureModel, steps: np.ndarray) -> np.ndarray:
    """Joint velocities of the reproduction: the time derivative of the GMR mean (eq. 4-6).

    ``d theta / dt = (d hat xi_s / d xi_t) A / (seconds per step)``: the closed-form derivative
    of the GMR mean in the latent space (:func:`gesturecli.gmr.gmr_mean_derivative`), mapped to
    joint space by eq. (6) (linear) and from steps to seconds with the mean duration
    (``(T - 1)`` steps span it).

    Parameters
    ----------
    model : GestureModel
    steps : ndarray, shape (n,)
        The model's time variable at the points (``Trajectory.steps``).

    Returns
    -------
    ndarray, shape (n, n_joints)
        rad/s.
    """
    if not model.mean_duration > 0:
        raise DataError(f"the model's mean duration is {model.mean_duration} s: no velocity in seconds")
    per_step = gmr_mean_derivative(model.gmm, np.asarray(steps, dtype=float))[:, :, 0] @ model.latent.projection
    return per_step * (max(model.steps - 1, 1) / model.mean_duration)


def complete_demonstration(model: GestureModel, demo: Demonstration) -> Demonstration:
    """Resample a demonstration to the model's T and fill its unrecorded joints.

    Kinesthetic teaching records only the joints the teacher moves (paper
    3.2, footnote 4); the robot plays the others from its current model. The
    unrecorded joints are therefore filled with the model's current
    reproduction at the same time steps before projection.

    Parameters
    ----------
    model : GestureModel
    demo : Demonstration
        Any joint names: it is put on the model's joints by name (joints it lacks are
        unrecorded and filled; joints the model does not have are ignored with a warning).

    Returns
    -------
    Demonstration
        ``model.steps`` samples, the model's joints in its order, every joint finite.

    Raises
    ------
    DataError
        If the demonstration recorded none of the model's joints.
    """
    extra = [n for n in recorded_joints(demo) if n not in model.joint_names]
    try:
        aligned = select_joints(demo, model.joint_names)
    except DataError:
        raise DataError(
            f"{demo.label or 'the demonstration'} recorded none of the model's joints "
            f"({joint_list(model.joint_names)}; it recorded {joint_list(recorded_joints(demo))}): "
            "rename its joints when ingesting (gesturecli ingest --rename OLD=NEW, or a "
            "skeleton's [kinesthetic.rename] table), or fit the model with --joints"
        ) from None
    if extra:
        warnings.warn(
            f"{demo.label or 'the demonstration'}: joints the model does not have, ignored: "
            f"{joint_list(extra)}",
            stacklevel=2,
        )
    check_same_joints([aligned], expected=model.joint_names)
    res = resample(aligned, model.steps)
    if not res.is_partial:
        return res
    played = reproduce(model).angles
    angles = np.where(res.recorded[None, :], res.angles, played)
    return res.with_angles(angles)


def prepare_demonstration(model: GestureModel, demo: Demonstration, alignment: str | None = None) -> Demonstration:
    """A demonstration as the model sees it: resampled to T, completed, aligned in time.

    :func:`complete_demonstration`, then, with ``alignment="dtw"`` (default the model's own),
    :func:`gesturecli.alignment.align_postures` to the model's reproduction at its T steps
    (eq. 4 to 6), within a band of :data:`gesturecli.defaults.DEFAULT_ALIGNMENT_BAND` of the
    duration: step j of the result is the demonstration where it best matches step j of the
    model (docs/method.md#time-alignment).

    Returns
    -------
    Demonstration
        ``model.steps`` samples, the model's joints, every joint finite.
    """
    done = complete_demonstration(model, demo)
    if check_alignment(model.alignment if alignment is None else alignment) == "none":
        return done
    played = reproduce(model).angles
    return done.with_angles(align_postures(done.angles, played, DEFAULT_ALIGNMENT_BAND))


def demonstration_data(model: GestureModel, demo: Demonstration) -> np.ndarray:
    """A demonstration as the model's datapoints (time, latent posture).

    The demonstration is prepared (:func:`prepare_demonstration`: resampled to T, completed,
    aligned in time) and projected with the model's fixed latent space.

    Returns
    -------
    ndarray, shape (T, D)
    """
    return to_latent_data(model.latent, prepare_demonstration(model, demo), model.steps)


def posture_log_likelihood(gmm: GMM, latent: LatentSpace, data: np.ndarray, postures: np.ndarray) -> float:
    """L (eq. 3) of datapoints with the postures they came from: the sum of :func:`log_likelihood_parts`."""
    return sum(log_likelihood_parts(gmm, latent, data, postures))


def log_likelihood_parts(gmm: GMM, latent: LatentSpace, data: np.ndarray, postures: np.ndarray) -> tuple[float, float]:
    """L's two parts: the GMM's average log-density of the latent datapoints (eq. 3) and the residual's.

    ``L = 1/T sum_j [log p(xi_j) + log N(r_j; 0, sigma^2 I)]``: the first sum along the latent space
    (:func:`gesturecli.gmm.average_log_likelihood`), the second off it (:func:`gesturecli.latent.
    residual_log_density`, 0 for a plain PCA). Recognition holds each to its own threshold.

    Parameters
    ----------
    gmm : GMM
    latent : LatentSpace
    data : ndarray, shape (N, D)
        :func:`to_latent_data` of ``postures``.
    postures : ndarray, shape (N, n_joints)
    """
    return average_log_likelihood(gmm, data), float(np.mean(residual_log_density(latent, postures)))


def demonstration_log_likelihood(model: GestureModel, demo: Demonstration, alignment: str | None = None) -> float:
    """Average log-likelihood (eq. 3) of a demonstration under the model (:func:`posture_log_likelihood`).

    ``alignment`` overrides the model's time alignment (:func:`prepare_demonstration`).
    """
    return sum(demonstration_log_likelihood_parts(model, demo, alignment))


def demonstration_log_likelihood_parts(model: GestureModel, demo: Demonstration, alignment=None) -> tuple[float, float]:
    """:func:`log_likelihood_parts` of a demonstration under the model (GMM part, residual part)."""
    p = prepare_demonstration(model, demo, alignment)
    return log_likelihood_parts(model.gmm, model.latent, to_latent_data(model.latent, p, model.steps), p.angles)
