"""Timing of a reproduction: its duration, and the joints' velocity and acceleration limits.

A reproduction is a path ``theta(s)`` over the model's time ``s = 1..T`` played in ``D`` seconds,
``t = (s - 1) D / (T - 1)`` (eq. R1 of docs/method.md#timing-and-limits), so its velocity is
``theta'(s) (T - 1) / D`` and its acceleration ``theta''(s) ((T - 1) / D)^2``.
:func:`shortest_duration` is the smallest ``D`` within every joint's limits (uniform time
scaling: the path is kept, only played more slowly). Pure numpy, no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gesturecli.errors import DataError


@dataclass(frozen=True)
class JointRate:
    """One joint's peak velocity and acceleration against its limits (``inf``: no limit).

    Attributes
    ----------
    name : str
    peak_velocity, velocity_limit : float
        rad/s (m/s for a prismatic joint).
    peak_acceleration, acceleration_limit : float
        rad/s^2.
    """

    name: str
    peak_velocity: float
    velocity_limit: float
    peak_acceleration: float
    acceleration_limit: float

    @property
    def velocity_ratio(self) -> float:
        """Peak over limit (0 without a limit); above 1 the joint is too fast."""
        return self.peak_velocity / self.velocity_limit

    @property
    def acceleration_ratio(self) -> float:
        """Peak over limit (0 without a limit)."""
        return self.peak_acceleration / self.acceleration_limit

    @property
    def within(self) -> bool:
        """Both peaks within their limits (with a relative margin of 1e-9 for rounding)."""
        return self.velocity_ratio <= 1 + 1e-9 and self.acceleration_ratio <= 1 + 1e-9


def steps_per_second(model_steps: int, duration: float) -> float:
    """``ds / dt = (T - 1) / D`` of eq. (R1)."""
    if not duration > 0 or not math.isfinite(duration):
        raise DataError(f"the duration must be a positive number of seconds, got {duration}")
    return max(model_steps - 1, 1) / duration


def play_time(steps: np.ndarray, model_steps: int, duration: float) -> np.ndarray:
    """Seconds from the start at the model times ``steps``: ``t = (s - 1) D / (T - 1)`` (eq. R1)."""
    return (np.asarray(steps, dtype=float) - 1.0) / max(model_steps - 1, 1) * duration


def rates_in_seconds(velocity: np.ndarray, acceleration: np.ndarray, model_steps: int,
                     duration: float) -> tuple[np.ndarray, np.ndarray]:
    """Velocities and accelerations per second from those per step (eq. R1).

    Parameters
    ----------
    velocity : ndarray, shape (n, J)
        ``d theta / d s``, rad per step.
    acceleration : ndarray, shape (n, J)
        ``d^2 theta / d s^2``, rad per step^2.
    model_steps : int
        T.
    duration : float
        D, seconds.

    Returns
    -------
    velocity, acceleration : ndarray, shape (n, J)
        rad/s and rad/s^2.
    """
    rate = steps_per_second(model_steps, duration)
    return velocity * rate, acceleration * rate ** 2


def shortest_duration(velocity: np.ndarray, acceleration: np.ndarray, model_steps: int,
                      velocity_limits: np.ndarray, acceleration_limits: np.ndarray) -> float:
    """The shortest ``D`` at which no joint exceeds its limits (eq. R2).

    ``D >= (T - 1) max_j max_s |theta_j'(s)| / v_j`` and
    ``D >= (T - 1) max_j sqrt(max_s |theta_j''(s)| / a_j)``.

    Parameters
    ----------
    velocity, acceleration : ndarray, shape (n, J)
        Per step and per step^2, at the points the robot receives.
    model_steps : int
    velocity_limits, acceleration_limits : ndarray, shape (J,)
        Positive; ``inf`` for no limit.

    Returns
    -------
    float
        Seconds (0 when nothing limits).
    """
    span = max(model_steps - 1, 1)
    v_peak = np.max(np.abs(velocity), axis=0)
    a_peak = np.max(np.abs(acceleration), axis=0)
    by_velocity = span * np.max(v_peak / np.asarray(velocity_limits, dtype=float))
    by_acceleration = span * np.sqrt(np.max(a_peak / np.asarray(acceleration_limits, dtype=float)))
    return float(max(by_velocity, by_acceleration, 0.0))


def joint_rates(names, velocity: np.ndarray, acceleration: np.ndarray, velocity_limits: np.ndarray,
                acceleration_limits: np.ndarray) -> tuple[JointRate, ...]:
    """Each joint's peak ``|velocity|`` and ``|acceleration|`` (per second) against its limits."""
    v_peak = np.max(np.abs(velocity), axis=0)
    a_peak = np.max(np.abs(acceleration), axis=0)
    return tuple(JointRate(str(n), float(v_peak[j]), float(velocity_limits[j]), float(a_peak[j]),
                           float(acceleration_limits[j])) for j, n in enumerate(names))
