"""The sample-data generator: gestures, variation, simulated sensors, real formats, determinism."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gesturecli.errors import DataError
from gesturecli.ingest.pipeline import ingest
from gesturecli.joints import ROBOT_JOINTS
from gesturecli.sampledata import generate as gen
from gesturecli.sampledata import recording as rec
from gesturecli.sampledata import variation as var
from gesturecli.sampledata.gestures import GESTURES, JOINT_RANGES_DEG, get_gesture, smooth_profile
from gesturecli.sampledata.writers import XSENS_HEADER

from conftest import assert_clean_error, run_cli

S = np.linspace(0.0, 1.0, 2001)


def _rms_deg(a: np.ndarray, axis=None) -> np.ndarray:
    return np.rad2deg(np.sqrt(np.nanmean(np.asarray(a) ** 2, axis=axis)))


@pytest.fixture(scope="module")
def one_gesture(tmp_path_factory) -> Path:
    """sample data of gesture 2 (both arms move), training slots and the held-back one."""
    root = tmp_path_factory.mktemp("sd")
    gen.generate(root, seed=0, gestures=["stop-clock-foul"])
    gen.generate(root / "held", seed=0, gestures=[2], held_back=True)
    return root


# ----------------------------------------------------------------------------- gestures


def test_ten_gestures_start_and_end_at_rest_inside_the_ranges():
    assert [g.number for g in GESTURES] == list(range(1, 11))
    assert len({g.name for g in GESTURES}) == 10
    for g in GESTURES:
        assert g.phases[0] == 0.0 and g.phases[-1] == 1.0 and np.all(np.diff(g.phases) > 0)
        a = g.angles(S)
        np.testing.assert_allclose(a[[0, -1]], 0.0, atol=1e-12)
        # with the demonstrations' +10 % amplitude the angles stay in the ranges
        for j, name in enumerate(ROBOT_JOINTS):
            lo, hi = np.deg2rad(JOINT_RANGES_DEG[name])
            assert 1.1 * a[:, j].max() <= hi + 1e-9 and 1.1 * a[:, j].min() >= lo - 1e-9, (g.name, name)
        # at rest at both ends: velocity zero
        v = np.gradient(a, S, axis=0)
        assert np.max(np.abs(v[[0, -1]])) < 0.05


def test_gestures_are_clearly_distinct():
    trajs = [g.angles(S) for g in GESTURES]
    for i in range(10):
        for k in range(i + 1, 10):
            assert _rms_deg(trajs[i] - trajs[k]) > 5.0, (GESTURES[i].name, GESTURES[k].name)


def test_smooth_profile_passes_through_the_keyframes_without_overshoot():
    knots = np.array([0.0, 0.3, 0.5, 0.8, 1.0])
    values = np.array([[0.0], [1.0], [0.2], [0.2], [0.0]])
    p = smooth_profile(knots, values, S)
    np.testing.assert_allclose(smooth_profile(knots, values, knots), values, atol=1e-12)
    for k in range(len(knots) - 1):  # monotone between keyframes (PCHIP velocities)
        seg = p[(S >= knots[k]) & (S <= knots[k + 1]), 0]
        lo, hi = sorted(values[k:k + 2, 0])
        assert seg.min() >= lo - 1e-12 and seg.max() <= hi + 1e-12
    # continuous velocity at the knots, zero at a local extremum (0.3) and on a plateau
    v = np.gradient(p[:, 0], S)
    for knot in knots[1:-1]:
        i = int(np.searchsorted(S, knot))
        assert abs(v[i - 2] - v[i + 2]) < 0.1
    assert abs(v[int(np.searchsorted(S, 0.3))]) < 0.05


def test_get_gesture_by_name_or_number_and_unknown():
    assert get_gesture("time-in").number == 3
    assert get_gesture(3).name == get_gesture("03").name == get_gesture("03-time-in").name == "time-in"
    with pytest.raises(DataError, match="no gesture 'jump'"):
        get_gesture("jump")


# ----------------------------------------------------------------------------- variation


def test_time_warp_is_monotone_and_keeps_the_ends():
    u = np.linspace(0, 1, 501)
    for w1, w2 in ((0.15, 0.08), (-0.15, 0.08), (0.15, -0.08), (-0.15, -0.08)):
        s = var.time_warp(u, w1, w2)
        assert s[0] == 0.0 and s[-1] == pytest.approx(1.0)
        assert np.all(np.diff(s) > 0)


def test_variation_draws_stay_in_their_ranges():
    rng = np.random.default_rng(3)
    draws = [var.draw_variation(rng) for _ in range(300)]
    durations = np.array([v.duration for v in draws])
    assert durations.min() >= 1.8 and durations.max() <= 2.6 and np.ptp(durations) > 0.5
    scales = np.array([v.scale for v in draws])
    assert scales.min() > 0.89 and scales.max() < 1.11
    offsets = np.rad2deg(np.array([v.offset for v in draws]))
    assert np.std(offsets) == pytest.approx(1.5, rel=0.1)
    assert all(0.4 <= v.rest_before <= 0.5 for v in draws)


def test_kinesthetic_joints_move_one_after_the_other():
    g = get_gesture("cancel-score")
    v = var.Variation(2.0, (0.0, 0.0), np.ones(16), np.zeros(16), 0.0, 0.0)
    t = np.linspace(0, 2.0, 4001)
    names = var.kinesthetic_joints(g)
    assert names == tuple(j for j in var.KINESTHETIC_JOINTS)  # both arms, no hands
    k = var.kinesthetic_angles(g, v, t)
    human = var.demonstration_angles(g, v, t)[:, [ROBOT_JOINTS.index(n) for n in names]]
    first, second = names.index("l_shoulder_flexion"), names.index("l_elbow_flexion")
    # in the first segment the shoulder starts before the elbow, which is still at rest then
    s = var.phase_of(t, v)
    moving = np.abs(np.gradient(k, t, axis=0)) > 1e-3
    start = [int(np.argmax(moving[:, j])) for j in (first, second)]
    assert start[0] < start[1] and s[start[1]] > 0.05
    # sharper: higher peak velocities than the human's smooth profile
    assert np.abs(np.gradient(k, t, axis=0)).max() > 1.3 * np.abs(np.gradient(human, t, axis=0)).max()
    # and the teacher's correction: larger, elbows bent more
    assert k[:, second].max() > human[:, second].max() + np.deg2rad(5)
    # single-arm gestures record one arm
    assert all(n.startswith("r_") for n in var.kinesthetic_joints(get_gesture("time-in")))


def test_quantise_to_encoder_steps():
    x = np.array([0.0, 0.1234567, -1.0])
    q = var.quantise(x)
    steps = q / var.ENCODER_RESOLUTION
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-9)
    assert np.max(np.abs(q - x)) <= var.ENCODER_RESOLUTION / 2 + 1e-15


# ----------------------------------------------------------------------------- simulated sensors


def test_orientation_noise_has_the_stated_rms_and_jitter():
    rng = np.random.default_rng(0)
    n = 200_000
    noise = rec.orientation_noise(rng, n)
    angle = np.rad2deg(noise.magnitude())
    assert np.sqrt(np.mean(angle**2)) == pytest.approx(rec.NOISE_DEG, rel=0.1)
    # sample to sample, the drift barely moves: the steps are the jitter (sqrt 2 x per sample)
    steps = np.rad2deg(np.diff(noise.as_rotvec(), axis=0))
    step_rms = np.sqrt(np.mean(np.sum(steps**2, axis=1)))
    assert step_rms == pytest.approx(np.sqrt(2) * rec.NOISE_JITTER_DEG, rel=0.1)


def test_sensor_recording_without_noise_gives_back_the_joint_angles_exactly():
    from gesturecli.ingest import joint_angles as kin
    from gesturecli.ingest.skeleton import load_skeleton

    g = get_gesture("beckoning-in")
    rng = np.random.default_rng(5)
    r = rec.sensor_recording(g, var.draw_variation(rng), rng, noise_deg=0.0)
    assert set(r.quat) == set(rec.SEGMENTS)
    assert np.allclose(np.diff(r.time), 0.01)
    rots = {k: Rotation.from_quat(q) for k, q in r.quat.items()}
    neutral = kin.neutral_orientations(rots, 20)
    segments = kin.calibrate(rots, kin.mounting_offsets(neutral, Rotation.identity()))
    angles = kin.joint_angles_from_segment_orientations(segments, load_skeleton("default")).angles
    np.testing.assert_allclose(angles, r.angles, atol=1e-7)


# ----------------------------------------------------------------------------- files


def test_generate_is_deterministic_and_seeded(tmp_path):
    gen.generate(tmp_path / "a", seed=4, gestures=["time-in"])
    gen.generate(tmp_path / "b", seed=4, gestures=["time-in"])
    gen.generate(tmp_path / "c", seed=5, gestures=["time-in"])
    files_a = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*") if p.is_file())
    files_b = sorted(p.relative_to(tmp_path / "b") for p in (tmp_path / "b").rglob("*") if p.is_file())
    assert files_a == files_b and len(files_a) > 15
    for rel in files_a:
        assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes(), rel
    differ = [rel for rel in files_a if rel.suffix in (".bag", ".mcap", ".txt")
              and (tmp_path / "a" / rel).read_bytes() != (tmp_path / "c" / rel).read_bytes()]
    assert len(differ) >= 10  # another seed, other recordings


def test_a_gesture_is_independent_of_the_others_generated(tmp_path, one_gesture):
    gen.generate(tmp_path, seed=0, gestures=["stop-clock-foul", "cancel-score"])
    for p in (one_gesture / "02-stop-clock-foul").rglob("*"):
        if p.is_file():
            assert p.read_bytes() == (tmp_path / p.relative_to(one_gesture)).read_bytes()


def test_folder_layout_manifest_and_readme(one_gesture):
    folder = one_gesture / "02-stop-clock-foul"
    names = sorted(p.name for p in folder.iterdir())
    assert names == ["1-imu", "2-xsens", "3-imu.bag", "4-joints.bag", "5-joints", "6-joints.bag"]
    assert sorted(p.name for p in (folder / "1-imu").iterdir()) == ["1-imu.mcap", "metadata.yaml"]
    assert len(list((folder / "2-xsens").glob("MT_*_00B43A1?.txt"))) == 8
    manifest = json.loads((one_gesture / "manifest.json").read_text())
    entries = manifest["demonstrations"]
    assert [e["slot"] for e in entries] == [1, 2, 3, 4, 5, 6]
    for e in entries:
        rate = 100.0 if e["modality"] == "sensors" else 1000.0
        assert e["rate"] == rate
        assert e["samples"] == pytest.approx(e["duration"] * rate + 1, abs=1)
        assert 1.8 <= e["motion_duration"] <= 2.6
        assert e["duration"] > e["motion_duration"]
    readme = (one_gesture / "README.md").read_text()
    for e in entries:
        assert f"`{e['path']}`" in readme
    held = json.loads((one_gesture / "held" / "manifest.json").read_text())["demonstrations"]
    assert [(e["slot"], e["training"]) for e in held] == [(7, False)]
    assert (one_gesture / "held" / "02-stop-clock-foul" / "7-heldback-imu" / "metadata.yaml").exists()


def test_xsens_exports_look_like_mt_manager_2022(one_gesture):
    path = sorted((one_gesture / "02-stop-clock-foul" / "2-xsens").glob("*.txt"))[0]
    lines = path.read_text(encoding="ascii").splitlines()
    device = path.stem.rsplit("_", 1)[1]
    header = [h.format(device_id=device) for h in XSENS_HEADER]
    assert lines[:len(header)] == header and all(h.startswith("// ") for h in header)
    assert lines[len(header)].split("\t") == ["PacketCounter", "SampleTimeFine", "Quat_q0", "Quat_q1",
                                              "Quat_q2", "Quat_q3"]
    rows = [ln.split("\t") for ln in lines[len(header) + 1:]]
    assert all(len(r[0]) == 5 for r in rows)
    ticks = np.array([int(r[1]) for r in rows])
    assert np.all(np.diff(ticks) == 100)  # 100 Hz in 10 kHz ticks
    quat = np.array([[float(x) for x in r[2:]] for r in rows])
    np.testing.assert_allclose(np.linalg.norm(quat, axis=1), 1.0, atol=5e-6)


def _truth(gesture_name: str, slot_index: int, seed: int = 0):
    """The recording generate() wrote for a slot, simulated again from the same generator."""
    g = get_gesture(gesture_name)
    slot = gen.SLOTS[slot_index - 1]
    rng = gen.slot_rng(seed, g, slot)
    if slot.modality == "sensors":
        return rec.sensor_recording(g, var.draw_variation(rng), rng)
    return rec.kinesthetic_recording(g, var.draw_variation(rng, rest_before=(0.1, 0.2),
                                                           rest_after=(0.1, 0.2)))


@pytest.mark.parametrize("slot", [1, 2, 3, 7])
def test_sensor_files_give_the_joint_angles_back_through_ingest(one_gesture, slot):
    folder = one_gesture / ("held" if slot == 7 else "") / "02-stop-clock-foul"
    path = folder / gen.SLOTS[slot - 1].name
    skel = one_gesture / gen.XSENS_SKELETON if slot == 2 else None
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no gap, gimbal lock or calibration warning
        res = ingest([path], skeleton=skel, steps=0, calibration_frames=40, gesture="stop")
    demo = res.demonstration
    truth = _truth("stop-clock-foul", slot)
    assert demo.modality == "sensors" and demo.recorded.all() and demo.joint_names == ROBOT_JOINTS
    assert demo.n_samples == truth.time.size
    np.testing.assert_allclose(demo.time - demo.time[0], truth.time, atol=1e-6)
    err = demo.angles - truth.angles
    # within the noise: 1.5 deg RMS per sensor (about 0.9 deg per axis), two sensors per joint,
    # so about 1.2 deg per joint angle, plus the calibration on 0.4 s of drift
    assert _rms_deg(err) < 2.0
    assert np.all(_rms_deg(err, axis=0) < 3.5)


@pytest.mark.parametrize("slot", [4, 5, 6])
def test_kinesthetic_files_give_the_encoder_angles_through_ingest(one_gesture, slot):
    path = one_gesture / "02-stop-clock-foul" / gen.SLOTS[slot - 1].name
    demo = ingest([path], steps=0).demonstration
    truth = _truth("stop-clock-foul", slot)
    assert demo.modality == "kinesthetic" and demo.n_samples == truth.time.size
    recorded = [ROBOT_JOINTS[i] for i in np.flatnonzero(demo.recorded)]
    assert recorded == list(truth.joint_names) and len(recorded) == 10
    cols = [ROBOT_JOINTS.index(n) for n in truth.joint_names]
    np.testing.assert_allclose(demo.angles[:, cols], truth.position, atol=1e-12)
    assert np.all(np.isnan(demo.angles[:, ~demo.recorded]))
    np.testing.assert_allclose(np.diff(demo.time), 0.001, atol=1e-9)


def test_cli_sample_data(tmp_path):
    proc = run_cli("sample-data", tmp_path / "sd", "--gestures", "8", "--seed", "2")
    assert proc.returncode == 0, proc.stderr
    assert "wrote 6 demonstrations of 1 gesture(s)" in proc.stderr
    assert (tmp_path / "sd" / "08-deliberate-foot-ball" / "6-joints.bag").is_file()
    bad = run_cli("sample-data", tmp_path / "other", "--gestures", "cancel-score,jump")
    assert_clean_error(bad, 2)  # usage: an invalid option value (issue 29)
    assert "no gesture 'jump'" in bad.stderr and not (tmp_path / "other").exists()
    assert_clean_error(run_cli("sample-data", tmp_path / "missing" / "sd"), 7)
