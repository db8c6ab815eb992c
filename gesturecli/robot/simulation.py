"""Joint limits and forward kinematics: clamping (pure numpy) and a PyBullet ``DIRECT`` simulation.

:func:`clamp_to_limits` is plain numpy. :class:`Simulation` wraps one PyBullet client without a
display (``DIRECT``), loads one or more copies of a URDF with a fixed base, sets postures by joint
name (``resetJointState``: kinematic playback, no dynamics are stepped) and returns link
positions by forward kinematics (``getLinkState(computeForwardKinematics=True)``).
"""

from __future__ import annotations

import contextlib
import os
import re
import sys
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gesturecli.errors import DataError, InputError
from gesturecli.robot.chain import spherical_names, spherical_rotation


@dataclass(frozen=True)
class ClampedJoint:
    """A joint whose angles left its limits.

    Attributes
    ----------
    name : str
    lower, upper : float
        Its limits, radians.
    share : float
        Share of the frames (0..1) where it was clamped.
    max_excess : float
        Largest distance beyond a limit, radians.
    """

    name: str
    lower: float
    upper: float
    share: float
    max_excess: float


def clamp_to_limits(angles: np.ndarray, names, limits: dict[str, tuple[float, float]],
                    tolerance: float = 0.0) -> tuple[np.ndarray, tuple[ClampedJoint, ...]]:
    """Clamp joint angles into the robot's limits and say which joints were clamped how often.

    Parameters
    ----------
    angles : ndarray, shape (T, n)
        Radians.
    names : sequence of str, length n
    limits : dict
        Joint name -> (lower, upper); joints without an entry are left as they are.
    tolerance : float
        The report counts a frame as clamped when the angle was more than ``tolerance`` rad
        beyond a limit (all angles are clamped regardless), so that sensor noise around a limit
        at rest (an arm hanging at 0 abduction) is not reported.

    Returns
    -------
    clamped : ndarray, shape (T, n)
    report : tuple of ClampedJoint
        Only the joints clamped (by more than ``tolerance``) in at least one frame, most often
        clamped first.
    """
    a = np.asarray(angles, dtype=float)
    if a.ndim != 2 or a.shape[1] != len(names):
        raise DataError(f"angles of shape {a.shape} do not match {len(names)} joint names")
    lo = np.array([limits.get(n, (-np.inf, np.inf))[0] for n in names], dtype=float)
    hi = np.array([limits.get(n, (-np.inf, np.inf))[1] for n in names], dtype=float)
    clamped = np.clip(a, lo, hi)
    excess = np.abs(a - clamped)
    hit = excess > tolerance
    report = [
        ClampedJoint(str(n), float(lo[j]), float(hi[j]), float(hit[:, j].mean()), float(excess[:, j].max()))
        for j, n in enumerate(names) if hit[:, j].any()
    ]
    report.sort(key=lambda c: (-c.share, c.name))
    return clamped, tuple(report)


class CapturedOutput:
    """What C code wrote to the captured file descriptors (``text``, filled when the capture ends)."""

    text: str = ""


@contextlib.contextmanager
def captured_c_output(fds: tuple[int, ...] = (1,)) -> Iterator[CapturedOutput]:
    """Send C-level writes to file descriptors ``fds`` (default standard output) into a temporary
    file for the duration of the block (``os.dup2``), restore them and keep the text.

    PyBullet's ``b3Warning``/``b3Error`` lines are printed by C on standard output, where they
    would corrupt a piped output; Python's own buffered output is flushed before and after.
    """
    import tempfile

    captured = CapturedOutput()
    saved = []
    with tempfile.TemporaryFile() as sink:
        try:
            for stream in (sys.stdout, sys.stderr):
                with contextlib.suppress(AttributeError, OSError, ValueError):
                    stream.flush()
            for fd in fds:
                with contextlib.suppress(OSError):  # a closed descriptor: nothing to capture
                    saved.append((fd, os.dup(fd)))
            for fd, _ in saved:
                os.dup2(sink.fileno(), fd)
            yield captured
        finally:
            with contextlib.suppress(Exception):  # flush C stdio while the fds still go to the sink
                import ctypes

                ctypes.CDLL(None).fflush(None)
            for fd, copy in saved:
                os.dup2(copy, fd)
                os.close(copy)
            sink.seek(0)
            captured.text = sink.read().decode("utf-8", "replace")


#: PyBullet messages not worth a warning: defaults it applies that do not change kinematic playback.
HARMLESS_PYBULLET = ("No inertial data for link", "urdfdom: no axis element")
_B3 = re.compile(r"b3(Warning|Error)\[([^\]]*?),(\d+)\]:\s*")


def pybullet_messages(text: str) -> list[str]:
    """The distinct ``b3Warning``/``b3Error`` messages in PyBullet's captured output, harmless ones
    (:data:`HARMLESS_PYBULLET`) left out, each on one line and at most 200 characters.

    PyBullet prints a message and its subject (a link's name) as two messages from consecutive
    source lines: they are joined (``No inertial data for link ...: base``).
    """
    parts = _B3.split(text)
    merged: list[list[str]] = []  # [kind, where, line, message]
    for kind, where, line, message in zip(parts[1::4], parts[2::4], parts[3::4], parts[4::4]):
        message = " ".join(message.split())
        last = merged[-1] if merged else None
        if last is not None and last[0] == kind and last[1] == where and int(line) == int(last[2]) + 1:
            last[2], last[3] = line, f"{last[3]}: {message}"
        else:
            merged.append([kind, where, line, message])
    out: list[str] = []
    for kind, _, _, message in merged:
        text = f"{kind.lower()}: {message[:200]}"
        if message and not message.startswith(HARMLESS_PYBULLET) and text not in out:
            out.append(text)
    return out


@contextlib.contextmanager
def pybullet_output(what: str) -> Iterator[None]:
    """Run PyBullet calls with their standard output captured (:func:`captured_c_output`); what
    matters of it (:func:`pybullet_messages`) becomes warnings on standard error, at most 5."""
    captured = CapturedOutput()
    try:
        with captured_c_output() as captured:
            yield
    finally:  # a failed load too: its messages say why
        _warn_pybullet(pybullet_messages(captured.text), what)


def _warn_pybullet(messages: list[str], what: str) -> None:
    """Each message as a warning naming ``what`` PyBullet was doing, the first five only."""
    for message in messages[:5]:
        warnings.warn(f"PyBullet {message} ({what})", stacklevel=4)
    if len(messages) > 5:
        warnings.warn(f"PyBullet printed {len(messages) - 5} more messages ({what})", stacklevel=4)


def pybullet():
    """The pybullet module, imported on first use without its stdout banner."""
    if "pybullet" in sys.modules:
        return sys.modules["pybullet"]
    with captured_c_output((1, 2)):  # its build time, on standard error
        import pybullet as pb
    return pb


#: Signed axes a robot's base may have pointing up (``render --up``).
UP_AXES = {"+x": (1.0, 0.0, 0.0), "-x": (-1.0, 0.0, 0.0), "+y": (0.0, 1.0, 0.0), "-y": (0.0, -1.0, 0.0),
           "+z": (0.0, 0.0, 1.0), "-z": (0.0, 0.0, -1.0)}


def base_turn(up) -> np.ndarray:
    """The turn standing a robot up: the shortest rotation taking its base axis ``up`` onto world +z.

    About the axis ``up x z`` by the angle between them (about x when ``up`` is -z); for a
    y-up robot (PyBullet's humanoid) +90 deg about x, so its x (forward) stays x.

    Parameters
    ----------
    up : array_like, shape (3,)
        Unit axis of the robot's base frame.

    Returns
    -------
    ndarray, shape (4,)
        Quaternion ``(x, y, z, w)`` (PyBullet's order).
    """
    from scipy.spatial.transform import Rotation

    u = np.asarray(up, dtype=float)
    axis = np.cross(u, [0.0, 0.0, 1.0])
    if np.linalg.norm(axis) < 1e-12:
        axis = np.array([1.0, 0.0, 0.0])
    angle = float(np.arctan2(np.linalg.norm(np.cross(u, [0.0, 0.0, 1.0])), u[2]))
    return Rotation.from_rotvec(angle * axis / np.linalg.norm(axis)).as_quat()


class Simulation:
    """A headless PyBullet world holding one or more copies of a robot (fixed base).

    Parameters
    ----------
    urdf : str or Path
        The robot's URDF (a real file).
    base_positions : sequence of (x, y, z), optional
        Where each copy stands; default one robot at the origin. Copies share joint and link
        names.
    up : (x, y, z), optional
        The base frame's axis pointing up: each copy is turned by :func:`base_turn` so that it
        points to the world's z (default z: no turn).

    Raises
    ------
    InputError
        If PyBullet cannot load the URDF.

    Notes
    -----
    Use as a context manager, or call :meth:`close`; each instance owns its own client, so
    several can coexist.
    """

    def __init__(self, urdf: str | Path, base_positions=((0.0, 0.0, 0.0),), up=(0.0, 0.0, 1.0)) -> None:
        from gesturecli.robot.urdf import read_urdf

        read_urdf(urdf)  # refuses what PyBullet would crash or hang on (robot/urdfcheck.py)
        pb = pybullet()
        self._pb = pb
        self.client = pb.connect(pb.DIRECT)
        self.base_positions = [tuple(float(v) for v in b) for b in base_positions]
        try:
            with pybullet_output(f"loading {urdf}"):
                self.bodies = [
                    pb.loadURDF(str(urdf), basePosition=b, baseOrientation=list(base_turn(up)),
                                useFixedBase=True, physicsClientId=self.client)
                    for b in self.base_positions[:1]
                ]
            with captured_c_output():  # the same messages again for each copy
                self.bodies += [
                    pb.loadURDF(str(urdf), basePosition=b, baseOrientation=list(base_turn(up)),
                                useFixedBase=True, physicsClientId=self.client)
                    for b in self.base_positions[1:]
                ]
        except pb.error as exc:
            self.close()
            raise InputError(f"PyBullet cannot load URDF {urdf}: {exc}") from exc
        self.joint_index: dict[str, int] = {}
        self._sphere_part: dict[str, int] = {}
        self.link_index: dict[str, int] = {}
        body = self.bodies[0]
        for j in range(pb.getNumJoints(body, physicsClientId=self.client)):
            info = pb.getJointInfo(body, j, physicsClientId=self.client)
            self.link_index[info[12].decode()] = j
            if info[2] in (pb.JOINT_REVOLUTE, pb.JOINT_PRISMATIC):
                self.joint_index[info[1].decode()] = j
            elif info[2] == pb.JOINT_SPHERICAL:  # three columns (robot.chain.spherical_names)
                for k, part in enumerate(spherical_names(info[1].decode())):
                    self.joint_index[part] = j
                    self._sphere_part[part] = k
        base_name = pb.getBodyInfo(body, physicsClientId=self.client)[0].decode()
        self.link_index.setdefault(base_name, -1)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The movable joints, in the URDF's order."""
        return tuple(self.joint_index)

    def close(self) -> None:
        """Disconnect the client (idempotent)."""
        if getattr(self, "client", None) is not None:
            with contextlib.suppress(Exception):
                self._pb.disconnect(physicsClientId=self.client)
            self.client = None

    def __enter__(self) -> Simulation:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def set_posture(self, values: np.ndarray, names=None, robot: int = 0) -> None:
        """Set joint positions (rad) by name; ``names`` defaults to :attr:`joint_names`.

        A spherical joint's columns (``J_z``, ``J_x``, ``J_y``; those not given are 0) turn it by
        :func:`~gesturecli.robot.chain.spherical_rotation` (``resetJointStateMultiDof``).
        """
        names = self.joint_names if names is None else names
        body = self.bodies[robot]
        spheres: dict[int, np.ndarray] = {}
        for name, value in zip(names, np.asarray(values, dtype=float)):
            index = self.joint_index[name]
            if name in self._sphere_part:
                spheres.setdefault(index, np.zeros(3))[self._sphere_part[name]] = value
            else:
                self._pb.resetJointState(body, index, float(value), physicsClientId=self.client)
        for index, q in spheres.items():
            self._pb.resetJointStateMultiDof(body, index, targetValue=list(spherical_rotation(q)),
                                             physicsClientId=self.client)

    def _require_links(self, links) -> list[int]:
        missing = [n for n in links if n not in self.link_index]
        if missing:
            raise DataError(
                f"the robot has no link {missing[0]!r} (set [hands] in the joint map; links: "
                f"{', '.join(list(self.link_index)[:8])}...)"
            )
        return [self.link_index[n] for n in links]

    def link_positions(self, links, robot: int = 0) -> np.ndarray:
        """Positions (m) of link frames at the current posture, relative to the robot's base position.

        Returns
        -------
        ndarray, shape (len(links), 3)
        """
        pb = self._pb
        body = self.bodies[robot]
        out = np.empty((len(links), 3))
        for k, idx in enumerate(self._require_links(links)):
            if idx < 0:
                out[k] = pb.getBasePositionAndOrientation(body, physicsClientId=self.client)[0]
            else:
                state = pb.getLinkState(body, idx, computeForwardKinematics=True, physicsClientId=self.client)
                out[k] = state[4]  # the link frame's origin (URDF frame), world coordinates
        return out - np.asarray(self.base_positions[robot])

    def link_rotation(self, link: str, robot: int = 0) -> np.ndarray:
        """Orientation of a link frame at the current posture, as a rotation matrix (3, 3).

        Its columns are the link's x, y, z axes in world coordinates.
        """
        pb = self._pb
        (idx,) = self._require_links([link])
        body = self.bodies[robot]
        if idx < 0:
            quat = pb.getBasePositionAndOrientation(body, physicsClientId=self.client)[1]
        else:
            quat = pb.getLinkState(body, idx, computeForwardKinematics=True, physicsClientId=self.client)[5]
        return np.asarray(pb.getMatrixFromQuaternion(quat), dtype=float).reshape(3, 3)

    def forward_kinematics(self, angles: np.ndarray, links, names=None, robot: int = 0) -> np.ndarray:
        """Link positions along a joint trajectory.

        The joints not in ``names`` are held at zero (the start posture), so the
        result depends only on the arguments, not on earlier postures.

        Parameters
        ----------
        angles : ndarray, shape (T, n)
            Radians, columns in the order of ``names`` (default :attr:`joint_names`).
        links : sequence of str, length L

        Returns
        -------
        ndarray, shape (T, L, 3)
            Metres, in the robot's base frame (x forward, y left, z up; origin on the floor).
        """
        self._require_links(links)
        a = np.asarray(angles, dtype=float)
        out = np.empty((a.shape[0], len(links), 3))
        self.set_posture(np.zeros(len(self.joint_names)), robot=robot)
        for t in range(a.shape[0]):
            self.set_posture(a[t], names, robot)
            out[t] = self.link_positions(links, robot)
        return out

    def bounds(self, robot: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounds (m) of the robot at its current posture, relative to its base position.

        The union of PyBullet's per-link bounding boxes (collision shapes) and the link origins,
        so links without collision shapes still count.
        """
        pb = self._pb
        body = self.bodies[robot]
        lows, highs = [], []
        for idx in [-1, *self.link_index.values()]:
            lo, hi = pb.getAABB(body, idx, physicsClientId=self.client)
            lows.append(lo)
            highs.append(hi)
        origins = self.link_positions(list(self.link_index), robot) + np.asarray(self.base_positions[robot])
        lo = np.minimum(np.min(lows, axis=0), origins.min(axis=0))
        hi = np.maximum(np.max(highs, axis=0), origins.max(axis=0))
        base = np.asarray(self.base_positions[robot])
        return lo - base, hi - base
