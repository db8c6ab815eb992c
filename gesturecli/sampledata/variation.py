"""What changes between demonstrations of one gesture, and the kinesthetic version of a gesture.

A human never repeats a gesture exactly: each demonstration here gets its own
duration (1.8 to 2.6 s), a smooth monotone time warp, an amplitude scale (about
+-10 %, overall and per joint) and a small posture offset, drawn by
:func:`draw_variation` from a seeded generator (:class:`Variation`).

Kinesthetic teaching (paper 3.1, 4) is different: the teacher moves the
robot's arms, whose encoders record only the arm joints (not the head, torso
or hands); joints tend to move one after the other, with sharper velocity
profiles and an unnatural decorrelation of the DOFs; and the teacher
corrects the robot's gesture a little (:data:`KINESTHETIC_CORRECTION`).
:func:`sequential_profile` makes the joints of each arm move in turn between
keyframes, each with a minimum-jerk profile over part of the segment.

Pure maths, no file I/O: trajectories in, trajectories out (radians, seconds).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gesturecli.joints import ARM_JOINTS, ROBOT_JOINTS
from gesturecli.sampledata.gestures import Gesture

#: Joints a kinesthetic demonstration records: the arm joints with encoders
#: (HOAP-3 has none on the hands and the head, paper 3.1).
KINESTHETIC_JOINTS: tuple[str, ...] = tuple(j for j in ARM_JOINTS if not j.endswith("_hand"))

#: Encoder resolution of the kinesthetic recordings (rad): a 12-bit encoder behind a 1:1.5 stage.
ENCODER_RESOLUTION = 2 * np.pi / 4096 / 1.5


@dataclass(frozen=True)
class KinestheticCorrection:
    """How the teacher's kinesthetic demonstrations differ from the motion-sensor ones.

    Attributes
    ----------
    amplitude : float
        Factor on the arm joints of the moving arms (the robot's gesture made a little larger).
    elbow_deg : float
        Added to the elbow flexion of the moving arms during the motion (degrees).
    """

    amplitude: float = 1.08
    elbow_deg: float = 6.0


#: The correction of the sample data: gestures 8 % larger, elbows bent 6 degrees more.
KINESTHETIC_CORRECTION = KinestheticCorrection()


@dataclass(frozen=True)
class Variation:
    """One demonstration's departure from the nominal gesture.

    Attributes
    ----------
    duration : float
        Seconds from the start of the motion to its end.
    warp : tuple of float
        ``(w1, w2)`` of :func:`time_warp`.
    scale : ndarray, shape (16,)
        Amplitude factor per joint (:data:`~gesturecli.joints.ROBOT_JOINTS` order).
    offset : ndarray, shape (16,)
        Posture offset (rad) at the middle of the motion, faded in and out by
        :func:`motion_envelope` so that the rest postures stay exact.
    rest_before, rest_after : float
        Seconds of rest posture recorded before and after the motion.
    pause : float
        Seconds the demonstrator holds still in the middle of the motion (0: no pause).
    pause_at : float
        Where the pause is, as a share of the motion's normalised time.
    """

    duration: float
    warp: tuple[float, float]
    scale: np.ndarray
    offset: np.ndarray
    rest_before: float
    rest_after: float
    pause: float = 0.0
    pause_at: float = 0.5

    @property
    def total_duration(self) -> float:
        """Rest before + motion (its pause included) + rest after, seconds."""
        return self.rest_before + self.duration + self.pause + self.rest_after


def draw_variation(rng: np.random.Generator, *, rest_before: tuple[float, float] = (0.4, 0.5),
                   rest_after: tuple[float, float] = (0.1, 0.2)) -> Variation:
    """Draw one demonstration's variation.

    Duration uniform in [1.8, 2.6] s (officials' signals are quick); time warp ``w1`` in [-0.15, 0.15] and
    ``w2`` in [-0.08, 0.08]; amplitude: an overall factor in [0.93, 1.07]
    times a per-joint factor in [0.97, 1.03]; posture offsets normal with a
    standard deviation of 1.5 degrees; rest times uniform in the ranges given.

    Parameters
    ----------
    rng : numpy Generator
    rest_before, rest_after : (float, float)
        Ranges of the rest times (s).

    Returns
    -------
    Variation
    """
    n = len(ROBOT_JOINTS)
    duration = float(rng.uniform(1.8, 2.6))
    warp = (float(rng.uniform(-0.15, 0.15)), float(rng.uniform(-0.08, 0.08)))
    scale = rng.uniform(0.93, 1.07) * rng.uniform(0.97, 1.03, size=n)
    offset = np.deg2rad(1.5) * rng.standard_normal(n)
    return Variation(duration, warp, scale, offset, float(rng.uniform(*rest_before)),
                     float(rng.uniform(*rest_after)))


#: Styles (``sample-data --styles``): the ranges :func:`draw_style` draws from. Tempo (a factor on
#: the speed: the motion lasts the nominal duration over it), overall amplitude, chance and length
#: (s) of a pause, and the standard deviation of the posture offsets (degrees).
STYLE_TEMPO = (0.6, 1.6)
STYLE_AMPLITUDE = (0.7, 1.3)
STYLE_PAUSE = (0.5, (0.2, 0.6))
STYLE_OFFSET_DEG = 5.0


def draw_style(rng: np.random.Generator, *, rest_before: tuple[float, float] = (0.4, 0.5),
               rest_after: tuple[float, float] = (0.1, 0.2)) -> Variation:
    """Draw a demonstration in a style of its own: the variation of different people or moods.

    Wider than :func:`draw_variation`: tempo uniform in :data:`STYLE_TEMPO` (0.6x to 1.6x, the
    motion lasting its nominal 1.8 to 2.6 s over it), time warp ``w1`` in [-0.3, 0.3] and ``w2``
    in [-0.15, 0.15], an overall amplitude in :data:`STYLE_AMPLITUDE` (0.7 to 1.3) times a
    per-joint factor in [0.97, 1.03], posture offsets with a standard deviation of
    :data:`STYLE_OFFSET_DEG` (5 degrees), and with probability one half a pause of 0.2 to 0.6 s
    at 30 to 70 % of the motion (:data:`STYLE_PAUSE`).

    Returns
    -------
    Variation
    """
    n = len(ROBOT_JOINTS)
    duration = float(rng.uniform(1.8, 2.6)) / float(rng.uniform(*STYLE_TEMPO))
    warp = (float(rng.uniform(-0.3, 0.3)), float(rng.uniform(-0.15, 0.15)))
    scale = rng.uniform(*STYLE_AMPLITUDE) * rng.uniform(0.97, 1.03, size=n)
    offset = np.deg2rad(STYLE_OFFSET_DEG) * rng.standard_normal(n)
    chance, lengths = STYLE_PAUSE
    pause = float(rng.uniform(*lengths)) if rng.uniform() < chance else 0.0
    return Variation(duration, warp, scale, offset, float(rng.uniform(*rest_before)),
                     float(rng.uniform(*rest_after)), pause=pause, pause_at=float(rng.uniform(0.3, 0.7)))


def time_warp(u: np.ndarray, w1: float, w2: float) -> np.ndarray:
    """Monotone warp of normalised time: ``s = u + w1 sin(pi u)/pi + w2 sin(2 pi u)/(2 pi)``.

    ``s(0) = 0``, ``s(1) = 1`` and ``ds/du = 1 + w1 cos(pi u) + w2 cos(2 pi u) > 0``
    for ``|w1| + |w2| < 1``: the gesture is performed faster in some parts and
    slower in others, as people do.

    Parameters
    ----------
    u : ndarray, shape (T,)
        Normalised time in [0, 1].
    w1, w2 : float

    Returns
    -------
    ndarray, shape (T,)
    """
    u = np.asarray(u, dtype=float)
    return u + w1 * np.sin(np.pi * u) / np.pi + w2 * np.sin(2 * np.pi * u) / (2 * np.pi)


def motion_envelope(s: np.ndarray) -> np.ndarray:
    """``sin(pi s)^2``: 0 with zero slope at the rest postures, 1 in the middle of the motion."""
    return np.sin(np.pi * np.asarray(s, dtype=float)) ** 2


def phase_of(time: np.ndarray, variation: Variation) -> np.ndarray:
    """The gesture phase (warped normalised time) at recording times, 0 and 1 during the rests.

    Constant during the variation's pause (``pause`` seconds from ``pause_at`` of the motion).

    Parameters
    ----------
    time : ndarray, shape (T,)
        Seconds from the start of the recording.
    variation : Variation

    Returns
    -------
    ndarray, shape (T,)
    """
    tau = np.asarray(time, dtype=float) - variation.rest_before
    if variation.pause > 0:
        hold = variation.pause_at * variation.duration
        tau = np.where(tau < hold, tau, np.maximum(tau - variation.pause, hold))
    u = np.clip(tau / variation.duration, 0.0, 1.0)
    return time_warp(u, *variation.warp)


def demonstration_angles(gesture: Gesture, variation: Variation, time: np.ndarray) -> np.ndarray:
    """The 16 joint angles a human demonstrator makes, at recording times.

    ``theta(t) = scale * gesture(s(t)) + offset * envelope(s(t))``
    (:func:`apply_variation`) with the phase ``s(t)`` of :func:`phase_of`.

    Parameters
    ----------
    gesture : Gesture
    variation : Variation
    time : ndarray, shape (T,)
        Seconds from the start of the recording.

    Returns
    -------
    ndarray, shape (T, 16)
        Radians, :data:`~gesturecli.joints.ROBOT_JOINTS` order.
    """
    s = phase_of(time, variation)
    return apply_variation(gesture.angles(s), s, variation)


def apply_variation(angles: np.ndarray, phase: np.ndarray, variation: Variation) -> np.ndarray:
    """``scale * angles + offset * envelope(phase)``: a demonstration's amplitude and posture offset.

    Parameters
    ----------
    angles : ndarray, shape (T, 16)
        Nominal joint angles (ROBOT_JOINTS order) at the phases.
    phase : ndarray, shape (T,)
    variation : Variation

    Returns
    -------
    ndarray, shape (T, 16)
    """
    return variation.scale * angles + motion_envelope(phase)[:, None] * variation.offset


def minimum_jerk(u: np.ndarray) -> np.ndarray:
    """Minimum-jerk transition from 0 to 1: ``10u^3 - 15u^4 + 6u^5`` for u clipped to [0, 1]."""
    u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    return u**3 * (10 - 15 * u + 6 * u**2)


def sequential_profile(knots: np.ndarray, values: np.ndarray, phase: np.ndarray,
                       order: list[list[int]], share: float = 0.55) -> np.ndarray:
    """Keyframes joined joint after joint, as a teacher moving the robot's limbs does.

    Within each keyframe segment ``[s_k, s_k+1]`` of width ``h``, the joints
    of each group (one arm, in ``order``) that change by more than 1 degree
    move one after the other: the m-th of M moving joints goes from its
    keyframe value to the next by a :func:`minimum_jerk` transition during
    ``[s_k + m (1 - share) h / (M - 1), ... + share h]`` and holds still
    otherwise. Each joint therefore stops at every keyframe and moves over
    ``share`` of the time the human takes: sharper turns, higher velocity
    peaks and decorrelated DOFs (paper 4), through the same postures.

    Parameters
    ----------
    knots : ndarray, shape (K,)
    values : ndarray, shape (K, n)
    phase : ndarray, shape (T,)
    order : list of list of int
        Groups of column indices, each in the order its joints are moved.
    share : float
        Fraction of a segment each joint's transition takes, in (0, 1].

    Returns
    -------
    ndarray, shape (T, n)
    """
    knots = np.asarray(knots, dtype=float)
    values = np.asarray(values, dtype=float)
    s = np.asarray(phase, dtype=float)
    out = np.repeat(values[:1], s.shape[0], axis=0)
    for k in range(len(knots) - 1):
        h = knots[k + 1] - knots[k]
        for group in order:
            moving = [j for j in group if abs(values[k + 1, j] - values[k, j]) > np.deg2rad(1.0)]
            lag = (1.0 - share) * h / max(len(moving) - 1, 1)
            for m, j in enumerate(moving):
                start = knots[k] + m * lag
                step = values[k + 1, j] - values[k, j]
                out[:, j] += step * minimum_jerk((s - start) / (share * h))
        still = [j for j in range(values.shape[1]) if not any(j in g for g in order)]
        for j in still:  # columns outside the groups: plain minimum-jerk between keyframes
            out[:, j] += (values[k + 1, j] - values[k, j]) * minimum_jerk((s - knots[k]) / h)
    return out


def kinesthetic_joints(gesture: Gesture) -> tuple[str, ...]:
    """The encoder joints a teacher moves for a gesture: those of the arms that move.

    The teacher grabs the arm(s) the gesture uses and lets the robot play the
    rest (paper 3.2); only the joints moved are recorded.

    Returns
    -------
    tuple of str
        A subset of :data:`KINESTHETIC_JOINTS`, in its order.
    """
    moving = set(gesture.moving_joints)
    sides = {j[:2] for j in KINESTHETIC_JOINTS if j in moving}
    sides |= {j[:2] for j in moving if j.endswith("_hand")}
    return tuple(j for j in KINESTHETIC_JOINTS if j[:2] in sides)


def kinesthetic_angles(gesture: Gesture, variation: Variation, time: np.ndarray,
                       correction: KinestheticCorrection = KINESTHETIC_CORRECTION) -> np.ndarray:
    """The arm joint angles a teacher gives the robot kinesthetically, at recording times.

    The gesture's keyframes joined by :func:`sequential_profile` (each arm:
    shoulder flexion, abduction, rotation, elbow, wrist, in that order), with
    the teacher's :class:`KinestheticCorrection` on the arms that move, then
    the demonstration's own scale and offset (:class:`Variation`).

    Parameters
    ----------
    gesture, variation, time
        As for :func:`demonstration_angles`.
    correction : KinestheticCorrection

    Returns
    -------
    ndarray, shape (T, len(kinesthetic_joints(gesture)))
        Radians, in :func:`kinesthetic_joints` order (not yet quantised).
    """
    names = kinesthetic_joints(gesture)
    postures = gesture.postures.copy()
    for side in sorted({j[:2] for j in names}):
        arm_cols = [ROBOT_JOINTS.index(j) for j in names if j.startswith(side)]
        postures[1:-1, arm_cols] *= correction.amplitude
        postures[1:-1, ROBOT_JOINTS.index(f"{side}elbow_flexion")] += np.deg2rad(correction.elbow_deg)
    order = [[ROBOT_JOINTS.index(j) for j in KINESTHETIC_JOINTS if j.startswith(side)]
             for side in ("l_", "r_")]
    s = phase_of(time, variation)
    angles = sequential_profile(gesture.phases, postures, s, order)
    return apply_variation(angles, s, variation)[:, [ROBOT_JOINTS.index(j) for j in names]]


def quantise(angles: np.ndarray, resolution: float = ENCODER_RESOLUTION) -> np.ndarray:
    """Encoder readings: angles rounded to whole encoder steps of ``resolution`` rad."""
    return np.round(np.asarray(angles, dtype=float) / resolution) * resolution
