"""Robot joint angles from a person's segment orientations, chain by chain (pure maths).

The person's calibrated segment orientations ``S_s`` (:mod:`gesturecli.ingest.joint_angles`:
identity at the neutral pose, arms hanging, in the heading frame) give each driven robot link
a target orientation ``T_L = H S_s H^T M_s Z_L`` (:func:`link_targets`): ``H`` the heading
frame's axes in the robot's root link (identity for a robot x forward, z up; PyBullet's
humanoid is y up), ``Z_L`` the link's orientation at the robot's zero pose, ``M_s`` the
shortest rotation from the segment's limb direction at the robot's zero to its direction at the
person's neutral pose (identity when the robot's zero pose is the neutral pose, as on the
shipped robot and the humanoid). The groups of joints
(:mod:`.chains`) are then solved from the root outwards, each against the links the robot has
already reached:

* three revolute joints (a shoulder, a neck): the group's rotation is split into the joints'
  own axes (:func:`split_three`, Davenport angles); of the two equivalent solutions the one
  inside the joint limits is kept (:func:`pick_in_limits`). When the next segment hangs on a
  one-joint hinge (an elbow), the link's twist about its limb is first chosen so that the hinge
  can reach the next segment's direction (:func:`hinge_reaching_twist`): the limb directions are
  exact (for motion sensors, where the hinge's plane differs from the segment's twist by more
  than their noise), and the twist the person's segment had (a carrying angle) is what is dropped;
* one revolute joint (an elbow, a forearm rotation, a waist): the angle about its axis that best
  takes the link's frame onto its target, its limb first (:func:`best_angle_about_axis`).

The trunk (a group hanging on the root, not a hip whose twist is turned for the knee) may have
fewer joints than the person's chest has
freedoms (the shipped robot's waist only turns about z): the targets of the links hanging on it
are turned with what it could not follow, so the limbs keep their posture relative to the chest.

What the robot could not follow is measured afterwards (:func:`dropped_rotation`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from gesturecli.retarget.chains import Group, RobotChains

#: Weight of a limb direction against a frame axis (weight 1) in :func:`best_angle_about_axis`:
#: the limb wins unless it lies along the axis.
LIMB_WEIGHT = 1e4
#: A motion sensor's orientation error (rad), 1.5 deg: the noise of a segment's twist, which
#: :func:`hinge_reaching_twist` weighs a hinge's plane against.
SENSOR_NOISE = float(np.deg2rad(1.5))
#: The noise (rad) of one limb's direction seen from the next (two sensors and their
#: calibrations), 3 deg: what makes the plane of a slightly bent limb uncertain.
DIRECTION_NOISE = float(np.deg2rad(3.0))
#: How many noise widths the hinge's twist must differ from the segment's to be taken (3).
TWIST_SIGNIFICANCE = 3.0
#: A bend (rad) below which two limbs count as in line, their plane the sensors' noise (10 deg):
#: two motion sensors on a hanging arm read bends of up to 5 deg.
STRAIGHT_BEND = float(np.deg2rad(10.0))
#: A three-joint group whose middle angle is this close to +-90 deg (rad) is at gimbal lock (5 deg).
GIMBAL_MARGIN = float(np.deg2rad(5.0))


def angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The angle between two directions, ``atan2(|a x b|, a . b)`` (accurate near 0 and pi).

    Parameters
    ----------
    a, b : ndarray, shape (..., 3)

    Returns
    -------
    ndarray, shape (...)
        Radians in [0, pi].
    """
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))


def axis_rotation(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rodrigues' rotation matrices ``R(n, q) = I + sin q [n]x + (1 - cos q) [n]x^2``.

    Parameters
    ----------
    axis : ndarray, shape (3,) or (T, 3)
        Unit axes.
    angle : ndarray, shape (T,)

    Returns
    -------
    ndarray, shape (T, 3, 3)
    """
    n = np.asarray(axis, dtype=float)
    if n.ndim == 1:  # one axis for every frame (a joint's): [n]x and its square made once
        k = np.array([[0.0, -n[2], n[1]], [n[2], 0.0, -n[0]], [-n[1], n[0], 0.0]])
    else:
        k = np.zeros((n.shape[0], 3, 3))
        k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -n[:, 2], n[:, 1], -n[:, 0]
        k = k - np.transpose(k, (0, 2, 1))
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def best_angle_about_axis(axis: np.ndarray, u: np.ndarray, v: np.ndarray, weights) -> np.ndarray:
    """Wahba's problem for rotations about one axis: the ``q`` maximising ``sum w_i v_i . R(n, q) u_i``.

    With ``R(n, q) u = u cos q + (n x u) sin q + n (n . u)(1 - cos q)`` the sum is
    ``A cos q + B sin q + C``, largest at ``q = atan2(B, A)``,
    ``A = sum w_i (u_i . v_i - (n . u_i)(n . v_i))``, ``B = sum w_i v_i . (n x u_i)``.

    Parameters
    ----------
    axis : ndarray, shape (3,) or (T, 3)
        Unit axis ``n``.
    u, v : ndarray, shape (T, k, 3)
        Vectors to turn, and where they should go.
    weights : sequence of float, length k

    Returns
    -------
    ndarray, shape (T,)
        Radians in (-pi, pi].
    """
    n = np.broadcast_to(np.asarray(axis, dtype=float), (u.shape[0], 3))[:, None, :]
    w = np.asarray(weights, dtype=float)
    a = np.sum(u * v, axis=-1) - np.sum(n * u, axis=-1) * np.sum(n * v, axis=-1)
    b = np.sum(v * np.cross(n, u), axis=-1)
    return np.arctan2(b @ w, a @ w)


def shortest_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit direction ``a`` onto ``b`` (identity when either is zero).

    Parameters
    ----------
    a, b : ndarray, shape (3,)

    Returns
    -------
    ndarray, shape (3, 3)
        Read-only: kept for the next call with the same directions (each window of a recording
        asks for the same limbs).
    """
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return _shortest_rotation(a.tobytes(), b.tobytes())


@lru_cache(maxsize=256)
def _shortest_rotation(a: bytes, b: bytes) -> np.ndarray:
    """:func:`shortest_rotation` of two directions given by their float64 bytes (exact keys)."""
    from scipy.spatial.transform import Rotation

    a, b = np.frombuffer(a, dtype=np.float64), np.frombuffer(b, dtype=np.float64)
    if not (np.linalg.norm(a) > 0 and np.linalg.norm(b) > 0):
        out = np.eye(3)
    else:
        rot, _ = Rotation.align_vectors(b[None, :], a[None, :])
        out = rot.as_matrix()
    out.flags.writeable = False
    return out


def split_three(rotation: np.ndarray, axes: np.ndarray, blocks: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """The two solutions ``q`` of ``R(b_1, q_1) R(b_2, q_2) R(b_3, q_3) = rotation``.

    Davenport angles (scipy ``Rotation.as_davenport``, intrinsic), for axes with ``b_2``
    square to ``b_1`` and ``b_3``: the first has ``q_2`` within +-90 deg of the middle, the
    second is ``(q_1 + pi, pi - q_2, q_3 + pi)`` about the same axes (the other way round for
    a left-handed set, as scipy gives it), both the same rotation; which way is settled on each
    block's first frame.

    Parameters
    ----------
    rotation : ndarray, shape (T, 3, 3)
        ``blocks`` series of ``T / blocks`` frames one after the other (split in one call to scipy).
    axes : ndarray, shape (3, 3)
        Rows ``b_1, b_2, b_3`` (unit).
    blocks : int
        How many series ``rotation`` holds (default one).

    Returns
    -------
    first, second : ndarray, shape (T, 3)
        Radians.
    """
    import warnings

    from scipy.spatial.transform import Rotation

    rot = Rotation.from_matrix(rotation)
    with warnings.catch_warnings():  # gimbal lock: reported by the caller from the middle angle
        warnings.simplefilter("ignore", UserWarning)
        first = np.atleast_2d(rot.as_davenport(axes, "intrinsic"))
    second = first + np.array([np.pi, 0.0, np.pi])
    second[:, 1] = np.pi - first[:, 1]
    size = rotation.shape[0] // blocks
    starts = np.arange(blocks) * size
    back = Rotation.from_davenport(axes, "intrinsic", second[starts]).as_matrix()
    for b, start in enumerate(starts):
        if not np.allclose(back[b:b + 1], rotation[start:start + 1], atol=1e-6):
            second[start:start + size, 1] = -np.pi - first[start:start + size, 1]
    return first, second


def wrap_to_limits(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Angles moved by whole turns into the turn centred on the middle of their limits.

    Parameters
    ----------
    q : ndarray, shape (T, n)
    lower, upper : ndarray, shape (n,)
        Radians; infinite limits centre the turn on 0.

    Returns
    -------
    ndarray, shape (T, n)
    """
    finite = np.isfinite(lower) & np.isfinite(upper)
    centre = (np.where(finite, lower, 0.0) + np.where(finite, upper, 0.0)) / 2.0  # no inf - inf
    return centre + (q - centre + np.pi) % (2.0 * np.pi) - np.pi


def limit_excess(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """How far (rad) each frame's angles are past their limits, summed over the joints.

    Returns
    -------
    ndarray, shape (T,)
    """
    q = wrap_to_limits(q, lower, upper)
    return np.sum(np.maximum(lower - q, 0.0) + np.maximum(q - upper, 0.0), axis=1)


def pick_in_limits(first: np.ndarray, second: np.ndarray, lower, upper) -> np.ndarray:
    """Per frame, ``second`` where it is less past the limits than ``first``, else ``first``.

    Returns
    -------
    ndarray, shape (T, n)
    """
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    better = limit_excess(second, lower, upper) < limit_excess(first, lower, upper) - 1e-9
    return np.where(better[:, None], second, first)


def group_rotation(group: Group, q: np.ndarray) -> np.ndarray:
    """The group's rotation ``F R(b_1, q_1) ... R(b_n, q_n)`` (forward kinematics), shape (T, 3, 3)."""
    out = np.broadcast_to(group.fixed, (q.shape[0], 3, 3)).copy()
    for k in range(group.axes.shape[0]):
        out = out @ axis_rotation(group.axes[k], q[:, k])
    return out


def _frame_vectors(rel: np.ndarray, limb: np.ndarray, axis: np.ndarray) -> tuple[np.ndarray, np.ndarray, list]:
    """``u`` (the link's limb and axes) and ``v`` (where ``rel`` takes them) for one-axis Wahba.

    The limb weighs :data:`LIMB_WEIGHT` when it is more square to the axis than along it (a
    hinge: its direction first), else nothing (a twist: the frame decides; a limb nearly along
    the axis, such as a trunk leaning on a waist that turns about z, is not chased round).
    """
    basis = np.vstack([limb, np.eye(3)])
    u = np.broadcast_to(basis, (rel.shape[0], 4, 3))
    v = np.einsum("tij,kj->tki", rel, basis)
    square = np.linalg.norm(np.cross(limb, axis)) > np.sqrt(0.5)
    return u, v, [LIMB_WEIGHT if square else 0.0, 1.0, 1.0, 1.0]


def solve_one(group: Group, rel: np.ndarray) -> np.ndarray:
    """A one-joint group's angle for a wanted group rotation ``rel`` (T, 3, 3): ``R(b, q) ~ F^T rel``.

    Returns
    -------
    ndarray, shape (T, 1)
    """
    local = np.einsum("ji,tjk->tik", group.fixed, rel)
    u, v, w = _frame_vectors(local, group.limb, group.axes[0])
    return best_angle_about_axis(group.axes[0], u, v, w)[:, None]


def hinge_reaching_twist(target: np.ndarray, limb: np.ndarray, hinge: np.ndarray,
                         next_direction: np.ndarray, sign: float, noisy: bool = False) -> np.ndarray:
    """The target turned about its limb so that a hinge on it can reach the next limb's direction.

    The link keeps its limb direction ``d = T a`` exactly and turns about ``d``. The turn
    ``psi_h`` that puts its hinge axis ``T k`` on ``sign * d x d_next``
    (:func:`best_angle_about_axis`) lets a hinge square to both limbs bend one onto the other:
    ``psi_h`` is the difference between the hinge plane's twist and the segment's own. The turn
    taken is ``psi = psi_h w / (1 + w)``, with ``b = (s / sin STRAIGHT_BEND)^16`` (``s = |d x
    d_next|``, the sine of the bend):

    * motion capture (``noisy`` false: segments fitted to a body model, MVNX, BVH, segment CSV):
      ``w = b``, the hinge's plane once the limb bends more than :data:`STRAIGHT_BEND` (the
      plane of limbs nearly in line is noise): the next limb's direction is exact (below 0.1 deg
      from a 12-degree bend);
    * motion sensors (``noisy``: each segment's own sensor, with its drift): the plane's twist is
      known to ``sigma_d / s`` (:data:`DIRECTION_NOISE`), the segment's to ``sigma``
      (:data:`SENSOR_NOISE`), and ``w = (z / TWIST_SIGNIFICANCE)^8 b / (1 + b)``,
      ``z = |psi_h| / sqrt((sigma_d / s)^2 + sigma^2)``: the segment's twist while the two agree
      within the sensors' noise, the hinge's plane when they clearly differ (a carrying angle).
      The next limb's direction is then within :func:`twist_band_bound` of the person's.

    Parameters
    ----------
    target : ndarray, shape (T, 3, 3)
        The link's target orientation ``T``.
    limb, hinge : ndarray, shape (3,)
        The link's limb direction ``a`` and the hinge axis ``k``, in the link's frame.
    next_direction : ndarray, shape (T, 3)
        The next segment's limb direction.
    sign : float
        +1 or -1: which way the hinge bends.
    noisy : bool
        The segments are motion sensors' (see above).

    Returns
    -------
    ndarray, shape (T, 3, 3)
    """
    d = target @ limb
    normal = sign * np.cross(d, next_direction)
    s = np.linalg.norm(normal, axis=1)
    psi = best_angle_about_axis(d, (target @ hinge)[:, None, :], normal[:, None, :], [1.0])
    bent = (s / np.sin(STRAIGHT_BEND)) ** 16
    w = bent
    if noisy:
        spread = np.sqrt(SENSOR_NOISE ** 2 + (DIRECTION_NOISE / np.maximum(s, 1e-12)) ** 2)
        w = (np.abs(psi) / spread / TWIST_SIGNIFICANCE) ** 8 * bent / (1.0 + bent)
    return axis_rotation(d, psi * w / (1.0 + w)) @ target


def twist_band_bound() -> float:
    """The most (rad) :func:`hinge_reaching_twist` leaves the next limb's direction off, for motion sensors.

    ``2 s sin(psi_h / (2 (1 + w)))`` is at most ``max_x x / (1 + x^8)`` (0.686, at
    ``x = 7^(-1/8)``) times ``TWIST_SIGNIFICANCE * sqrt(sigma_d^2 + sigma^2 s^2)``, ``s <= 1``:
    6.9 deg.
    It is reached only by a twist differing from the hinge plane's by about the noise; a clear
    difference (a carrying angle) is followed to below 0.1 deg.
    """
    x = 7.0 ** (-1.0 / 8.0)
    return float(x / (1.0 + x ** 8) * TWIST_SIGNIFICANCE * np.hypot(DIRECTION_NOISE, SENSOR_NOISE))


@dataclass(frozen=True)
class Retargeted:
    """A robot's joint angles from a person's segments, and what the robot could not follow.

    Attributes
    ----------
    angles : ndarray, shape (T, n)
        Radians, columns ``joint_names``, as the person moved (not clamped), unwrapped over time.
    joint_names : tuple of str
    dropped : dict of str to ndarray (T,)
        Segment -> the angle (rad) between its last driven link's orientation and that link's
        target, each frame: what the robot could not follow. Empty when only its RMS is kept.
    gimbal_frames : dict of str to int
        Segment -> frames where its three-joint group is near gimbal lock (middle angle +-90 deg).
    links : dict of str to ndarray (T, 3, 3)
        Each driven link's orientation in the root frame, as the robot reaches it.
    noisy : bool
        Solved as motion sensors' segments (:func:`hinge_reaching_twist`).
    dropped_rms : dict of str to float, optional
        Segment -> the RMS over frames of ``dropped``, when it was summed a window at a time
        instead of kept per frame (:func:`~gesturecli.retarget.stage.retarget_on_clock`).
    """

    angles: np.ndarray
    joint_names: tuple[str, ...]
    dropped: dict = field(default_factory=dict)
    gimbal_frames: dict = field(default_factory=dict)
    links: dict = field(default_factory=dict)
    noisy: bool = False
    dropped_rms: dict | None = None


def link_targets(orientations: dict, chains: RobotChains, neutral_axes: dict) -> dict[str, np.ndarray]:
    """Each driven link's target ``T_L = H S_s H^T M_s Z_L`` from the segments' orientations.

    ``H`` (``chains.heading``) takes the heading frame into the root link's (identity for a robot
    x forward, z up); ``M_s`` the shortest rotation from the limb's zero direction to ``H n_s``.

    Parameters
    ----------
    orientations : dict of str to ndarray (T, 3, 3)
        Segment -> calibrated orientation ``S_s`` (heading frame).
    chains : RobotChains
    neutral_axes : dict of str to ndarray (3,)
        Segment -> its limb direction at the person's neutral pose (heading frame).

    Returns
    -------
    dict of str to ndarray (T, 3, 3)
    """
    h = chains.heading
    out = {}
    for g in chains.groups:
        neutral = h @ np.asarray(neutral_axes.get(g.segment, np.zeros(3)), dtype=float)
        m = shortest_rotation(chains.limbs[g.segment], neutral)
        out[g.link] = h @ orientations[g.segment] @ h.T @ m @ g.zero
    return out


def _solve_three(chains, group, parent, target, targets, noisy) -> tuple[np.ndarray, np.ndarray]:
    """A three-joint group's angles (T, 3) and the link's orientation they reach (T, 3, 3).

    With a hinge below, the two twists of :func:`hinge_reaching_twist` (its two bending
    directions) are solved stacked, as one series of 2T frames, and each frame keeps the one
    whose angles, the hinge's included, are less past their limits.
    """
    lower = np.array([j.lower for j in group.joints])
    upper = np.array([j.upper for j in group.joints])
    hinge = chains.hinges[group.link]
    if hinge is None:
        rel = np.einsum("ji,tjk->tik", group.fixed, np.einsum("tji,tjk->tik", parent, target))
        q = pick_in_limits(*split_three(rel, group.axes), lower, upper)
        return q, parent @ group_rotation(group, q)
    n = target.shape[0]
    after = hinge.fixed @ hinge.axes[0]  # the hinge axis in the link's frame
    next_direction = targets[hinge.link] @ hinge.limb
    wanted = np.concatenate([hinge_reaching_twist(target, group.limb, after, next_direction, sign, noisy)
                             for sign in (1.0, -1.0)])
    parents = np.concatenate([parent, parent])
    rel = np.einsum("ji,tjk->tik", group.fixed, np.einsum("tji,tjk->tik", parents, wanted))
    q = pick_in_limits(*split_three(rel, group.axes, blocks=2), lower, upper)
    reached = parents @ group_rotation(group, q)
    hq = solve_one(hinge, np.einsum("tji,tjk->tik", reached, np.concatenate([targets[hinge.link]] * 2)))
    excess = limit_excess(np.hstack([q, hq]), np.append(lower, hinge.joints[0].lower),
                          np.append(upper, hinge.joints[0].upper))
    better = excess[n:] < excess[:n] - 1e-9
    return (np.where(better[:, None], q[n:], q[:n]),
            np.where(better[:, None, None], reached[n:], reached[:n]))


def retarget(orientations: dict, chains: RobotChains, neutral_axes: dict, noisy: bool = False) -> Retargeted:
    """Robot joint angles that put the robot's links on the person's segments.

    Parameters
    ----------
    orientations : dict of str to ndarray (T, 3, 3)
        Segment -> calibrated orientation (heading frame, identity at the neutral pose).
    chains : RobotChains
    neutral_axes : dict of str to ndarray (3,)
        See :func:`link_targets`.
    noisy : bool
        The segments are motion sensors' (:func:`hinge_reaching_twist`); default motion capture.

    Returns
    -------
    Retargeted
    """
    targets = link_targets(orientations, chains, neutral_axes)
    n = next(iter(targets.values())).shape[0]
    reached = {chains.root: np.broadcast_to(np.eye(3), (n, 3, 3))}
    columns, dropped, gimbal = {}, {}, {}
    for group in chains.groups:
        parent = reached[group.parent]
        target = targets[group.link]
        if len(group.joints) == 3:
            q, reached[group.link] = _solve_three(chains, group, parent, target, targets, noisy)
            locked = int(np.sum(np.abs(np.abs(wrap_to_limits(q[:, 1:2], np.zeros(1), np.zeros(1))[:, 0])
                                       - np.pi / 2) < GIMBAL_MARGIN))
            if locked:
                gimbal[group.segment] = locked
        else:  # one joint or none (checked by chains.build_chains: no other size)
            q = (solve_one(group, np.einsum("tji,tjk->tik", parent, target)) if group.joints
                 else np.zeros((n, 0)))
            reached[group.link] = parent @ group_rotation(group, q)
        dropped[group.segment] = angle_between_rotations(reached[group.link], target)  # the last link wins
        if group.parent == chains.root and chains.hinges[group.link] is None:
            # the trunk (not a hip: its twist is turned for the knee on purpose): what it could not
            # follow, the limbs hanging on it follow
            _rebase(chains, group.link, reached[group.link] @ np.transpose(target, (0, 2, 1)), targets)
        for k, name in enumerate(group.names):
            columns[name] = q[:, k]
    names, limits = chains.joint_names, chains.limits()
    lower = np.array([limits[j][0] for j in names])
    upper = np.array([limits[j][1] for j in names])
    angles = wrap_to_limits(np.column_stack([columns[j] for j in names]), lower, upper)
    angles = np.unwrap(angles, axis=0) if n > 1 else angles
    links = {k: v for k, v in reached.items() if k != chains.root}
    return Retargeted(angles=angles, joint_names=names, dropped=dropped, gimbal_frames=gimbal, links=links,
                      noisy=noisy)


def _rebase(chains: RobotChains, link: str, turn: np.ndarray, targets: dict) -> None:
    """Turn the targets of the links below ``link`` by ``turn`` (T, 3, 3): the limbs keep their
    posture relative to the trunk the robot reached, not to the one the person had."""
    parent = {g.link: g.parent for g in chains.groups}
    for g in chains.groups:
        up = g.parent
        while up in parent and up != link:
            up = parent[up]
        if up == link:
            targets[g.link] = turn @ targets[g.link]


def angle_between_rotations(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The angle of ``a^T b``: ``arccos((trace - 1) / 2)``, clipped, shape (T,)."""
    trace = np.einsum("tji,tji->t", a, b)
    return np.arccos(np.clip((trace - 1.0) / 2.0, -1.0, 1.0))


def dropped_rotation(result: Retargeted) -> dict[str, float]:
    """RMS (rad) over frames of what the robot could not follow of each segment."""
    if result.dropped_rms is not None:
        return dict(result.dropped_rms)
    return {link: float(np.sqrt(np.mean(np.square(err)))) for link, err in result.dropped.items()}


def frames_past_limits(angles: np.ndarray, names, limits: dict) -> dict[str, dict[str, int]]:
    """Per joint, the frames below its lower and above its upper limit (joints with some only).

    Parameters
    ----------
    angles : ndarray, shape (T, n)
    names : sequence of str, length n
    limits : dict of str to (float, float)

    Returns
    -------
    dict of str to dict {"below": int, "above": int}
    """
    out = {}
    for k, name in enumerate(names):
        lo, hi = limits.get(name, (-np.inf, np.inf))
        q = wrap_to_limits(angles[:, k:k + 1], np.array([lo]), np.array([hi]))[:, 0]
        below, above = int(np.sum(q < lo - 1e-9)), int(np.sum(q > hi + 1e-9))
        if below or above:
            out[name] = {"below": below, "above": above}
    return out
