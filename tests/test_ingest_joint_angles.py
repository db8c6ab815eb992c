"""Joint angles from segment orientations: round trip, sign conventions, calibration, unwrap, gaps."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gesturecli.errors import DataError
from gesturecli.ingest import joint_angles as kin
from gesturecli.ingest.skeleton import load_skeleton, parse_heading
from gesturecli.ingest.streams import OrientationStream
from gesturecli.joints import ROBOT_JOINTS

SKEL = load_skeleton("default")
DOWN = np.array([0.0, 0.0, -1.0])  # a hanging limb's long axis, in its own frame


def smooth_angles(rng, n, n_joints, amplitude):
    """Smooth random joint trajectories starting at 0, shape (n, n_joints)."""
    s = np.linspace(0, 1, n)[:, None]
    freq = rng.uniform(0.5, 2.0, n_joints)
    phase = rng.uniform(0, 2 * np.pi, n_joints)
    amp = rng.uniform(-1, 1, n_joints) * amplitude
    return amp * np.sin(np.pi * s) * np.sin(2 * np.pi * freq * s + phase) ** 2 + amp * 0.5 * s ** 2


def one_pose(**angles):
    """Segment orientations (single frame) of a pose given as robot joint angles."""
    return {k: v[0] for k, v in kin.segment_orientations_from_joint_angles(
        {k: np.array([v]) for k, v in angles.items()}, SKEL).items()}


def test_round_trip_recovers_joint_angles_exactly():
    rng = np.random.default_rng(0)
    theta = smooth_angles(rng, 400, 16, amplitude=1.2)  # middle angles stay below 90 deg
    segs = kin.segment_orientations_from_joint_angles(theta, SKEL)
    out = kin.joint_angles_from_segment_orientations(segs, SKEL)
    assert out.joint_names == ROBOT_JOINTS
    np.testing.assert_allclose(out.angles, theta, atol=1e-9, rtol=0)
    assert out.gimbal_frames == {}


def test_round_trip_with_heading_and_offsets():
    rng = np.random.default_rng(1)
    skel = load_skeleton("default")
    theta = smooth_angles(rng, 50, 16, amplitude=1.0)
    heading = Rotation.from_euler("z", 0.7)
    segs = kin.segment_orientations_from_joint_angles(theta, skel, heading=heading)
    out = kin.joint_angles_from_segment_orientations(segs, skel, heading=heading)
    np.testing.assert_allclose(out.angles, theta, atol=1e-9, rtol=0)


def test_mapping_input_and_missing_joints_are_zero():
    segs = kin.segment_orientations_from_joint_angles({"r_elbow_flexion": np.array([0.3, 0.4])}, SKEL)
    out = kin.joint_angles_from_segment_orientations(segs, SKEL)
    col = ROBOT_JOINTS.index("r_elbow_flexion")
    np.testing.assert_allclose(out.angles[:, col], [0.3, 0.4], atol=1e-12)
    np.testing.assert_allclose(np.delete(out.angles, col, axis=1), 0.0, atol=1e-12)
    with pytest.raises(DataError, match="not produced"):
        kin.segment_orientations_from_joint_angles({"l_knee": np.zeros(2)}, SKEL)


# ----------------------------------------------------------------------------- sign conventions


@pytest.mark.parametrize("side,lateral", [("l", 1.0), ("r", -1.0)])
def test_shoulder_and_elbow_signs(side, lateral):
    upper = f"{'left' if side == 'l' else 'right'}_upper_arm"
    fore = f"{'left' if side == 'l' else 'right'}_forearm"
    a = np.deg2rad(80)  # below gimbal lock
    arm = one_pose(**{f"{side}_shoulder_flexion": a})[upper].apply(DOWN)
    np.testing.assert_allclose(arm, [np.sin(a), 0, -np.cos(a)], atol=1e-12)  # forward and up
    arm = one_pose(**{f"{side}_shoulder_abduction": np.pi / 2})[upper].apply(DOWN)
    np.testing.assert_allclose(arm, [0, lateral, 0], atol=1e-12)  # sideways, away from the body
    forearm = one_pose(**{f"{side}_elbow_flexion": np.pi / 2})[fore].apply(DOWN)
    np.testing.assert_allclose(forearm, [1, 0, 0], atol=1e-12)  # bends forward
    # internal rotation with the elbow at 80 deg: the forearm swings toward the body's midline
    pose = one_pose(**{f"{side}_elbow_flexion": a, f"{side}_shoulder_rotation": 0.5})
    assert np.sign(pose[fore].apply(DOWN)[1]) == -lateral


@pytest.mark.parametrize("side,lateral", [("l", 1.0), ("r", -1.0)])
def test_wrist_and_hand_signs(side, lateral):
    name = "left" if side == "l" else "right"
    # pronation (arm hanging, thumb forward along x): the thumb turns toward the midline
    thumb = one_pose(**{f"{side}_wrist_rotation": 0.4})[f"{name}_forearm"].apply([1, 0, 0])
    assert np.sign(thumb[1]) == -lateral
    # hand flexion: the fingers move toward the palm, which faces the body
    fingers = one_pose(**{f"{side}_hand": 0.4})[f"{name}_hand"].apply(DOWN)
    assert np.sign(fingers[1]) == -lateral


def test_head_and_waist_signs():
    fwd = one_pose(waist_yaw=0.3)["torso"].apply([1, 0, 0])
    np.testing.assert_allclose(fwd, [np.cos(0.3), np.sin(0.3), 0], atol=1e-12)  # turns left
    assert one_pose(head_pan=0.3)["head"].apply([1, 0, 0])[1] > 0.29  # looks left
    assert one_pose(head_tilt=0.3)["head"].apply([1, 0, 0])[2] < -0.29  # looks down
    assert one_pose(head_roll=0.3)["head"].apply([0, 0, 1])[1] > 0.29  # toward the left shoulder
    # the waist turns everything above it
    assert one_pose(waist_yaw=0.3)["head"].apply([1, 0, 0])[1] > 0.29


# ----------------------------------------------------------------------------- calibration


def random_offsets(rng, segments):
    return {s: Rotation.random(random_state=int(rng.integers(1 << 30))) for s in segments}


def test_mounting_offsets_cancel_after_calibration():
    rng = np.random.default_rng(2)
    theta = smooth_angles(rng, 300, 16, amplitude=1.0)
    theta[:10] = 0.0  # the recording starts in the neutral pose
    segs = kin.segment_orientations_from_joint_angles(theta, SKEL)
    offsets = random_offsets(rng, SKEL.used_segments)
    sensors = kin.sensor_orientations_from_segments(segs, offsets)
    # uncalibrated sensor orientations give wrong angles ...
    raw = kin.joint_angles_from_segment_orientations(sensors, SKEL, unwrap=False)
    assert np.max(np.abs(raw.angles - theta)) > 0.5
    # ... calibrated ones give the joint angles back
    neutral = kin.neutral_orientations(sensors, 10)
    heading = kin.heading_from_neutral(neutral, parse_heading("world"))
    est = kin.mounting_offsets(neutral, heading)
    for s in offsets:
        assert (est[s] * offsets[s].inv()).magnitude() < 1e-9
    out = kin.joint_angles_from_segment_orientations(kin.calibrate(sensors, est), SKEL)
    np.testing.assert_allclose(out.angles, theta, atol=1e-9, rtol=0)


def test_heading_from_a_sensor_axis():
    rng = np.random.default_rng(3)
    theta = smooth_angles(rng, 100, 16, amplitude=0.8)
    theta[:5] = 0.0
    psi = 2.2  # the demonstrator faces 2.2 rad away from the world's x axis
    heading = Rotation.from_euler("z", psi)
    segs = kin.segment_orientations_from_joint_angles(theta, SKEL, heading=heading)
    offsets = random_offsets(rng, SKEL.used_segments)
    # the torso sensor's -z axis points forward out of the chest (any roll about it)
    offsets["torso"] = (Rotation.from_euler("y", -np.pi / 2) * Rotation.from_euler("z", 0.4)).inv()
    sensors = kin.sensor_orientations_from_segments(segs, offsets)
    neutral = kin.neutral_orientations(sensors, 5)
    found = kin.heading_from_neutral(neutral, parse_heading("torso:-z"))
    assert (found * heading.inv()).magnitude() < 1e-9
    out = kin.joint_angles_from_segment_orientations(
        kin.calibrate(sensors, kin.mounting_offsets(neutral, found)), SKEL, heading=found)
    np.testing.assert_allclose(out.angles, theta, atol=1e-9, rtol=0)
    # with the wrong (world) heading the shoulders' angles mix
    wrong = kin.joint_angles_from_segment_orientations(
        kin.calibrate(sensors, kin.mounting_offsets(neutral, Rotation.identity())), SKEL)
    assert np.max(np.abs(wrong.angles - theta)) > 0.1


def test_vertical_heading_axis_is_refused():
    neutral = {"torso": Rotation.identity()}
    with pytest.raises(DataError, match="vertical"):
        kin.heading_from_neutral(neutral, parse_heading("torso:z"))


# ----------------------------------------------------------------------------- unwrap, gimbal lock


def test_unwrap_removes_two_pi_jumps():
    true = np.linspace(0, 9, 200)[:, None]  # more than one full turn
    wrapped = np.angle(np.exp(1j * true))
    assert np.max(np.abs(np.diff(wrapped, axis=0))) > 6
    np.testing.assert_allclose(kin.unwrap_angles(wrapped), true, atol=1e-12)


def test_joint_angles_are_unwrapped_over_time():
    n = 300
    theta = np.zeros((n, 16))
    theta[:, ROBOT_JOINTS.index("r_wrist_rotation")] = np.linspace(0, 5.0, n)  # beyond pi
    theta[:, ROBOT_JOINTS.index("head_pan")] = -np.linspace(0, 4.0, n)
    segs = kin.segment_orientations_from_joint_angles(theta, SKEL)
    out = kin.joint_angles_from_segment_orientations(segs, SKEL)
    np.testing.assert_allclose(out.angles, theta, atol=1e-9)
    wrapped = kin.joint_angles_from_segment_orientations(segs, SKEL, unwrap=False)
    assert np.max(np.abs(np.diff(wrapped.angles, axis=0))) > 6


def test_gimbal_lock_frames_are_counted():
    n = 100
    flex = np.linspace(0, np.deg2rad(89), n)
    theta = {"l_shoulder_flexion": flex, "l_shoulder_abduction": 0.2 * np.ones(n)}
    segs = kin.segment_orientations_from_joint_angles(theta, SKEL)
    out = kin.joint_angles_from_segment_orientations(segs, SKEL, gimbal_margin=np.deg2rad(5))
    expected = int(np.sum(flex > np.deg2rad(85)))
    assert expected > 0
    assert out.gimbal_frames == {"left_shoulder": expected}
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # scipy's own gimbal warning is silenced
        kin.cardan_angles(Rotation.from_euler("Y", [np.pi / 2]))


# ----------------------------------------------------------------------------- alignment


def z_stream(name, t, omega, source="rec.txt"):
    quat = Rotation.from_euler("z", (omega * t)[:, None]).as_quat()
    return OrientationStream(name=name, time=t, quat=quat, source=source)


def test_align_streams_on_timestamps_with_slerp():
    a = z_stream("a", np.arange(0, 5, 0.01), 0.5)
    b = z_stream("b", 0.237 + np.arange(0, 5, 0.02), -0.3)  # other rate, other start
    al = kin.align_streams({"a": a, "b": b})
    assert al.time[0] == pytest.approx(0.237)
    assert al.time[-1] <= 4.99 + 1e-12
    assert al.rate == pytest.approx(100.0)
    # constant angular velocity about a fixed axis: Slerp is exact
    np.testing.assert_allclose(al.orientations["b"].as_euler("xyz")[:, 2], -0.3 * al.time, atol=1e-9)
    np.testing.assert_allclose(al.orientations["a"].as_euler("xyz")[:, 2], 0.5 * al.time, atol=1e-9)
    assert al.gaps == []


def test_short_gap_bridged_long_gap_refused():
    t = np.arange(0, 4, 0.01)
    short = np.delete(t, np.arange(100, 110))  # 0.11 s without data
    a = z_stream("a", t, 0.5)
    b = z_stream("b", short, 0.5, source="b.txt")
    al = kin.align_streams({"a": a, "b": b}, max_gap=0.25)
    assert len(al.gaps) == 1
    assert al.gaps[0].duration == pytest.approx(0.11)
    np.testing.assert_allclose(al.orientations["b"].as_euler("xyz")[:, 2], 0.5 * al.time, atol=1e-9)
    long = z_stream("b", np.delete(t, np.arange(100, 160)), 0.5, source="b.txt")
    with pytest.raises(DataError, match=r"b \(b.txt\).*0.61 s.*--max-gap"):
        kin.align_streams({"a": a, "b": long}, max_gap=0.25)


def test_streams_that_do_not_overlap():
    a = z_stream("a", np.arange(0, 1, 0.01), 0.1)
    b = z_stream("b", np.arange(2, 3, 0.01), 0.1)
    with pytest.raises(DataError, match="do not overlap"):
        kin.align_streams({"a": a, "b": b})


def test_still_bounds():
    n = 200
    a = np.zeros((n, 3))
    a[50:150, 1] = np.sin(np.linspace(0, np.pi, 100)) * 0.8
    a[150:, 2] = 0.0
    start, stop = kin.still_bounds(a, threshold=0.05)
    first = int(np.flatnonzero(np.abs(a[:, 1]) > 0.05)[0])
    last = int(np.flatnonzero(np.abs(a[:, 1]) > 0.05)[-1])
    assert (start, stop) == (first - 1, last + 2)
    assert kin.still_bounds(np.zeros((20, 2))) == (0, 20)


def test_windowed_joint_angles_equal_the_whole_computation():
    rng = np.random.default_rng(6)
    theta = smooth_angles(rng, 230, 16, amplitude=1.0)
    theta[:, ROBOT_JOINTS.index("l_wrist_rotation")] += np.linspace(0, 7, 230)  # unwrapped across windows
    theta[:10] = theta[0]
    segs = kin.segment_orientations_from_joint_angles(theta, SKEL)
    offsets = random_offsets(rng, SKEL.used_segments)
    sensors = kin.sensor_orientations_from_segments(segs, offsets)
    t = np.arange(230) * 0.01 + 0.003 * rng.random(230)  # irregular sampling
    streams = {s: OrientationStream(name=s, time=t, quat=r.as_quat()) for s, r in sensors.items()}
    grid = kin.common_clock(list(streams.values()))
    whole = kin.align_streams(streams)
    neutral = kin.neutral_orientations(whole.orientations, 10)
    est = kin.mounting_offsets(neutral, Rotation.identity())
    ref = kin.joint_angles_from_segment_orientations(kin.calibrate(whole.orientations, est), SKEL)
    win = kin.joint_angles_on_clock(streams, grid, SKEL, est, chunk=7)
    np.testing.assert_allclose(win.angles, ref.angles, atol=1e-12)
    assert np.ptp(win.angles[:, ROBOT_JOINTS.index("l_wrist_rotation")]) > 6
    one = kin.slerp_at(streams["head"], grid[5:6])
    assert (one * whole.orientations["head"][5:6].inv()).magnitude()[0] < 1e-12


def slerp_at_reference(stream, times):
    """:func:`kin.slerp_at` as it was: scipy's ``Slerp`` on the samples around ``times``."""
    from scipy.spatial.transform import Slerp

    t = stream.time
    times, lo, hi = kin.slerp_window(t, times)
    return Slerp(t[lo:hi], Rotation.from_quat(stream.quat[lo:hi]))(times)


@pytest.mark.parametrize("seed", range(6))
def test_slerp_at_is_scipy_slerp_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    n = 300
    t = np.cumsum(rng.uniform(0.005, 0.015, n))
    quat = Rotation.random(n, random_state=seed).as_quat() * rng.uniform(0.5, 2.0, (n, 1))  # not unit
    quat[::7] *= -1  # both signs of a quaternion
    quat[5] = quat[4]  # a still interval (zero rotation vector)
    quat[9] = quat[8] * -1
    quat[12] = Rotation.from_rotvec(1e-5 * rng.normal(size=3)).as_quat()  # small-angle series
    s = OrientationStream(name="s", time=t, quat=quat)
    grids = [
        np.sort(rng.uniform(t[0] - 0.1, t[-1] + 0.1, 400)),  # clipped at both ends
        t[3:50].copy(),  # on the samples, the first one too
        t[10:11].copy(),  # one time on a sample
        np.array([0.5 * (t[20] + t[21])]),  # one time between samples
        np.r_[t[30], np.linspace(t[30], t[60], 77)],  # repeated first time
        np.array([t[-1], t[-1]]),  # the last sample
        np.array([t[0]]),
        t[0] + 0.01 * np.arange(int((t[-1] - t[0]) / 0.01)),  # a clock
    ]
    for times in grids:
        got, want = kin.slerp_at(s, times), slerp_at_reference(s, times)
        np.testing.assert_array_equal(got.as_quat(), want.as_quat())


def test_slerp_at_two_samples():
    t = np.array([1.0, 2.0])
    s = OrientationStream(name="s", time=t, quat=Rotation.from_euler("z", [[0.0], [1.0]]).as_quat())
    for times in (np.array([1.0]), np.array([1.25, 1.5, 2.0]), np.array([2.0])):
        np.testing.assert_array_equal(kin.slerp_at(s, times).as_quat(), slerp_at_reference(s, times).as_quat())
    np.testing.assert_allclose(kin.slerp_at(s, np.array([1.25])).as_euler("xyz")[:, 2], [0.25], atol=1e-15)


def test_compose_is_scipy_product_bit_for_bit():
    a, b = Rotation.random(2000, random_state=4), Rotation.random(2000, random_state=5)
    z = Rotation.from_euler("z", np.linspace(-3, 3, 2000)[:, None])  # exact zeros in x and y
    one = Rotation.from_quat([0.1, -0.2, 0.3, 0.9])
    for p, q in ((a, b), (a.inv(), b), (z, z), (z.inv(), a), (one, a), (a, one), (one, one)):
        np.testing.assert_array_equal(kin.compose(p, q).as_quat(), (p * q).as_quat())
