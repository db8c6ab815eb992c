"""Simulated recordings: what the motion sensors and the robot's encoders measure (paper 3.1).

Motion sensors (:func:`sensor_recording`): the demonstrator's joint angles
become segment orientations through the default skeleton
(:func:`gesturecli.ingest.joint_angles.segment_orientations_from_joint_angles`),
facing a random heading; each of the 8 sensors is strapped on its segment
with its own random mounting rotation
(:func:`gesturecli.ingest.joint_angles.sensor_orientations_from_segments`);
the orientation filter's error is :func:`orientation_noise`, 1.5 degrees
RMS (the precision the paper gives for its X-Sens sensors: a slow drift
plus a small jitter), at 100 Hz.

Kinesthetic teaching (:func:`kinesthetic_recording`): the arm joints at
1000 Hz, quantised to the encoder resolution.

Pure maths, no file I/O; the writers (:mod:`.writers`) put the arrays in files.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gesturecli.sampledata.gestures import Gesture
from gesturecli.sampledata.variation import (
    KINESTHETIC_CORRECTION,
    KinestheticCorrection,
    Variation,
    demonstration_angles,
    kinesthetic_angles,
    kinesthetic_joints,
    quantise,
)

#: Sample rate of the motion sensors (Hz).
SENSOR_RATE = 100.0
#: Sample rate of the kinesthetic (encoder) recordings (Hz).
ENCODER_RATE = 1000.0
#: RMS angle of the orientation error of one sensor sample (degrees).
NOISE_DEG = 1.5
#: Correlation time of the slow part of the orientation error (s).
NOISE_CORRELATION_TIME = 2.0
#: RMS angle of the white, sample-to-sample part of the orientation error (degrees).
NOISE_JITTER_DEG = 0.35
#: The 8 sensor segments of the default skeleton, in the order they are written.
SEGMENTS: tuple[str, ...] = ("torso", "head", "left_upper_arm", "left_forearm", "left_hand",
                             "right_upper_arm", "right_forearm", "right_hand")


@dataclass(frozen=True)
class SensorRecording:
    """Orientations of the 8 sensors over one demonstration.

    Attributes
    ----------
    time : ndarray, shape (T,)
        Seconds from the first sample, at :data:`SENSOR_RATE`.
    quat : dict of str to ndarray, shape (T, 4)
        Segment name -> sensor-to-world orientation, scalar-last ``(x, y, z, w)``, unit.
    angles : ndarray, shape (T, 16)
        The demonstrator's true joint angles (rad, ROBOT_JOINTS order), for checks.
    heading_deg : float
        Direction the demonstrator faces (degrees about the world's z axis).
    mounting : dict of str to ndarray, shape (4,)
        Sensor-to-segment rotation of each sensor (scalar-last quaternion).
    """

    time: np.ndarray
    quat: dict
    angles: np.ndarray
    heading_deg: float
    mounting: dict


@dataclass(frozen=True)
class KinestheticRecording:
    """Encoder readings of the arm joints over one kinesthetic demonstration.

    Attributes
    ----------
    time : ndarray, shape (T,)
        Seconds from the first sample, at :data:`ENCODER_RATE`.
    position : ndarray, shape (T, n)
        Quantised joint angles (rad).
    joint_names : tuple of str, length n
        The joints the teacher moved (:func:`~.variation.kinesthetic_joints`).
    """

    time: np.ndarray
    position: np.ndarray
    joint_names: tuple[str, ...]


def sample_times(duration: float, rate: float) -> np.ndarray:
    """``0, 1/rate, ...`` up to ``duration`` (inclusive to rounding)."""
    n = int(np.floor(duration * rate + 1e-9)) + 1
    return np.arange(n) / rate


def orientation_noise(rng: np.random.Generator, n: int, rate: float = SENSOR_RATE,
                      rms_deg: float = NOISE_DEG, correlation_time: float = NOISE_CORRELATION_TIME,
                      jitter_deg: float = NOISE_JITTER_DEG):
    """Orientation error of one sensor: slow drift plus sample jitter, ``rms_deg`` RMS in all.

    The error's rotation vector is ``e_t = d_t + j_t``. The drift ``d_t`` is
    a stationary first-order Gauss-Markov process,
    ``d_t = phi d_t-1 + sqrt(1 - phi^2) w_t`` with ``phi = exp(-1 / (rate tau))``,
    started from its stationary distribution; the jitter ``j_t`` is white.
    Both are normal per axis, with RMS angles ``sqrt(rms^2 - jitter^2)`` and
    ``jitter``, so the RMS angle of ``e_t`` is ``rms_deg``. An orientation
    filter's error is mostly such a slow drift (magnetic disturbances,
    gyroscope bias) over a small sample-to-sample noise.

    Parameters
    ----------
    rng : numpy Generator
    n : int
        Samples.
    rate : float
        Hz.
    rms_deg : float
    correlation_time : float
        ``tau``, seconds.
    jitter_deg : float
        RMS angle of the white part, at most ``rms_deg``.

    Returns
    -------
    scipy Rotation, length n
    """
    from scipy.signal import lfilter
    from scipy.spatial.transform import Rotation

    jitter = min(jitter_deg, rms_deg)
    drift_sigma = np.deg2rad(np.sqrt(rms_deg**2 - jitter**2)) / np.sqrt(3.0)
    phi = float(np.exp(-1.0 / (rate * correlation_time)))
    w = drift_sigma * rng.standard_normal((n, 3))
    w[1:] *= np.sqrt(1.0 - phi**2)
    drift = lfilter([1.0], [1.0, -phi], w, axis=0)
    white = np.deg2rad(jitter) / np.sqrt(3.0) * rng.standard_normal((n, 3))
    return Rotation.from_rotvec(drift + white)


def sensor_recording(gesture: Gesture, variation: Variation, rng: np.random.Generator,
                     rate: float = SENSOR_RATE, noise_deg: float = NOISE_DEG,
                     heading_deg: float = 0.0) -> SensorRecording:
    """Simulate the 8 motion sensors during one demonstration.

    The joint angles of :func:`~.variation.demonstration_angles` go through
    the default skeleton to segment orientations, the demonstrator facing
    ``heading_deg`` (0: the world's x axis, east in Xsens' ENU frame, which
    is what the default skeleton's ``heading = "world"`` calibration
    assumes); each sensor gets a random mounting rotation (any orientation
    on its segment, as strapped) and its own :func:`orientation_noise`.

    Parameters
    ----------
    gesture : Gesture
    variation : Variation
    rng : numpy Generator
        Draws the mountings, then the noise.
    rate : float
    noise_deg : float
        RMS orientation error; 0 for a noise-free recording.
    heading_deg : float
        Direction the demonstrator faces, degrees about the vertical.

    Returns
    -------
    SensorRecording
    """
    from scipy.spatial.transform import Rotation

    from gesturecli.ingest.joint_angles import (
        segment_orientations_from_joint_angles,
        sensor_orientations_from_segments,
    )
    from gesturecli.ingest.skeleton import load_skeleton

    time = sample_times(variation.total_duration, rate)
    angles = demonstration_angles(gesture, variation, time)
    heading = Rotation.from_euler("z", heading_deg, degrees=True)
    segments = segment_orientations_from_joint_angles(angles, load_skeleton("default"), heading=heading)
    mounting = {seg: Rotation.random(random_state=rng) for seg in SEGMENTS}
    sensors = sensor_orientations_from_segments(segments, mounting)
    quat = {}
    for seg in SEGMENTS:
        rot = sensors[seg]
        if noise_deg > 0:
            rot = rot * orientation_noise(rng, len(time), rate, noise_deg)
        q = rot.as_quat()
        q[q[:, 3] < 0] *= -1.0  # one sign convention, w >= 0, as the Xsens filters output
        quat[seg] = q
    return SensorRecording(time=time, quat=quat, angles=angles, heading_deg=heading_deg,
                           mounting={k: v.as_quat() for k, v in mounting.items()})


def kinesthetic_recording(gesture: Gesture, variation: Variation, rate: float = ENCODER_RATE,
                          correction: KinestheticCorrection = KINESTHETIC_CORRECTION) -> KinestheticRecording:
    """Simulate the encoders of the robot's arm joints during one kinesthetic demonstration.

    The arm joints the teacher moves (:func:`~.variation.kinesthetic_joints`)
    at ``rate``, quantised to whole encoder steps.

    Parameters
    ----------
    gesture : Gesture
    variation : Variation
    rate : float
    correction : KinestheticCorrection

    Returns
    -------
    KinestheticRecording
    """
    time = sample_times(variation.total_duration, rate)
    position = quantise(kinesthetic_angles(gesture, variation, time, correction))
    return KinestheticRecording(time=time, position=position, joint_names=kinesthetic_joints(gesture))
