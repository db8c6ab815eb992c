"""A reproduction the robot can run: its start posture, via-points, goal, duration and speed limits.

:func:`reproduce_for_robot` is ``gesturecli reproduce``'s library call: GMR (eq. 4-6,
:func:`gesturecli.model.reproduce`), conditioned on the postures given
(:func:`gesturecli.conditioning.condition_trajectory`), timed (``--duration``, ``--speed``) and,
when the robot's velocity or acceleration limits would be exceeded, played more slowly
(:func:`gesturecli.timescale.shortest_duration`); with velocities and accelerations for the
robot's controller. Without any option it returns today's reproduction, with its velocities and
accelerations added.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from gesturecli import conditioning as cd
from gesturecli import timescale as ts
from gesturecli.errors import UsageError
from gesturecli.gmr import gmr_mean_derivative
from gesturecli.robot import postures as rp

#: Constraints closer than this in model steps count as simultaneous.
_SAME_TIME = 1e-6


@dataclass(frozen=True)
class ReadyOptions:
    """What ``reproduce`` was asked for, as given on the command line (see docs/cli.md#reproduce)."""

    start: str | None = None
    vias: tuple[str, ...] = ()
    goal: str | None = None
    tolerance: float = 0.0
    at_rest: bool = False
    rejoin: float | None = None
    duration: float | None = None
    speed: float | None = None
    retime: bool = True
    robot: Path | None = None
    joint_map: Path | None = None
    profile: Path | None = None
    max_acceleration: str | None = None
    #: Reads a joint recording's last sample (:func:`gesturecli.robot.postures.read_posture`'s
    #: ``recording``); the command line gives the ingest reader's.
    recording: Callable[[Path, str], list] | None = None


@dataclass(frozen=True)
class ConstraintReport:
    """A constraint and how closely the reproduction meets it.

    ``time`` is seconds into the trajectory written; ``residual`` the largest joint distance
    from the posture asked for at that time (rad); ``tolerance`` 0 for an exact constraint.
    """

    label: str
    source: str
    time: float
    residual: float
    tolerance: float


@dataclass(frozen=True, eq=False)
class ReadyResult:
    """The reproduction and what it took to make it playable.

    Attributes
    ----------
    trajectory : Trajectory
        With ``velocities`` and ``accelerations``.
    constraints : tuple of ConstraintReport
    start_offset : float or None
        Largest joint distance between ``--start`` and the learned start, rad.
    rejoin : float or None
        Seconds after which the start's deviation from the learned gesture stays below 5% of it
        (``inf``: not before the end).
    requested_duration : float
        Seconds asked for (``--duration``, ``--speed``, else the model's mean duration).
    before, rates : tuple of JointRate
        Peaks against limits at the requested duration and as written.
    limited : bool
        Whether any velocity or acceleration limit was given.
    """

    trajectory: object
    constraints: tuple[ConstraintReport, ...]
    start_offset: float | None
    rejoin: float | None
    requested_duration: float
    before: tuple[ts.JointRate, ...]
    rates: tuple[ts.JointRate, ...]
    limited: bool

    @property
    def duration(self) -> float:
        """Seconds of the trajectory written."""
        return float(self.trajectory.time[-1] - self.trajectory.time[0])

    @property
    def violations(self) -> tuple[ts.JointRate, ...]:
        """Joints beyond a limit in the trajectory written (only with ``--no-retime``)."""
        return tuple(r for r in self.rates if not r.within)


def reproduction_bytes(model, steps: int, constrained: bool) -> int:
    """The memory a reproduction of ``steps`` points needs, in bytes: an estimate to refuse before allocating.

    GMR (eq. 4-6) holds about three float64 arrays of shape (steps, D, D) and (steps, d, d) per
    point (D joints, d latent dimensions); conditioning on postures
    (:func:`gesturecli.conditioning.condition_trajectory`) holds the process at three times per
    point, twelve more.

    Parameters
    ----------
    model : GestureModel
        The model reproduced: its ``joint_names`` (D) and ``n_latent`` (d).
    steps : int
        Points of the reproduction.
    constrained : bool
        Whether it is conditioned on a start, via-points, a goal or rest.

    Returns
    -------
    int
        ``(3 + 12 constrained) * 8 * steps * (D^2 + d^2)``.
    """
    arrays = 3 + (12 if constrained else 0)
    return arrays * 8 * steps * (len(model.joint_names) ** 2 + model.n_latent ** 2)


def requested_duration(model, options: ReadyOptions) -> float:
    """``--duration``, else the model's mean duration divided by ``--speed`` (default 1)."""
    if options.duration is not None and options.speed is not None:
        raise UsageError("give --duration or --speed, not both")
    if options.duration is not None:
        return float(options.duration)
    return float(model.mean_duration) / float(options.speed or 1.0)


def _step_of(when: float, unit: str, model, duration: float, text: str) -> float:
    share = when / 100.0 if unit == "%" else when / duration
    if not 0.0 <= share <= 1.0:
        raise UsageError(f"--via {text!r}: the time is beyond the trajectory (0 to {duration:.4g} s, 0% to 100%)")
    return 1.0 + share * (model.steps - 1)


def constraints_of(model, options: ReadyOptions, joint_map, duration: float) -> list[tuple[cd.Constraint, str]]:
    """The start, via and goal postures as constraints in model time, with their sources; with
    ``at_rest``, zero velocities at the start and the end (after the postures)."""
    names = tuple(model.joint_names)
    if not options.tolerance >= 0:
        raise UsageError(f"--tolerance must be zero or positive, got {options.tolerance} rad")
    out = []
    if options.start is not None:
        p = rp.read_posture(options.start, names, joint_map, "--start", options.recording)
        out.append((cd.Constraint(1.0, p.joints, np.array(p.values), 0.0, "start"), p.source))
    for k, text in enumerate(options.vias, 1):
        when, unit, posture = rp.split_via(text)
        p = rp.read_posture(posture, names, joint_map, f"--via {when:g}{unit}", options.recording)
        step = _step_of(when, unit, model, duration, text)
        out.append((cd.Constraint(step, p.joints, np.array(p.values), options.tolerance, f"via {k}"), p.source))
    if options.goal is not None:
        p = rp.read_posture(options.goal, names, joint_map, "--goal", options.recording)
        out.append((cd.Constraint(float(model.steps), p.joints, np.array(p.values), options.tolerance, "goal"),
                    p.source))
    if options.at_rest:
        still = np.zeros(len(names))
        out += [(cd.Constraint(1.0, tuple(range(len(names))), still, 0.0, "start at rest", order=1), "--at-rest"),
                (cd.Constraint(float(model.steps), tuple(range(len(names))), still, 0.0, "end at rest", order=1),
                 "--at-rest")]
    for i, (a, _) in enumerate(out):
        for b, _ in out[i + 1:]:
            if abs(a.step - b.step) < _SAME_TIME and a.order == b.order and set(a.joints) & set(b.joints):
                raise UsageError(f"{a.label} and {b.label} constrain the same joints at the same time")
    return out


def _limits(model, options: ReadyOptions, joint_map) -> tuple[np.ndarray, np.ndarray]:
    """Velocity and acceleration limits per model joint: URDF, then the profile, then --max-acceleration."""
    names = tuple(model.joint_names)
    velocity: dict[int, float] = {}
    acceleration: dict[int, float] = {}
    if options.robot is not None or options.joint_map is not None:
        from gesturecli.robot.urdf import read_urdf, urdf_file

        with urdf_file(options.robot) as path:
            velocity.update(rp.urdf_velocities(read_urdf(path), names, joint_map))
    if options.profile is not None:
        v, a = rp.read_profile(options.profile, names, joint_map)
        velocity.update(v)
        acceleration.update(a)
    if options.max_acceleration is not None:
        acceleration.update(rp.parse_max_acceleration(options.max_acceleration, names, joint_map))
    return rp.limit_array(velocity, len(names)), rp.limit_array(acceleration, len(names))


def _shaped(model, base, constraints, length: float, covariance: str):
    """Positions, covariances and per-step rates: GMR's own, or conditioned on the constraints."""
    if not constraints:
        d_mu = gmr_mean_derivative(model.gmm, base.steps)[:, :, 0] @ model.latent.projection
        return base.angles, base.angle_covariances, d_mu, cd.gmr_acceleration(model, base.steps), None
    cond = cd.condition_trajectory(model, base.steps, constraints, length, covariance)
    return cond.mean, cond.covariance, cond.velocity, cond.acceleration, cond


def _rejoin(model, base, constraints, length: float, covariance: str, time: np.ndarray):
    """The start's offset (rad) and the seconds until the start-only reproduction is back on GMR's."""
    start = constraints[0]
    at_start = [c for c in constraints if c.step == start.step and (c is start or c.order == 1)]
    alone = cd.condition_trajectory(model, base.steps, at_start, length, covariance)
    offset = float(np.max(np.abs(start.values - base.angles[0, list(start.joints)])))
    deviation = np.max(np.abs(alone.mean - base.angles), axis=1)
    return offset, cd.rejoin_time(deviation, time, offset)


def reproduce_for_robot(model, options: ReadyOptions | None = None, steps: int | None = None,
                        covariance: str = "paper") -> ReadyResult:
    """Reproduce a gesture for a robot: constrained, timed, within its velocity and acceleration limits.

    Parameters
    ----------
    model : GestureModel
    options : ReadyOptions, optional
        Default: none, the plain reproduction (eq. 4-6) with its velocities and accelerations.
    steps : int, optional
        Output points (default the model's T).
    covariance : {"paper", "exact"}

    Returns
    -------
    ReadyResult

    Raises
    ------
    UsageError, InputError, DataError, NumericalError
    """
    from gesturecli import model as gm

    opts = options or ReadyOptions()
    duration = requested_duration(model, opts)
    jmap = None
    if opts.joint_map is not None:
        from gesturecli.robot.urdf import read_joint_map

        jmap = read_joint_map(opts.joint_map)
    pairs = constraints_of(model, opts, jmap, duration)
    constraints = [c for c, _ in pairs]
    length = cd.rejoin_length(opts.rejoin, model, duration) if opts.rejoin else cd.correlation_length(model)
    base = gm.reproduce(model, steps=steps, covariance=covariance)
    angles, cov, vel, acc, cond = _shaped(model, base, constraints, length, covariance)
    v_lim, a_lim = _limits(model, opts, jmap)
    limited = bool(np.isfinite(v_lim).any() or np.isfinite(a_lim).any())
    played = duration
    if limited and opts.retime:
        played = max(duration, ts.shortest_duration(vel, acc, model.steps, v_lim, a_lim))
    before = ts.joint_rates(model.joint_names, *ts.rates_in_seconds(vel, acc, model.steps, duration), v_lim, a_lim)
    velocities, accelerations = ts.rates_in_seconds(vel, acc, model.steps, played)
    time = ts.play_time(base.steps, model.steps, played)  # model.reproduce's time, bit for bit, at its duration
    traj = replace(base, time=time, velocities=velocities, accelerations=accelerations)
    if cond is not None:
        a = model.latent.projection
        traj = replace(traj, angles=angles, angle_covariances=cov, latent_mean=model.latent.project(angles),
                       latent_covariances=np.einsum("li,nij,mj->nlm", a, cov, a))
    reports = tuple(ConstraintReport(c.label, src, float(ts.play_time(c.step, model.steps, played)),
                                     cond.residuals[i], c.tolerance) for i, (c, src) in enumerate(pairs)
                    if c.order == 0)
    offset = rejoin = None
    if opts.start is not None:
        offset, rejoin = _rejoin(model, base, constraints, length, covariance, time)
        if not np.isfinite(rejoin):
            warnings.warn(f"the start posture's offset ({np.degrees(offset):.3g} deg) has not faded by the end "
                          "of the trajectory: give a shorter --rejoin", stacklevel=2)
    rates = ts.joint_rates(model.joint_names, velocities, accelerations, v_lim, a_lim)
    return ReadyResult(traj, reports, offset, rejoin, duration, before, rates, limited)
