"""A long recording of the sample gestures' held-back demonstrations, with rest and unrelated motion
between them, and models of the gestures (tests/test_spotting.py, benchmarks/bench_spotting.py).

The demonstrations are the sample-data generator's own (gesturecli/sampledata): the joint angles
of the demonstrator (:func:`gesturecli.sampledata.variation.demonstration_angles`) drawn with the
random generator of each slot (:func:`gesturecli.sampledata.generate.slot_rng`, seed 0), slot 7
(the held-back one, ``sample-data --held-back``) for the recording, slots 1-3 for the models;
only the gesture's motion (its rests before and after cut off, as ``ingest --trim-still`` does),
before the sensors' simulation.
"""

from __future__ import annotations

import numpy as np

from gesturecli.demonstration import Demonstration
from gesturecli.joints import ROBOT_JOINTS
from gesturecli.sampledata.generate import SLOTS, slot_rng
from gesturecli.sampledata.gestures import GESTURES
from gesturecli.sampledata.variation import demonstration_angles, draw_variation

RATE = 100.0


def motion(gesture, slot: int, seed: int = 0) -> np.ndarray:
    """The joint angles of one sample demonstration's motion (slot 1..7), shape (n, 16), at 100 Hz."""
    v = draw_variation(slot_rng(seed, gesture, SLOTS[slot - 1]))
    t = v.rest_before + np.arange(int(v.duration * RATE) + 1) / RATE
    return demonstration_angles(gesture, v, t)


def as_demonstration(angles: np.ndarray, gesture: str = "", source: str = "") -> Demonstration:
    """Angles at 100 Hz on the robot's 16 joints as a demonstration."""
    return Demonstration(np.arange(len(angles)) / RATE, angles, ROBOT_JOINTS, np.ones(len(ROBOT_JOINTS), bool),
                         gesture=gesture, source=source)


def unrelated(n: int, rng: np.random.Generator) -> np.ndarray:
    """n frames of a motion that is no gesture: the waist turning, the head panning and nodding."""
    u = np.linspace(0.0, 1.0, n)
    x = np.zeros((n, len(ROBOT_JOINTS)))
    x[:, ROBOT_JOINTS.index("waist_yaw")] = 0.25 * np.sin(2 * np.pi * u * rng.uniform(0.5, 1.5))
    x[:, ROBOT_JOINTS.index("head_pan")] = 0.2 * np.sin(np.pi * u) ** 2
    x[:, ROBOT_JOINTS.index("head_tilt")] = 0.15 * np.sin(3 * np.pi * u)
    return x


def long_recording(gestures=GESTURES, seed: int = 0, noise: float = 1e-3):
    """The held-back demonstrations of ``gestures`` in turn, each followed by rest, unrelated motion, rest.

    Returns
    -------
    recording : Demonstration
    truth : list of (gesture name, first frame, last frame)
    elsewhere : list of (first frame, last frame)
        The rests and unrelated motions.
    """
    rng = np.random.default_rng(seed)
    parts, truth, elsewhere, n = [np.zeros((100, len(ROBOT_JOINTS)))], [], [(0, 99)], 100
    for g in gestures:
        x = motion(g, 7)
        truth.append((g.name, n, n + len(x) - 1))
        for piece in (x, np.zeros((int(rng.integers(80, 150)), len(ROBOT_JOINTS))),
                      unrelated(int(rng.integers(150, 300)), rng),
                      np.zeros((int(rng.integers(50, 100)), len(ROBOT_JOINTS)))):
            if piece is not x:
                elsewhere.append((n, n + len(piece) - 1))
            parts.append(piece)
            n += len(piece)
    angles = np.vstack(parts) + rng.normal(0.0, noise, (n, len(ROBOT_JOINTS)))
    return as_demonstration(angles, source="long recording"), truth, elsewhere


def gesture_models(gestures=GESTURES, slots=(1, 2, 3)):
    """A model of each gesture fitted on its demonstrations of ``slots`` (seed 1), named by the gesture."""
    from gesturecli.model import fit_model

    return [(g.name, fit_model([as_demonstration(motion(g, s), g.name) for s in slots], seed=1, gesture=g.name))
            for g in gestures]


def iou(a, b) -> float:
    """Intersection over union of two spans (first, last)."""
    inter = max(0.0, min(a[1], b[1]) - max(a[0], b[0]))
    return inter / (max(a[1], b[1]) - min(a[0], b[0]))
