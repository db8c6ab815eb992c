"""The ingest pipeline on recordings the tests write: sensors to joint angles, kinesthetic logs."""

from __future__ import annotations

import json
import math
import warnings

import ingest_helpers as H
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gesturecli.errors import DataError, InputError, SettingError
from gesturecli.ingest import joint_angles as kin
from gesturecli.ingest.pipeline import IngestOptions, ingest
from gesturecli.ingest.streams import NoOrientationError
from gesturecli.joints import ARM_JOINTS, ROBOT_JOINTS


@pytest.fixture(scope="module")
def theta():
    return H.gesture_angles(300, seed=4)


def test_mtmanager_set_gives_the_joint_angles(tmp_path, theta):
    H.write_mtmanager_set(tmp_path / "mt", theta)
    skel = H.mapping_toml(tmp_path / "lab.toml")
    res = ingest([tmp_path / "mt"], skeleton=skel, steps=0, gesture="wave")
    demo = res.demonstration
    assert demo.joint_names == ROBOT_JOINTS
    assert demo.recorded.all()
    np.testing.assert_allclose(demo.angles, theta, atol=1e-9)
    np.testing.assert_allclose(demo.time, np.arange(300) / 100.0, atol=1e-9)
    assert demo.modality == "sensors" and demo.gesture == "wave"
    meta = demo.metadata
    assert meta["calibration"] == "first 10 frames (0.1 s)"
    assert meta["sample_rate_hz"] == pytest.approx(100.0)
    sensors = json.loads(meta["sensors"])
    assert sensors["torso"].startswith(H.SENSOR_IDS["torso"])
    assert res.native_samples == 300
    # resampled to the paper's T = 100
    res100 = ingest([tmp_path / "mt"], skeleton=skel)
    assert res100.demonstration.n_samples == 100
    expected = np.column_stack([np.interp(res100.demonstration.time, demo.time, theta[:, j])
                                for j in range(16)])
    np.testing.assert_allclose(res100.demonstration.angles, expected, atol=1e-9)


def test_rounded_exports_and_map_option(tmp_path, theta):
    """MT Manager writes 6 decimals; files named by segment match the default skeleton's aliases."""
    H.write_mtmanager_set(tmp_path / "mt", theta, names="segment", fmt="%.6f", kind="mat")
    res = ingest([tmp_path / "mt"], steps=0)
    assert np.max(np.abs(res.demonstration.angles - theta)) < 2e-5
    # --map overrides: swap the hands on purpose and the hand angles change places
    mapping = {H.SENSOR_IDS["left_hand"]: "right_hand", H.SENSOR_IDS["right_hand"]: "left_hand"}
    with pytest.raises(InputError, match="both map to segment"):
        ingest([tmp_path / "mt"], steps=0, mapping={H.SENSOR_IDS["left_hand"]: "right_hand"})
    swapped = ingest([tmp_path / "mt"], steps=0, mapping=mapping).demonstration
    assert np.max(np.abs(swapped.angles - theta)) > 0.1


def test_calibration_recording(tmp_path, theta):
    moving = theta.copy()
    moving[:30] = theta[150]  # the recording starts in a pose that is not the neutral one
    H.write_mtmanager_set(tmp_path / "rec", moving, seed=1)
    H.write_mtmanager_set(tmp_path / "cal", np.zeros((50, 16)), seed=1, start=5000)  # same mounting
    skel = H.mapping_toml(tmp_path / "lab.toml")
    res = ingest([tmp_path / "rec"], skeleton=skel, steps=0, calibration=[tmp_path / "cal"])
    np.testing.assert_allclose(res.demonstration.angles, moving, atol=1e-9)
    assert res.demonstration.metadata["calibration"].startswith("file ")
    # without it, the first frames are taken as neutral and the angles are offset
    first = ingest([tmp_path / "rec"], skeleton=skel, steps=0, calibration_frames=10)
    assert np.max(np.abs(first.demonstration.angles - moving)) > 0.2


def test_ros_bag_and_trim_still(tmp_path, theta):
    H.write_segment_bag(tmp_path / "bag", theta, storage="mcap")
    demo = ingest([tmp_path / "bag"], steps=0).demonstration
    np.testing.assert_allclose(demo.angles, theta, atol=1e-9)
    trimmed = ingest([tmp_path / "bag"], steps=0, trim_still=True).demonstration
    moving = np.flatnonzero(np.max(np.abs(theta), axis=1) > kin.STILL_THRESHOLD)
    assert trimmed.n_samples == moving[-1] - moving[0] + 3
    assert trimmed.metadata["trimmed_frames"].startswith(f"kept frames {moving[0] - 1}..")
    assert trimmed.time[0] == 0.0


def test_mvnx_with_the_mvn_skeleton(tmp_path, theta):
    p = H.write_mvnx_recording(tmp_path / "take.mvnx", theta[::5], rate=20.0)
    demo = ingest([p], skeleton="mvn", steps=0, calibration_frames=3).demonstration
    np.testing.assert_allclose(demo.angles, theta[::5], atol=1e-9)
    assert json.loads(demo.metadata["sensors"])["torso"].startswith("T8")


def test_orientation_csv_ingest(tmp_path, theta):
    sensors = H.sensor_recording(theta, seed=2)
    H.write_orientation_csv(tmp_path / "rec.csv", np.arange(300) / 100.0, sensors)
    demo = ingest([tmp_path / "rec.csv"], steps=0).demonstration
    np.testing.assert_allclose(demo.angles, theta, atol=1e-9)


def test_gaps_bridged_and_refused(tmp_path, theta):
    paths = H.write_mtmanager_set(tmp_path / "mt", theta)
    skel = H.mapping_toml(tmp_path / "lab.toml")
    lines = paths[2].read_text().splitlines()
    paths[2].write_text("\n".join(lines[:100] + lines[108:]) + "\n")  # 8 packets lost
    with pytest.warns(UserWarning, match=r"bridged 1 gap\(s\).*0.09 s"):
        res = ingest([tmp_path / "mt"], skeleton=skel, steps=0)
    assert res.demonstration.metadata["gaps_bridged"] == 1
    assert np.max(np.abs(res.demonstration.angles - theta)) < 0.05
    with pytest.raises(DataError, match=r"00B421A2 \(.*\): no data for 0.09 s after line 100.*--max-gap"):
        ingest([tmp_path / "mt"], skeleton=skel, steps=0, max_gap=0.05)


def test_missing_sensor_and_zero_orientation(tmp_path, theta):
    paths = H.write_mtmanager_set(tmp_path / "mt", theta)
    skel = H.mapping_toml(tmp_path / "lab.toml")
    paths[1].unlink()
    with pytest.raises(InputError, match="no sensor stream for segment.s. head of skeleton lab"):
        ingest([tmp_path / "mt"], skeleton=skel)
    sensors = H.sensor_recording(theta[:50])
    streams = {f"/imu/{seg}": (np.arange(50) / 100, rot.as_quat()) for seg, rot in sensors.items()}
    streams["/imu/head"] = (np.arange(50) / 100, np.zeros((50, 4)))
    H.write_imu_bag(tmp_path / "zero", streams)
    with pytest.raises(NoOrientationError, match=r"/imu/head .*segment 'head'.*carries no orientation"):
        ingest([tmp_path / "zero"])


def test_gimbal_lock_warning_counts_frames(tmp_path):
    n = 200
    theta = np.zeros((n, 16))
    theta[20:, ROBOT_JOINTS.index("r_shoulder_flexion")] = np.linspace(0, np.deg2rad(89), n - 20)
    theta[:, ROBOT_JOINTS.index("r_shoulder_abduction")] = np.where(np.arange(n) >= 20, 0.2, 0.0)
    H.write_segment_bag(tmp_path / "bag", theta)
    expected = int(np.sum(np.abs(theta[:, 10]) > np.pi / 2 - kin.GIMBAL_MARGIN))
    with pytest.warns(UserWarning, match=f"right_shoulder: .*gimbal lock.* in {expected} of {n} frames"):
        demo = ingest([tmp_path / "bag"], steps=0, heading="world", allow_constant=True).demonstration
    assert json.loads(demo.metadata["gimbal_lock_frames"]) == {"right_shoulder": expected}


def test_heading_rule_from_a_skeleton_file(tmp_path, theta):
    """A demonstrator facing away from the world's x axis, heading from the torso sensor's axis."""
    psi = -1.1
    rng = np.random.default_rng(5)
    segs = kin.segment_orientations_from_joint_angles(theta, H.SKELETON, heading=Rotation.from_euler("z", psi))
    offsets = {s: Rotation.random(random_state=int(rng.integers(1 << 30))) for s in segs}
    offsets["torso"] = (Rotation.from_euler("y", -np.pi / 2) * Rotation.from_euler("z", 0.3)).inv()
    sensors = kin.sensor_orientations_from_segments(
        segs, {s: offsets[s] for s in H.SKELETON.used_segments})
    H.write_orientation_csv(tmp_path / "rec.csv", np.arange(300) / 100.0, sensors)
    skel = tmp_path / "facing.toml"
    skel.write_text('extends = "default"\n[calibration]\nheading = "torso:-z"\n')
    demo = ingest([tmp_path / "rec.csv"], skeleton=skel, steps=0).demonstration
    np.testing.assert_allclose(demo.angles, theta, atol=1e-9)


# ----------------------------------------------------------------------------- kinesthetic


def test_kinesthetic_bag_marks_unrecorded_joints(tmp_path):
    t = np.arange(0, 2.0, 0.001)  # 1000 Hz encoders
    arms = {j: 0.5 * np.sin(2 * np.pi * (k + 1) * t / 4) for k, j in enumerate(ARM_JOINTS)}
    H.write_joint_bag(tmp_path / "k", t, arms)
    res = ingest([tmp_path / "k"])
    demo = res.demonstration
    assert demo.modality == "kinesthetic" and demo.n_samples == 100
    assert res.native_rate == pytest.approx(1000.0)
    assert [n for n, r in zip(demo.joint_names, demo.recorded) if not r] == ["waist_yaw", "head_pan",
                                                                           "head_tilt", "head_roll"]
    assert np.isnan(demo.angles[:, 0]).all()
    col = ROBOT_JOINTS.index("r_hand")
    np.testing.assert_allclose(demo.angles[:, col], np.interp(demo.time, t, arms["r_hand"]), atol=1e-9)


def test_kinesthetic_csv_with_rename_table(tmp_path):
    t = np.arange(0, 1, 0.01)
    p = tmp_path / "k.csv"
    rows = ["time,LSP,LEP,EXTRA"] + [f"{ti!r},{math.sin(ti)!r},{math.cos(ti)!r},1" for ti in t.tolist()]
    p.write_text("\n".join(rows) + "\n")
    skel = tmp_path / "hoap.toml"
    skel.write_text('extends = "default"\n[kinesthetic.rename]\nLSP = "l_shoulder_flexion"\n'
                    'LEP = "l_elbow_flexion"\n')
    with pytest.warns(UserWarning, match="EXTRA"):
        demo = ingest([p], skeleton=skel, steps=0, modality="kinesthetic").demonstration
    assert demo.recorded.sum() == 2
    np.testing.assert_allclose(demo.angles[:, ROBOT_JOINTS.index("l_elbow_flexion")], np.cos(t))
    native = ingest([p], steps=0).demonstration  # no robot joint name: the log's own names (issue 12)
    assert native.joint_names == ("LSP", "LEP", "EXTRA") and native.recorded.all()
    np.testing.assert_allclose(native.angles[:, 1], np.cos(t))


def test_mixed_inputs_are_refused(tmp_path, theta):
    H.write_segment_bag(tmp_path / "bag", theta[:50])
    t = np.arange(0, 0.5, 0.01)
    (tmp_path / "k.csv").write_text("time,l_hand\n" + "\n".join(f"{x},0" for x in t) + "\n")
    with pytest.raises(InputError, match="mix"):
        ingest([tmp_path / "bag", tmp_path / "k.csv"])


def test_options_are_checked(tmp_path, theta):
    H.write_segment_bag(tmp_path / "bag", theta[:50])
    # One door: the options refuse a setting when they are made, naming the parameter.
    for kwargs, said in ((dict(steps=1), "steps 1: must be 0"), (dict(fmt="nope"), "fmt nope: must be one of"),
                         (dict(max_gap=-1.0), "max_gap -1.0: must be between"),
                         (dict(rate=float("nan")), "rate nan: must be a finite number"),
                         (dict(clock="wall"), "clock wall: must be one of"), (dict(jobs=0), "jobs 0: must be")):
        with pytest.raises(SettingError, match=said):
            IngestOptions(**kwargs)
        with pytest.raises(SettingError, match=said):
            ingest([tmp_path / "bag"], **kwargs)
    with pytest.raises(InputError, match="--heading must be"):
        IngestOptions(heading="torso")
    rule = IngestOptions(heading="torso:-z").heading  # parsed once, into a typed rule
    assert (rule.method, rule.segment, rule.axis, rule.vector, str(rule)) == ("axis", "torso", "-z", (0, 0, -1),
                                                                            "torso:-z")
    with pytest.raises(InputError, match="does not exist"):
        ingest([tmp_path / "nope.bag"])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert ingest([tmp_path / "bag"], steps=0, heading="world").demonstration.n_samples == 50


def test_progress_callback_and_memory_per_message(tmp_path):
    """Long bags: progress is reported, and memory grows by tens of bytes per message, not kilobytes."""
    import tracemalloc

    peaks = {}
    for seconds in (5, 40):
        theta = H.gesture_angles(int(seconds * 100), seed=1)
        bag = H.write_segment_bag(tmp_path / f"b{seconds}", theta)
        calls = []
        tracemalloc.start()
        ingest([bag], progress=lambda done, total, _what, _c=calls: _c.append((done, total)))
        peaks[seconds] = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        n = theta.shape[0] * 8
        assert calls[-1] == (n, n)
        assert len(calls) == n // 20000 + 1
    per_message = (peaks[40] - peaks[5]) / ((40 - 5) * 100 * 8)
    assert per_message < 250, per_message  # a deserialised message kept in a list costs > 1000


def test_split_bags_are_joined_on_one_clock(tmp_path, theta):
    sensors = H.sensor_recording(theta, seed=3)
    t = np.arange(300) / 100.0
    first, second = slice(0, 150), slice(150, 300)
    for name, part, t0 in (("a.bag", first, 1_700_000_000.0), ("b.bag", second, 1_700_000_001.5)):
        H.write_imu_bag(tmp_path / name, {f"/imu/{s}": (t[part] - t[part][0], r[part].as_quat())
                                          for s, r in sensors.items()}, ros2=False, t0=t0)
    demo = ingest([tmp_path / "a.bag", tmp_path / "b.bag"], steps=0).demonstration
    assert demo.n_samples == 300
    np.testing.assert_allclose(demo.angles, theta, atol=1e-9)
    assert "a.bag" in demo.source and "b.bag" in demo.source


def test_map_option_selects_mvn_segments(tmp_path, theta):
    sensors = H.sensor_recording(theta[::10], seed=4)
    labels = [f"Sensor{k}" for k in range(len(sensors))]
    quats = np.stack([r.as_quat() for r in sensors.values()], axis=1)
    p = H.write_mvnx(tmp_path / "s.mvnx", labels, quats, rate=10.0)
    mapping = dict(zip(labels, sensors))
    # sensor-like orientations in an MVNX file: the MVN-frame heading rule does not apply
    demo = ingest([p], steps=0, calibration_frames=2, mapping=mapping, heading="world").demonstration
    np.testing.assert_allclose(demo.angles, theta[::10], atol=1e-9)


def test_short_overlap_is_reported(tmp_path, theta):
    sensors = H.sensor_recording(theta, seed=5)
    t = np.arange(300) / 100.0
    streams = {f"/imu/{s}": (t, r.as_quat()) for s, r in sensors.items()}
    streams["/imu/head"] = (t[:120], sensors["head"][:120].as_quat())
    H.write_imu_bag(tmp_path / "bag", streams)
    with pytest.warns(UserWarning, match=r"keeps 1.19 s of the longest stream's 2.99 s.*/imu/head .* ends first"):
        demo = ingest([tmp_path / "bag"], steps=0).demonstration
    assert demo.n_samples == 120
