"""The ten gestures: basketball officials' signals as keyframes of the 16 robot joints (paper 3.2).

Each gesture is a table of postures at normalised times (phases) from 0 to 1,
starting and ending with the arms hanging (every angle zero, the paper's
start posture). :func:`smooth_profile` interpolates the keyframes into a
smooth, human-like trajectory: a quintic Hermite segment between consecutive
keyframes, with shape-preserving (PCHIP) velocities at the keyframes, zero
accelerations there, and zero velocity at both ends, so the motion starts and
stops at rest with bell-shaped velocity profiles and never overshoots a
keyframe.

Angles follow the shared sign conventions (``docs/skeleton.md``): shoulder
flexion + raises the arm forward, abduction + raises it sideways (both
sides), rotation + is internal rotation, elbow flexion + bends the forearm,
wrist rotation + is pronation, hand + flexes the hand, head tilt + looks
down, waist yaw + turns the torso to its left.

Ranges stay inside :data:`JOINT_RANGES_DEG`, within the shipped robot's
joint limits (shoulder abduction 0 to 90 degrees: arms cross in front of
the body by internal rotation and elbow flexion, not by adduction). The two
middle angles of the paper's XYZ Cardan split (shoulder flexion, elbow
flexion) stay below 72 degrees with the demonstrations' +-10 % variation:
at 90 degrees the split has a gimbal lock, so motion-sensor recordings could
not be turned back into these angles. A hand goes above the head by a
raised upper arm and a bent elbow. Pure data and maths, no file I/O.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gesturecli.errors import DataError
from gesturecli.joints import ROBOT_JOINTS

#: Range of each joint in the gesture tables (degrees, min, max): human-plausible, inside the
#: shipped robot's joint limits (docs/robot.md), and for shoulder and elbow flexion below the
#: gimbal lock of the sensors' XYZ Cardan split (90 degrees).
JOINT_RANGES_DEG: dict[str, tuple[float, float]] = {
    "waist_yaw": (-40.0, 40.0),
    "head_pan": (-50.0, 50.0),
    "head_tilt": (-12.0, 35.0),
    "head_roll": (-12.0, 12.0),
    **{f"{s}_{j}": r for s in ("l", "r") for j, r in (
        ("shoulder_flexion", (-60.0, 72.0)),
        ("shoulder_abduction", (0.0, 85.0)),
        ("shoulder_rotation", (-70.0, 80.0)),
        ("elbow_flexion", (0.0, 72.0)),
        ("wrist_rotation", (-80.0, 80.0)),
        ("hand", (-25.0, 55.0)),
    )},
}

_ARM_DOFS = ("shoulder_flexion", "shoulder_abduction", "shoulder_rotation", "elbow_flexion",
             "wrist_rotation", "hand")


def arm(side: str, flex: float = 0.0, abd: float = 0.0, rot: float = 0.0, elbow: float = 0.0,
        wrist: float = 0.0, hand: float = 0.0) -> dict[str, float]:
    """One arm's posture in degrees, as ``{robot_joint: angle}`` (``side`` is ``"l"`` or ``"r"``)."""
    return dict(zip((f"{side}_{d}" for d in _ARM_DOFS), (flex, abd, rot, elbow, wrist, hand)))


def both(**kw: float) -> dict[str, float]:
    """The same posture for both arms (the conventions mirror left and right)."""
    return {**arm("l", **kw), **arm("r", **kw)}


def head(pan: float = 0.0, tilt: float = 0.0, roll: float = 0.0) -> dict[str, float]:
    """Head posture in degrees."""
    return {"head_pan": pan, "head_tilt": tilt, "head_roll": roll}


@dataclass(frozen=True)
class Gesture:
    """One gesture: keyframe postures at phases from 0 to 1.

    Attributes
    ----------
    number : int
        Gesture ID (1-10, the order of the paper's Table 1 and of the issue).
    name : str
        Short file-system name, e.g. ``"cancel-score"``.
    title : str
        The officials' signal.
    description : str
        What the body does.
    phases : ndarray, shape (K,)
        Keyframe phases, strictly increasing from 0 to 1.
    postures : ndarray, shape (K, 16)
        Joint angles at the keyframes, radians, :data:`~gesturecli.joints.ROBOT_JOINTS` order;
        the first and last rows are zero.
    """

    number: int
    name: str
    title: str
    description: str
    phases: np.ndarray
    postures: np.ndarray

    def angles(self, phase: np.ndarray) -> np.ndarray:
        """Joint angles (rad) at phases in [0, 1]: :func:`smooth_profile` of the keyframes.

        Parameters
        ----------
        phase : ndarray, shape (T,)

        Returns
        -------
        ndarray, shape (T, 16)
        """
        return smooth_profile(self.phases, self.postures, phase)

    @property
    def folder(self) -> str:
        """Folder of the gesture in the sample data: ``NN-name``, e.g. ``01-cancel-score``."""
        return f"{self.number:02d}-{self.name}"

    @property
    def moving_joints(self) -> tuple[str, ...]:
        """Joints whose angle changes by more than 2 degrees somewhere in the gesture."""
        span = np.ptp(self.postures, axis=0)
        return tuple(n for n, s in zip(ROBOT_JOINTS, span) if s > np.deg2rad(2.0))


def _gesture(number: int, name: str, title: str, description: str,
             keyframes: list[tuple[float, dict[str, float]]]) -> Gesture:
    """Build a :class:`Gesture` from ``(phase, {joint: degrees})`` keyframes, rest added at 0 and 1."""
    frames = [(0.0, {})] + keyframes + [(1.0, {})]
    phases = np.array([p for p, _ in frames])
    postures = np.zeros((len(frames), len(ROBOT_JOINTS)))
    for i, (_, posture) in enumerate(frames):
        for joint, deg in posture.items():
            postures[i, ROBOT_JOINTS.index(joint)] = np.deg2rad(deg)
    return Gesture(number, name, title, description, phases, postures)


def smooth_profile(knots: np.ndarray, values: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """Smooth interpolation of keyframes: quintic Hermite segments with PCHIP knot velocities.

    Between knots ``s_k`` and ``s_k+1`` (width ``h``, local time ``u`` in
    [0, 1]) each column is
    ``p_k H0(u) + h v_k H1(u) + h v_k+1 H2(u) + p_k+1 H3(u)`` with the quintic
    Hermite basis for zero end accelerations,
    ``H0 = 1 - 10u^3 + 15u^4 - 6u^5``, ``H1 = u - 6u^3 + 8u^4 - 3u^5``,
    ``H2 = -4u^3 + 7u^4 - 3u^5``, ``H3 = 10u^3 - 15u^4 + 6u^5``.
    The knot velocities ``v_k`` are those of the shape-preserving PCHIP
    interpolant (zero at a local extremum, so the curve does not overshoot
    the keyframes), set to zero at the first and last knots. The result is
    twice continuously differentiable with a minimum-jerk-like, bell-shaped
    velocity between rest postures.

    Parameters
    ----------
    knots : ndarray, shape (K,)
        Strictly increasing phases.
    values : ndarray, shape (K, n)
    phase : ndarray, shape (T,)
        Where to evaluate; clipped to ``[knots[0], knots[-1]]``.

    Returns
    -------
    ndarray, shape (T, n)
    """
    from scipy.interpolate import PchipInterpolator

    knots = np.asarray(knots, dtype=float)
    values = np.asarray(values, dtype=float)
    vel = PchipInterpolator(knots, values, axis=0).derivative()(knots)
    vel[0] = 0.0
    vel[-1] = 0.0
    s = np.clip(np.asarray(phase, dtype=float), knots[0], knots[-1])
    k = np.clip(np.searchsorted(knots, s, side="right") - 1, 0, len(knots) - 2)
    h = (knots[k + 1] - knots[k])[:, None]
    u = ((s - knots[k]) / h[:, 0])[:, None]
    u3, u4, u5 = u**3, u**4, u**5
    h0 = 1 - 10 * u3 + 15 * u4 - 6 * u5
    h1 = u - 6 * u3 + 8 * u4 - 3 * u5
    h2 = -4 * u3 + 7 * u4 - 3 * u5
    h3 = 10 * u3 - 15 * u4 + 6 * u5
    return values[k] * h0 + h * vel[k] * h1 + h * vel[k + 1] * h2 + values[k + 1] * h3


GESTURES: tuple[Gesture, ...] = (
    _gesture(1, "cancel-score", "Cancel score, cancel play",
             "both arms opened wide, then the forearms crossed once in front of the chest like "
             "scissors, opened again and lowered", [
                 (0.22, {**both(flex=45, abd=70, elbow=10, wrist=30), **head(tilt=8)}),
                 (0.46, {**arm("l", flex=60, abd=5, rot=55, elbow=55, wrist=30),
                         **arm("r", flex=55, abd=5, rot=55, elbow=62, wrist=30), **head(tilt=12)}),
                 (0.70, {**both(flex=45, abd=70, elbow=10, wrist=30), **head(tilt=8)}),
             ]),
    _gesture(2, "stop-clock-foul", "Stop clock for foul",
             "right fist clenched and raised above the shoulder, forearm up, while the left arm "
             "points forward-down at the offender", [
                 (0.35, {**arm("r", flex=10, abd=75, rot=-60, elbow=62, hand=45),
                         **arm("l", flex=45, abd=10, elbow=5), **head(pan=-10, tilt=-8)}),
                 (0.70, {**arm("r", flex=12, abd=72, rot=-62, elbow=65, hand=50),
                         **arm("l", flex=50, abd=5, elbow=5), **head(pan=-12, tilt=-5)}),
             ]),
    _gesture(3, "time-in", "Time-in",
             "right hand raised beside the head, then chopping down in front of the body", [
                 (0.30, {**arm("r", flex=62, abd=30, rot=-40, elbow=65), **head(tilt=-8, roll=5)}),
                 (0.55, {**arm("r", flex=55, abd=10, elbow=5), **head(tilt=10)}),
                 (0.75, {**arm("r", flex=35, abd=10, elbow=10), **head(tilt=5)}),
             ]),
    _gesture(4, "beckoning-in", "Beckoning-in (substitution)",
             "right forearm waving the player in from the elbow, twice, palm facing the body", [
                 (0.18, {**arm("r", flex=35, abd=35, rot=-30, elbow=28, wrist=-40, hand=15), **head(pan=-15)}),
                 (0.34, {**arm("r", flex=38, abd=35, rot=-30, elbow=62, wrist=-40, hand=45), **head(pan=-15)}),
                 (0.50, {**arm("r", flex=35, abd=35, rot=-30, elbow=25, wrist=-40, hand=15), **head(pan=-15)}),
                 (0.66, {**arm("r", flex=38, abd=35, rot=-30, elbow=62, wrist=-40, hand=45), **head(pan=-15)}),
                 (0.82, {**arm("r", flex=35, abd=35, rot=-30, elbow=28, wrist=-40, hand=15), **head(pan=-10)}),
             ]),
    _gesture(5, "illegal-dribble", "Illegal dribble",
             "both forearms forward, palms down, patting an imaginary ball with the hands "
             "alternately, twice each", [
                 (0.18, {**both(flex=30, abd=10, elbow=55, wrist=70, hand=20), **head(tilt=20)}),
                 (0.32, {**arm("l", flex=30, abd=10, elbow=65, wrist=70, hand=35),
                         **arm("r", flex=30, abd=10, elbow=40, wrist=70, hand=5), **head(tilt=22)}),
                 (0.46, {**arm("l", flex=30, abd=10, elbow=40, wrist=70, hand=5),
                         **arm("r", flex=30, abd=10, elbow=65, wrist=70, hand=35), **head(tilt=22)}),
                 (0.60, {**arm("l", flex=30, abd=10, elbow=65, wrist=70, hand=35),
                         **arm("r", flex=30, abd=10, elbow=40, wrist=70, hand=5), **head(tilt=22)}),
                 (0.74, {**arm("l", flex=30, abd=10, elbow=40, wrist=70, hand=5),
                         **arm("r", flex=30, abd=10, elbow=65, wrist=70, hand=35), **head(tilt=22)}),
                 (0.86, {**both(flex=28, abd=10, elbow=55, wrist=60, hand=20), **head(tilt=15)}),
             ]),
    _gesture(6, "carrying-ball", "Carrying the ball",
             "right forearm raised with the palm up, turned over by half a turn to palm down, "
             "then lowered", [
                 (0.25, {**arm("r", flex=40, abd=15, elbow=62, wrist=-60), **head(pan=-10, tilt=10)}),
                 (0.55, {**arm("r", flex=42, abd=18, elbow=60, wrist=70, hand=10), **head(pan=-10, tilt=10)}),
                 (0.72, {**arm("r", flex=38, abd=15, elbow=58, wrist=65, hand=10), **head(pan=-5, tilt=5)}),
             ]),
    _gesture(7, "ball-returned-backcourt", "Ball returned to backcourt",
             "right arm forward, the finger pointing, waving across the front of the body twice, "
             "the head and torso following", [
                 (0.20, {**arm("r", flex=60, abd=45, elbow=10), "waist_yaw": -8, **head(pan=-12)}),
                 (0.40, {**arm("r", flex=60, abd=0, rot=45, elbow=25), "waist_yaw": 8, **head(pan=10)}),
                 (0.60, {**arm("r", flex=60, abd=45, elbow=10), "waist_yaw": -8, **head(pan=-12)}),
                 (0.80, {**arm("r", flex=58, abd=0, rot=45, elbow=25), "waist_yaw": 8, **head(pan=10)}),
             ]),
    _gesture(8, "deliberate-foot-ball", "Deliberate foot ball",
             "torso turned slightly right, the right arm pointing down at the foot while the head "
             "looks at it", [
                 (0.35, {**arm("r", flex=25, abd=15, rot=20, wrist=40), "waist_yaw": -12,
                         **head(pan=-20, tilt=28)}),
                 (0.70, {**arm("r", flex=28, abd=12, rot=20, wrist=40), "waist_yaw": -15,
                         **head(pan=-20, tilt=30)}),
             ]),
    _gesture(9, "blocking", "Blocking",
             "both hands placed on the hips, elbows out, held, then lowered", [
                 (0.35, {**both(flex=-10, abd=45, rot=50, elbow=62, wrist=20, hand=10), **head(tilt=5)}),
                 (0.70, {**both(flex=-12, abd=45, rot=55, elbow=64, wrist=20, hand=10), **head(tilt=5)}),
             ]),
    _gesture(10, "excessive-swinging-elbows", "Excessive swinging of elbows",
             "both elbows raised sideways and swung back and forth with the torso, twice", [
                 (0.18, {**both(flex=10, abd=70, elbow=62)}),
                 (0.36, {**arm("l", flex=-15, abd=70, elbow=62), **arm("r", flex=35, abd=70, elbow=62),
                         "waist_yaw": 20, **head(pan=-15)}),
                 (0.54, {**arm("l", flex=35, abd=70, elbow=62), **arm("r", flex=-15, abd=70, elbow=62),
                         "waist_yaw": -20, **head(pan=15)}),
                 (0.72, {**arm("l", flex=-10, abd=70, elbow=62), **arm("r", flex=30, abd=70, elbow=62),
                         "waist_yaw": 15, **head(pan=-10)}),
                 (0.86, {**both(flex=10, abd=65, elbow=58)}),
             ]),
)

#: Gesture names in ID order.
GESTURE_NAMES: tuple[str, ...] = tuple(g.name for g in GESTURES)


def get_gesture(name_or_number: str | int) -> Gesture:
    """A gesture by name (``"time-in"``), ID (``3``, ``"3"``, ``"03"``) or folder (``"03-time-in"``).

    Raises
    ------
    DataError
        When there is no such gesture (the message lists them).
    """
    key = str(name_or_number).strip()
    for g in GESTURES:
        if key in (g.name, g.folder) or (key.isdigit() and int(key) == g.number):
            return g
    raise DataError(f"no gesture {name_or_number!r}; gestures: {', '.join(GESTURE_NAMES)}")
