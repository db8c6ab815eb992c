"""Does the robot move like the person? Per arm and frame, figures that need no frame convention.

* the **elbow bend**: the angle between the upper arm and the forearm;
* the **upper arm's** and the **forearm's elevation**: their angles from the chest's long axis,
  pointing down;
* where both chest frames are x forward, z up (MVN's T8 segment, the robot's torso link), the
  **directions** of the upper arm and the forearm in the chest frame, compared as an angle.

The person's figures come from the file itself: MVNX segment positions (a segment's origin is
its proximal joint; T8 -> Neck is the chest's axis, :func:`mvnx_arms`) or a BVH file's forward
kinematics (:func:`bvh_arms`). The robot's come from PyBullet's forward kinematics of its URDF
driven by the angles ingest wrote (:func:`robot_arms`). :func:`compare` gives the errors per
frame, :func:`percentile_errors` their 95th percentiles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gesturecli.retarget.solve import angle_between

SIDES = ("left", "right")
#: MVN segment labels of each arm: upper arm, forearm, hand (each segment's origin is its proximal joint).
MVN_ARMS = {side: tuple(side.capitalize() + s for s in ("UpperArm", "ForeArm", "Hand")) for side in SIDES}
#: Links of the shipped robot at the shoulder, elbow and wrist, and its chest link.
HOAP3_ARMS = {"left": ("l_shoulder", "l_elbow", "l_wrist"), "right": ("r_shoulder", "r_elbow", "r_wrist")}
HOAP3_CHEST = "torso"
#: The same of PyBullet's ``humanoid/humanoid.urdf`` (y up: its heading axes, ``heading_axes("+y", "+x")``).
HUMANOID_ARMS = {"left": ("left_shoulder", "left_elbow", "left_wrist"),
                 "right": ("right_shoulder", "right_elbow", "right_wrist")}
HUMANOID_CHEST = "chest"
#: Its legs' links at the hip, knee and ankle; its root link (upright: the heading frame, for the legs).
HUMANOID_LEGS = {"left": ("left_hip", "left_knee", "left_ankle"), "right": ("right_hip", "right_knee", "right_ankle")}
HUMANOID_ROOT = "root"
#: MVN segment labels of each leg: upper leg, lower leg, foot (origins at the hip, knee, ankle).
MVN_LEGS = {side: tuple(side.capitalize() + s for s in ("UpperLeg", "LowerLeg", "Foot")) for side in SIDES}
HUMANOID_HEADING = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


@dataclass(frozen=True)
class Arm:
    """One arm's joint positions and the chest, per frame.

    Attributes
    ----------
    shoulder, elbow, wrist : ndarray, shape (T, 3)
    chest_axis : ndarray, shape (T, 3)
        The chest's long axis, pointing up (any length).
    chest_frame : ndarray, shape (T, 3, 3) or None
        The chest's orientation (columns x forward, y left, z up) when known to be such a frame.
    """

    shoulder: np.ndarray
    elbow: np.ndarray
    wrist: np.ndarray
    chest_axis: np.ndarray
    chest_frame: np.ndarray | None = None


@dataclass(frozen=True)
class ArmFigures:
    """The check's figures of one arm (radians; directions are unit vectors in the chest frame)."""

    bend: np.ndarray
    upper_elevation: np.ndarray
    forearm_elevation: np.ndarray
    upper_direction: np.ndarray | None = None
    forearm_direction: np.ndarray | None = None


def arm_figures(arm: Arm) -> ArmFigures:
    """Elbow bend, elevations from the chest axis (down), and directions in the chest frame.

    ``bend = angle(u, f)``, ``elevation = angle(v, -c)`` (:func:`~.solve.angle_between`) with
    ``u`` shoulder -> elbow, ``f`` elbow -> wrist, ``c`` the chest axis; directions
    ``C^T v / |v|`` with ``C`` the chest frame.

    Returns
    -------
    ArmFigures
        Arrays of shape (T,), directions (T, 3).
    """
    upper = arm.elbow - arm.shoulder
    fore = arm.wrist - arm.elbow
    down = -np.asarray(arm.chest_axis, dtype=float)
    dirs = [None, None]
    if arm.chest_frame is not None:
        dirs = [np.einsum("tji,tj->ti", arm.chest_frame, v / np.linalg.norm(v, axis=1, keepdims=True))
                for v in (upper, fore)]
    return ArmFigures(bend=angle_between(upper, fore), upper_elevation=angle_between(upper, down),
                      forearm_elevation=angle_between(fore, down), upper_direction=dirs[0],
                      forearm_direction=dirs[1])


def compare(person: ArmFigures, robot: ArmFigures) -> dict[str, np.ndarray]:
    """Per-frame errors (degrees) of the robot's figures against the person's.

    Returns
    -------
    dict of str to ndarray (T,)
        ``bend``, ``upper_elevation``, ``forearm_elevation`` (absolute differences) and, when
        both have directions, ``upper_direction`` and ``forearm_direction`` (angles between them).
    """
    out = {k: np.degrees(np.abs(getattr(robot, k) - getattr(person, k)))
           for k in ("bend", "upper_elevation", "forearm_elevation")}
    if person.upper_direction is not None and robot.upper_direction is not None:
        for k in ("upper_direction", "forearm_direction"):
            out[k] = np.degrees(angle_between(getattr(robot, k), getattr(person, k)))
    return out


def percentile_errors(errors: dict[str, np.ndarray], q: float = 95.0) -> dict[str, float]:
    """The ``q``-th percentile of each figure's errors (degrees)."""
    return {k: float(np.percentile(v, q)) for k, v in errors.items()}


def mvnx_arms(path, legs: bool = False) -> dict[str, Arm]:
    """Each arm of an MVNX take from its segment positions, T8's orientation as the chest frame.

    With ``legs``, each leg instead (hip, knee, ankle: :data:`MVN_LEGS`), the world's z (MVN's
    up) standing for the chest's axis: the leg's elevations are from the vertical, down.
    """
    from scipy.spatial.transform import Rotation

    from gesturecli.ingest.mvnx import segment_poses

    labels, pos, quat = segment_poses(path)
    k = {label: i for i, label in enumerate(labels)}
    if legs:
        up = np.broadcast_to([0.0, 0.0, 1.0], (pos.shape[0], 3))
        return {side: Arm(*(pos[:, k[s]] for s in MVN_LEGS[side]), chest_axis=up) for side in SIDES}
    chest = pos[:, k["Neck"]] - pos[:, k["T8"]]
    frame = Rotation.from_quat(quat[:, k["T8"]]).as_matrix()
    return {side: Arm(*(pos[:, k[s]] for s in MVN_ARMS[side]), chest_axis=chest, chest_frame=frame)
            for side in SIDES}


def bvh_arms(path, joints: dict[str, tuple[str, str, str]], chest: tuple[str, str] | None) -> dict[str, Arm]:
    """Each arm (or leg) of a BVH file by forward kinematics (no chest frame: BVH's is the exporter's).

    Parameters
    ----------
    path : str or Path
    joints : dict of str to (str, str, str)
        Side -> the joints at the shoulder, elbow and wrist (their positions); for a leg, the hip,
        knee and ankle.
    chest : (str, str) or None
        The joints at the bottom and top of the chest's axis; None for the file's up axis (legs:
        elevations from the vertical, :func:`~gesturecli.ingest.bvh.body_axes`).
    """
    from gesturecli.ingest.bvh import body_axes, parse_bvh

    motion = parse_bvh(path)
    pos = motion.world_positions()
    k = {j.name: i for i, j in enumerate(motion.joints)}
    if chest is None:
        axis = np.broadcast_to(body_axes(motion)[2], pos[:, 0].shape)  # the file's up axis
    else:
        axis = pos[:, k[chest[1]]] - pos[:, k[chest[0]]]
    return {side: Arm(*(pos[:, k[n]] for n in joints[side]), chest_axis=axis) for side in SIDES}


def robot_arms(urdf, angles: np.ndarray, names, arms=None, chest=HOAP3_CHEST, heading=None) -> dict[str, Arm]:
    """Each arm of a robot driven by joint angles: PyBullet forward kinematics of its URDF.

    Parameters
    ----------
    urdf : str or Path
    angles : ndarray, shape (T, n)
        Radians, as ingest wrote them (not clamped).
    names : sequence of str, length n
    arms : dict of str to (str, str, str), optional
        Side -> the links at the shoulder, elbow and wrist; default the shipped robot's.
    chest : str
        The chest link: its frame is the chest frame, its z axis the chest's long axis.
    heading : ndarray, shape (3, 3), optional
        ``H``, the heading frame's axes in the robot's link frames (x forward, y left, z up;
        :func:`~.chains.heading_axes`): the chest frame is ``C H``. Default identity.
    """
    from gesturecli.robot.simulation import Simulation

    arms = HOAP3_ARMS if arms is None else arms
    links = [link for side in SIDES for link in arms[side]]
    a = np.asarray(angles, dtype=float)
    pos = np.empty((a.shape[0], len(links), 3))
    frame = np.empty((a.shape[0], 3, 3))
    with Simulation(urdf) as sim:
        for t in range(a.shape[0]):
            sim.set_posture(a[t], names)
            pos[t] = sim.link_positions(links)
            frame[t] = sim.link_rotation(chest)
    if heading is not None:
        frame = frame @ np.asarray(heading, dtype=float)
    k = {link: i for i, link in enumerate(links)}
    axis = frame[:, :, 2]
    return {side: Arm(*(pos[:, k[link]] for link in arms[side]), chest_axis=axis, chest_frame=frame)
            for side in SIDES}


def check_take(person: dict[str, Arm], robot: dict[str, Arm], q: float = 95.0) -> dict[str, dict[str, float]]:
    """Side -> figure -> the ``q``-th percentile error (degrees) of the robot against the person."""
    return {side: percentile_errors(compare(arm_figures(person[side]), arm_figures(robot[side])), q)
            for side in SIDES}
