"""The robot's 16 upper-body joints (paper 3.1), in the order gesturecli uses.

1 DOF for the torso, 3 for the head, 2 x 3 for the shoulders, 2 x 1 for the
elbows, 2 x 1 for the wrists and 2 x 1 for the hands. The default skeleton
(ingest) writes these names and the shipped HOAP-3-like URDF (render) has
joints of the same names, so a learned gesture plays with no mapping. Angles
are radians; zero is the paper's start posture, standing with the arms
hanging along the body. Sign conventions are in ``docs/robot.md``.
"""

ROBOT_JOINTS: tuple[str, ...] = (
    "waist_yaw",
    "head_pan",
    "head_tilt",
    "head_roll",
    "l_shoulder_flexion",
    "l_shoulder_abduction",
    "l_shoulder_rotation",
    "l_elbow_flexion",
    "l_wrist_rotation",
    "l_hand",
    "r_shoulder_flexion",
    "r_shoulder_abduction",
    "r_shoulder_rotation",
    "r_elbow_flexion",
    "r_wrist_rotation",
    "r_hand",
)

#: Joints a kinesthetic demonstration records (the arms; the robot drives the head).
ARM_JOINTS: tuple[str, ...] = tuple(j for j in ROBOT_JOINTS if j[:2] in ("l_", "r_"))
HEAD_JOINTS: tuple[str, ...] = ("head_pan", "head_tilt", "head_roll")
