"""What the robot plays: a model (reproduced by GMR first), a trajectory or a demonstration.

:func:`load_motion` reads any of gesturecli's files into a :class:`Motion` (joint angles over
time); :func:`frame_phases` and :func:`sample` turn it into one posture per animation frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gesturecli.errors import DataError, SettingError


@dataclass(frozen=True)
class Motion:
    """Joint angles over time.

    Attributes
    ----------
    time : ndarray, shape (T,)
        Seconds, increasing.
    joint_names : tuple of str, length n
    angles : ndarray, shape (T, n)
        Radians; NaN where a joint was not recorded.
    source : str
        The file it came from.
    kind : str
        ``"model"`` (a GMR reproduction), ``"trajectory"`` or ``"demonstration"``.
    label : str
        Gesture name when known, else the file name.
    """

    time: np.ndarray
    joint_names: tuple[str, ...]
    angles: np.ndarray
    source: str
    kind: str
    label: str

    @property
    def duration(self) -> float:
        return float(self.time[-1] - self.time[0])


def load_motion(path: str | Path, steps: int | None = None, ready=None) -> Motion:
    """Read a model (and reproduce it, eq. 4-6), a trajectory or a demonstration file.

    Parameters
    ----------
    path : str or Path
    steps : int, optional
        Points of the reproduction of a model (default: the model's T).
    ready : ReadyOptions, optional
        Reproduce a model for the robot (start, via-points, goal, timing:
        :func:`gesturecli.robot.ready.reproduce_for_robot`); only for a model.

    Raises
    ------
    InputError, DataError
        From the readers, naming the file.
    """
    from gesturecli import storage
    from gesturecli.fileio import check_input

    p = check_input(path, "input")
    fmt = storage.hdf5_format(p)
    if fmt == storage.MODEL_FORMAT:
        from gesturecli import model as gm

        model = storage.read_model(p)
        if ready is not None:
            from gesturecli.robot.ready import reproduce_for_robot

            traj = reproduce_for_robot(model, ready, steps=steps).trajectory
        else:
            traj = gm.reproduce(model, steps=steps)
        return Motion(traj.time, tuple(traj.joint_names), traj.angles, str(p), "model",
                      model.gesture or p.stem)
    if ready is not None:
        raise DataError(f"{p}: --start, --via, --goal, --duration and --speed need a model as the input")
    time, names, angles, kind = storage.read_trajectory(p)
    time = np.asarray(time, dtype=float)
    if time.ndim != 1 or time.shape[0] < 2 or np.any(np.diff(time) <= 0):
        raise DataError(f"{p}: time must increase over at least 2 samples")
    return Motion(time, tuple(names), np.asarray(angles, dtype=float), str(p), kind, p.stem)


def joint_names_of(path: str | Path) -> tuple[str, ...]:
    """The joint names of a model, trajectory or demonstration file (a model is not reproduced)."""
    from gesturecli import storage

    p = Path(path)
    if p.exists() and storage.hdf5_format(p) == storage.MODEL_FORMAT:
        return storage.read_model(p).joint_names
    return tuple(storage.read_trajectory(p)[1])


def frame_phases(duration: float, fps: float, n_frames: int | None = None) -> np.ndarray:
    """Phases in [0, 1] of the animation frames.

    Parameters
    ----------
    duration : float
        Seconds the motion lasts.
    fps : float
        Frames per second of the animation.
    n_frames : int, optional
        Frame count; default ``round(duration * fps) + 1`` (real-time playback at ``fps``).

    Returns
    -------
    ndarray, shape (n_frames,)
        Evenly spaced, first 0 and last 1.
    """
    if fps <= 0:
        raise SettingError("fps", fps, "must be positive")
    n = int(round(duration * fps)) + 1 if n_frames is None else int(n_frames)
    if n < 2:
        if n_frames is not None:
            raise SettingError("frames", n, "must be at least 2 (an animation needs 2 frames)")
        raise DataError(f"an animation needs at least 2 frames, got {n} ({duration:g} s at {fps:g} fps)")
    return np.linspace(0.0, 1.0, n)


def sample(motion: Motion, phases: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Joint angles at given phases of a motion, by linear interpolation in time.

    Two motions of different durations (a demonstration beside its reproduction) are aligned
    by phase, as the model aligns demonstrations on the step index (paper 2.1).

    Parameters
    ----------
    motion : Motion
    phases : ndarray, shape (F,)
        In [0, 1].

    Returns
    -------
    time : ndarray, shape (F,)
        Seconds from the motion's start.
    angles : ndarray, shape (F, n)
        NaN columns stay NaN.
    """
    t = motion.time[0] + np.asarray(phases, dtype=float) * motion.duration
    out = np.empty((t.shape[0], motion.angles.shape[1]))
    for j in range(motion.angles.shape[1]):
        col = motion.angles[:, j]
        ok = np.isfinite(col)
        out[:, j] = np.interp(t, motion.time[ok], col[ok]) if ok.sum() >= 1 else np.nan
    return t - motion.time[0], out
