"""Retargeting: a person's segment orientations -> a robot's joint angles, from the robot's own
kinematic chain (its URDF), and the check that the robot then moves like the person."""
