"""Small synthetic joint-angle gestures, for tests, examples and benchmarks.

A gesture here is a sum of smooth bumps per joint over normalised time; each
demonstration varies its duration, amplitude and a small posture offset, as
human demonstrations do. (The sample-data generator of ``sample_data/`` builds
full sensor recordings on a kinematic model; this is the lightweight version
used where only joint angles are needed.)
"""

from __future__ import annotations

import numpy as np

from gesturecli.demonstration import Demonstration
from gesturecli.joints import ROBOT_JOINTS


def gesture_profile(s: np.ndarray, gesture: int, n_joints: int) -> np.ndarray:
    """Joint angles (rad) of synthetic gesture number ``gesture`` at phase s in [0, 1].

    Each joint is a combination of two smooth bumps that start and end at
    zero (arms hanging), so the gesture starts and ends in the rest posture.

    Parameters
    ----------
    s : ndarray, shape (T,)
        Normalised time.
    gesture : int
        Gesture identifier; different identifiers give different shapes.
    n_joints : int

    Returns
    -------
    ndarray, shape (T, n_joints)
    """
    rng = np.random.default_rng(1000 + gesture)
    window = np.sin(np.pi * s) ** 2
    out = np.zeros((s.shape[0], n_joints))
    n_active = max(2, n_joints // 2)
    active = rng.choice(n_joints, size=n_active, replace=False)
    for j in active:
        amp = rng.uniform(0.3, 1.2) * rng.choice([-1, 1])
        freq = rng.integers(1, 3)
        phase = rng.uniform(0, 2 * np.pi)
        out[:, j] = amp * window * (0.6 + 0.4 * np.sin(2 * np.pi * freq * s + phase))
    return out


def synthetic_demonstration(
    gesture: int = 0,
    *,
    seed: int = 0,
    n_samples: int = 150,
    duration: float = 3.0,
    joint_names: tuple[str, ...] = ROBOT_JOINTS,
    variation: float = 0.05,
    noise: float = 0.005,
    recorded: np.ndarray | None = None,
    modality: str = "synthetic",
) -> Demonstration:
    """One synthetic demonstration of a gesture, with human-like variation.

    Parameters
    ----------
    gesture : int
        Which gesture.
    seed : int
        Seed of this demonstration's variation.
    n_samples : int
        Samples recorded (before any resampling).
    duration : float
        Nominal duration in seconds (varied by +-10% x variation/0.05).
    joint_names : tuple of str
    variation : float
        Relative size of the amplitude and timing variation.
    noise : float
        Standard deviation of the measurement noise, rad.
    recorded : ndarray of bool, optional
        Mask of recorded joints; unrecorded ones hold NaN.
    modality : str

    Returns
    -------
    Demonstration
    """
    rng = np.random.default_rng(seed)
    n_joints = len(joint_names)
    dur = duration * (1.0 + 2.0 * variation * rng.uniform(-1, 1))
    time = np.linspace(0.0, dur, n_samples)
    # Monotone time warp: the demonstrator is faster in some parts.
    s = np.linspace(0.0, 1.0, n_samples)
    warp = s + variation * rng.uniform(-1, 1) * np.sin(np.pi * s) / np.pi
    amp = 1.0 + variation * rng.uniform(-1, 1, size=n_joints)
    offset = 0.2 * variation * rng.standard_normal(n_joints) * np.sin(np.pi * s)[:, None]
    angles = gesture_profile(warp, gesture, n_joints) * amp + offset
    angles = angles + noise * rng.standard_normal(angles.shape)
    mask = np.ones(n_joints, dtype=bool) if recorded is None else np.asarray(recorded, dtype=bool)
    angles[:, ~mask] = np.nan
    return Demonstration(
        time=time,
        angles=angles,
        joint_names=tuple(joint_names),
        recorded=mask,
        modality=modality,
        gesture=f"synthetic-{gesture}",
        source=f"synthetic(gesture={gesture}, seed={seed})",
        metadata={"generator": "tests/synthetic.py", "seed": seed, "variation": variation},
    )
