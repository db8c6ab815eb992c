"""The in-memory demonstration and its resampling to T points (paper 2.1, 3.1).

A demonstration is a joint-angle trajectory ``{theta_t, theta_s}``: a time
vector in seconds and a posture vector of ``d - 1`` joint angles in radians at
each time. Both demonstration file formats (HDF5 and CSV, see
``docs/formats.md``) are read into a :class:`Demonstration` by
:mod:`gesturecli.storage`; the ingest readers produce one too.

This module is pure: no file I/O.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from gesturecli.errors import DataError, SettingError

#: Largest joint-angle magnitude accepted, in any angle unit (radians, degrees): larger values
#: are not angles, and would overflow the squares and products of PCA and EM.
MAX_ABS_ANGLE = 1e6


def _check_recorded_angles(time: np.ndarray, angles: np.ndarray, names: tuple[str, ...],
                           recorded: np.ndarray, where: str) -> None:
    """Refuse a recorded joint's angle that is NaN, Inf or beyond :data:`MAX_ABS_ANGLE`.

    Parameters
    ----------
    time : ndarray, shape (T,)
    angles : ndarray, shape (T, n_joints)
    names : tuple of str, length n_joints
    recorded : ndarray of bool, shape (n_joints,)
    where : str
        ``" in SOURCE"`` for the message, or "".
    """
    rec_angles = angles if recorded.all() else angles[:, recorded]  # no copy when all are recorded
    if not np.all(np.isfinite(rec_angles)):
        row, col = np.argwhere(~np.isfinite(rec_angles))[0]
        joint = np.asarray(names)[recorded][col]
        raise DataError(
            f"joint angle of '{joint}' is NaN or Inf at sample {row} "
            f"(t = {time[row]:.4g} s){where}"
        )
    if rec_angles.size and max(float(rec_angles.max()), -float(rec_angles.min())) > MAX_ABS_ANGLE:
        row, col = np.unravel_index(int(np.argmax(np.abs(rec_angles))), rec_angles.shape)
        joint = np.asarray(names)[recorded][col]
        raise DataError(
            f"joint angle of '{joint}' is {rec_angles[row, col]:.4g} at sample {row}, beyond "
            f"+-{MAX_ABS_ANGLE:g} in any angle unit: not a joint angle{where}"
        )


@dataclass(frozen=True, eq=False)  # arrays: == has no truth value, hashing is by identity
class Demonstration:
    """One recorded demonstration of a gesture.

    Parameters
    ----------
    time : ndarray, shape (T,)
        Time in seconds, strictly increasing.
    angles : ndarray, shape (T, n_joints)
        Joint angles in radians. Columns of joints that were not recorded may
        hold NaN.
    joint_names : tuple of str, length n_joints
        Name of each column, unique.
    recorded : ndarray of bool, shape (n_joints,)
        ``True`` for the joints the demonstration recorded. Kinesthetic
        teaching records only the joints the teacher moved (paper 3.2).
    modality : str
        How it was recorded: ``"sensors"`` (motion sensors), ``"kinesthetic"`` (the robot's
        joints, moved by the teacher) or ``"other"`` (the default); free text, kept as given.
    gesture : str
        Gesture label, may be empty.
    source : str
        The file(s) the demonstration came from.
    metadata : dict
        Anything else needed to trace it (calibration used, source hash, ...),
        string or number values.

    Raises
    ------
    DataError
        On inconsistent shapes, non-increasing or non-finite time, duplicate
        joint names, or non-finite angles in a recorded joint.
    """

    time: np.ndarray
    angles: np.ndarray
    joint_names: tuple[str, ...]
    recorded: np.ndarray
    modality: str = "other"
    gesture: str = ""
    source: str = ""
    metadata: dict = field(default_factory=dict)

    @property
    def label(self) -> str:
        """The file the demonstration was read from (``metadata["file"]``), else its source, for messages."""
        return str(self.metadata.get("file") or self.source)

    def __post_init__(self) -> None:
        time = np.asarray(self.time, dtype=float)
        angles = np.asarray(self.angles, dtype=float)
        names = tuple(str(n) for n in self.joint_names)
        recorded = np.asarray(self.recorded, dtype=bool)
        where = f" in {self.source}" if self.source else ""
        if time.ndim != 1:
            raise DataError(f"time must be a vector, got shape {time.shape}{where}")
        if angles.ndim != 2 or angles.shape[0] != time.shape[0]:
            raise DataError(
                f"angles must have shape (T, n_joints) with T = {time.shape[0]} time "
                f"samples, got {angles.shape}{where}"
            )
        if len(names) != angles.shape[1]:
            raise DataError(
                f"{len(names)} joint names for {angles.shape[1]} angle columns{where}"
            )
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})
            raise DataError(f"duplicate joint names {dup}{where}")
        if recorded.shape != (len(names),):
            raise DataError(f"recorded mask has shape {recorded.shape}, expected ({len(names)},)")
        if time.shape[0] < 2:
            raise DataError(f"a demonstration needs at least 2 samples, got {time.shape[0]}{where}")
        if not np.all(np.isfinite(time)):
            bad = int(np.flatnonzero(~np.isfinite(time))[0])
            raise DataError(f"time is NaN or Inf at sample {bad}{where}")
        steps = np.diff(time)
        if np.any(steps <= 0):
            bad = int(np.flatnonzero(steps <= 0)[0]) + 1
            raise DataError(
                f"time is not strictly increasing at sample {bad} "
                f"({time[bad - 1]!r} then {time[bad]!r}){where}"
            )
        if not recorded.any():
            raise DataError(f"no joint is marked as recorded{where}")
        _check_recorded_angles(time, angles, names, recorded, where)
        object.__setattr__(self, "time", time)
        object.__setattr__(self, "angles", angles)
        object.__setattr__(self, "joint_names", names)
        object.__setattr__(self, "recorded", recorded)
        object.__setattr__(self, "metadata", dict(self.metadata))

    @property
    def n_samples(self) -> int:
        """Number of time samples T."""
        return int(self.time.shape[0])

    @property
    def n_joints(self) -> int:
        """Number of joint-angle columns (d - 1 in the paper)."""
        return len(self.joint_names)

    @property
    def duration(self) -> float:
        """Duration in seconds, last time minus first."""
        return float(self.time[-1] - self.time[0])

    @property
    def is_partial(self) -> bool:
        """Whether some joints were not recorded."""
        return not bool(self.recorded.all())

    def with_angles(self, angles: np.ndarray, recorded: np.ndarray | None = None) -> Demonstration:
        """A copy with other joint angles (same time), optionally another mask."""
        return replace(
            self,
            angles=np.asarray(angles, dtype=float),
            recorded=self.recorded if recorded is None else recorded,
        )


def resample(demo: Demonstration, steps: int) -> Demonstration:
    """Resample a demonstration to ``steps`` points equally spaced in time.

    The paper resamples every demonstration to a fixed number of points T
    (T = 100, section 3.1) so that demonstrations of different durations are
    aligned on the step index. Angles are interpolated linearly per joint
    (they are continuous, unwrapped angles); unrecorded joints are carried
    along as they are (NaN stays NaN).

    Parameters
    ----------
    demo : Demonstration
        Input with T_in samples.
    steps : int
        Number of output samples T >= 2.

    Returns
    -------
    Demonstration
        Same joints, ``steps`` samples from ``demo.time[0]`` to ``demo.time[-1]``.
    """
    if steps < 2:
        raise SettingError("steps", steps, "must be at least 2")
    new_time = np.linspace(demo.time[0], demo.time[-1], steps)
    new_angles = np.empty((steps, demo.n_joints))
    for j in range(demo.n_joints):
        new_angles[:, j] = np.interp(new_time, demo.time, demo.angles[:, j])
    return replace(demo, time=new_time, angles=new_angles)


def warn_if_repeated(demos: list[Demonstration]) -> list[Demonstration]:
    """Warn when two demonstrations of a batch fit have the same joint angles (the same recording twice).

    A batch fit counts every datapoint as evidence: a demonstration given twice doubles its weight
    in the mixture, and BIC, whose penalty grows with log N while the log-likelihood grows with N,
    then sees twice the evidence for every extra component (three copies of one synthetic gesture:
    K = 11 by BIC, where the gesture alone gives 6).

    Parameters
    ----------
    demos : list of Demonstration
        The fit's demonstrations, resampled to the same T.

    Returns
    -------
    list of Demonstration
        ``demos``, unchanged; each pair of identical ones is named (1-based, and by file) in the warning.
    """
    same = [(i, j) for i in range(len(demos)) for j in range(i + 1, len(demos))
            if np.array_equal(demos[i].angles, demos[j].angles)]
    if same:
        pairs = ", ".join(f"{i + 1} ({demos[i].label}) and {j + 1} ({demos[j].label})" for i, j in same)
        warnings.warn(f"demonstrations {pairs} have the same joint angles (the same recording given twice?): "
                      "the fit counts them as independent evidence, which narrows the covariances and lets BIC "
                      "choose more components; give each recording once", stacklevel=3)
    return demos


def check_same_joints(demos: list[Demonstration], expected: tuple[str, ...] | None = None) -> tuple[str, ...]:
    """Check that demonstrations share the same joints, in the same order.

    Parameters
    ----------
    demos : list of Demonstration
    expected : tuple of str, optional
        Joint names the demonstrations must have (for example a model's).

    Returns
    -------
    tuple of str
        The common joint names.

    Raises
    ------
    DataError
        Naming the first demonstration whose joints differ and how.
    """
    if not demos:
        raise DataError("no demonstration given")
    names = tuple(expected) if expected is not None else demos[0].joint_names
    what = "the model's" if expected is not None else f"those of {demos[0].source or 'the first'}"
    for demo in demos:
        if demo.joint_names != names:
            missing = [n for n in names if n not in demo.joint_names]
            extra = [n for n in demo.joint_names if n not in names]
            detail = []
            if missing:
                detail.append(f"missing {joint_list(missing)}")
            if extra:
                detail.append(f"unexpected {joint_list(extra)}")
            if not detail:
                detail.append("same joints in another order")
            raise DataError(
                f"joints of {demo.label or 'a demonstration'} differ from {what}: "
                + "; ".join(detail)
            )
    return names


def joint_list(names) -> str:
    """Joint names as plain comma-separated text for messages (no quotes, no ``np.str_``)."""
    names = [str(n) for n in names]
    return ", ".join(names) if names else "(none)"


def recorded_joints(demo: Demonstration) -> tuple[str, ...]:
    """The joints a demonstration recorded, in its column order."""
    return tuple(n for n, r in zip(demo.joint_names, demo.recorded) if r)


def common_recorded_joints(demos: list[Demonstration]) -> tuple[str, ...]:
    """The joints every demonstration recorded, in the first demonstration's order.

    Raises
    ------
    DataError
        If there is none, listing each demonstration's joints and the options that fix it.
    """
    if not demos:
        raise DataError("no demonstration given")
    shared = set(recorded_joints(demos[0]))
    for d in demos[1:]:
        shared &= set(recorded_joints(d))
    names = tuple(n for n in recorded_joints(demos[0]) if n in shared)
    if not names:
        which = "; ".join(f"{d.label or f'demonstration {i + 1}'} recorded {joint_list(recorded_joints(d))}"
                          for i, d in enumerate(demos))
        raise DataError(
            f"the demonstrations have no recorded joint in common ({which}); give them the same "
            "joint names when ingesting (gesturecli ingest --rename OLD=NEW, or a skeleton's "
            "[kinesthetic.rename] table)"
        )
    return names


def select_joints(demo: Demonstration, names) -> Demonstration:
    """The demonstration with columns ``names``, in that order.

    Joints of ``names`` that the demonstration lacks become unrecorded (NaN) columns; its
    other joints are dropped. This is how a demonstration is put on a model's joint set: a
    partial demonstration (kinesthetic teaching, paper 3.2) records a subset of the model's
    joints and the model fills the rest.

    Parameters
    ----------
    demo : Demonstration
    names : sequence of str, length m

    Returns
    -------
    Demonstration
        ``angles`` of shape (T, m).

    Raises
    ------
    DataError
        If the demonstration recorded none of ``names``.
    """
    names = tuple(str(n) for n in names)
    if names == demo.joint_names:
        return demo
    index = {n: i for i, n in enumerate(demo.joint_names)}
    angles = np.full((demo.n_samples, len(names)), np.nan)
    recorded = np.zeros(len(names), dtype=bool)
    for j, n in enumerate(names):
        if n in index:
            angles[:, j] = demo.angles[:, index[n]]
            recorded[j] = demo.recorded[index[n]]
    if not recorded.any():
        raise DataError(
            f"{demo.label or 'the demonstration'} recorded none of the joints {joint_list(names)} "
            f"(it recorded {joint_list(recorded_joints(demo))}); rename its joints when ingesting "
            "(gesturecli ingest --rename OLD=NEW, or a skeleton's [kinesthetic.rename] table)"
        )
    return replace(demo, angles=angles, joint_names=names, recorded=recorded)


def span_frames(time: np.ndarray, start: float | None, end: float | None,
                names: tuple[str, str] = ("--start", "--end")) -> tuple[int, int]:
    """The frames ``a..b - 1`` of a time span in seconds from the recording's start (negative: from its end).

    ``start`` and ``end`` are measured from ``time[0]``; a negative value is counted back
    from ``time[-1]`` (``-5`` is the last five seconds). The span keeps the samples with
    ``start <= time - time[0] <= end``.

    Parameters
    ----------
    time : ndarray, shape (T,)
        Increasing times in seconds.
    start, end : float or None
        None: the recording's start, its end.
    names : (str, str)
        The options' names, for messages.

    Returns
    -------
    (int, int)
        ``a`` and ``b`` with ``0 <= a < b <= T`` and at least 2 samples.

    Raises
    ------
    UsageError
        An inverted span, a span outside the recording, or one holding fewer than 2 samples;
        the message gives the recording's duration.
    """
    from gesturecli.errors import UsageError

    duration = float(time[-1] - time[0])
    lo = 0.0 if start is None else (start if start >= 0 else duration + start)
    hi = duration if end is None else (end if end >= 0 else duration + end)
    span = f"{names[0]} {start if start is not None else 0:g} {names[1]} {end if end is not None else duration:g}"
    if lo >= duration or hi <= 0 or lo < 0 or hi > duration:
        raise UsageError(f"{span}: the span ({lo:.6g} s to {hi:.6g} s from the start) is not within the "
                         f"recording, which lasts {duration:.6g} s")
    if hi <= lo:
        raise UsageError(f"{span}: the span ends before it starts ({lo:.6g} s to {hi:.6g} s from the start); "
                         f"the recording lasts {duration:.6g} s")
    rel = time - time[0]
    tol = 1e-9 * max(duration, 1.0)
    a = int(np.searchsorted(rel, lo - tol, side="left"))
    b = int(np.searchsorted(rel, hi + tol, side="right"))
    if b - a < 2:
        raise UsageError(f"{span}: the span ({lo:.6g} s to {hi:.6g} s) holds {b - a} sample(s), at least 2 "
                         f"are needed; the recording lasts {duration:.6g} s at about "
                         f"{(len(time) - 1) / duration if duration > 0 else 0:.4g} samples per second")
    return a, b


def excerpt(demo: Demonstration, a: int, b: int, **metadata) -> Demonstration:
    """Frames ``a..b - 1`` of a demonstration, its time starting at 0 again, ``metadata`` added.

    Parameters
    ----------
    demo : Demonstration
    a, b : int
        ``0 <= a``, ``b - a >= 2``, ``b <= demo.n_samples``.
    **metadata
        Entries added to (or replacing those of) the demonstration's metadata.

    Returns
    -------
    Demonstration
    """
    time = demo.time[a:b]
    return replace(demo, time=time - time[0], angles=demo.angles[a:b],
                   metadata={**demo.metadata, **metadata})
