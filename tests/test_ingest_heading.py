"""Heading estimated from the hinge joints, and functional hinge axes (issue 11, part 1).

* the angles do not depend on which way the demonstrator faced (a rotation of every sensor
  about the vertical), on synthetic recordings and on the real thigh/shank pair;
* a synthetic leg and arm with mounting offsets, a flexion axis a few degrees off the segment
  axes and a random facing: the flexion comes back within 2 degrees, the cross-talk under 5;
* the heading rules: refused with a message saying what to add, ``world`` on request only,
  recorded in the metadata.
"""

from __future__ import annotations

import functools
import warnings
from dataclasses import replace

import ingest_helpers as H
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from gesturecli.errors import DataError
from gesturecli.ingest import joint_angles as kin
from gesturecli.ingest import xsens
from gesturecli.ingest.pipeline import ingest
from gesturecli.ingest.skeleton import load_skeleton, skeleton_from_dict
from gesturecli.sampledata.recording import orientation_noise

LEG_FILES = ("MT_012005D6_031-000_00B421AF.txt", "MT_012005D6_031-000_00B4227B.txt")
LEG_MAP = {"00B421AF": "shank", "00B4227B": "thigh"}  # opensim-core's XsensDataReader test


def _ingest_csv(tmp_path, name: str, time: np.ndarray, sensors: dict, **kw):
    path = H.write_orientation_csv(tmp_path / f"{name}.csv", time, sensors)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ingest([path], steps=0, **kw)


def _turned(sensors: dict, psi: float) -> dict:
    q = Rotation.from_euler("z", psi)
    return {k: q * r for k, r in sensors.items()}


@settings(max_examples=10, deadline=None, derandomize=True)
@given(psi=st.floats(-np.pi, np.pi), facing=st.floats(-np.pi, np.pi), seed=st.integers(0, 1000))
def test_angles_do_not_depend_on_the_facing(tmp_path_factory, psi, facing, seed):
    """Every sensor turned by one rotation about the vertical: the same angles (0.1 deg), and the truth."""
    tmp = tmp_path_factory.mktemp("facing")
    theta = H.gesture_angles(240, seed=seed)
    sensors = H.sensor_recording(theta, seed=seed, heading=facing)
    t = np.arange(240) / 100.0
    a = _ingest_csv(tmp, "a", t, sensors)
    b = _ingest_csv(tmp, "b", t, _turned(sensors, psi))
    assert a.demonstration.metadata["heading_method"] == "hinge"
    np.testing.assert_allclose(np.degrees(b.demonstration.angles), np.degrees(a.demonstration.angles),
                               atol=0.1)
    np.testing.assert_allclose(a.demonstration.angles, theta, atol=1e-6)
    turn = np.radians(b.demonstration.metadata["heading_deg"] - a.demonstration.metadata["heading_deg"])
    assert abs(np.angle(np.exp(1j * (turn - psi)))) < 1e-6


def test_world_heading_mixes_the_angles_of_a_turned_demonstrator(tmp_path):
    """The old default: facing 120 deg away from the world's x axis, flexion leaks into the others."""
    theta = H.gesture_angles(240, seed=4)
    sensors = H.sensor_recording(theta, seed=4, heading=np.radians(120))
    t = np.arange(240) / 100.0
    world = _ingest_csv(tmp_path, "w", t, sensors, heading="world")
    assert world.demonstration.metadata["heading_method"] == "world"
    assert np.max(np.abs(world.demonstration.angles - theta)) > np.radians(20)
    auto = _ingest_csv(tmp_path, "a", t, sensors)
    assert auto.demonstration.metadata["heading_deg"] == pytest.approx(120, abs=1e-6)


@functools.lru_cache(maxsize=1)
def _real_leg(folder):
    streams = [xsens.read_mtmanager(folder / "xsens-mtmanager" / f) for f in LEG_FILES]
    t = streams[0].time
    assert np.array_equal(t, streams[1].time)
    return t, {LEG_MAP[s.name]: Rotation.from_quat(s.quat) for s in streams}


@pytest.fixture
def real_leg(realdata):
    """The real MT Manager thigh/shank pair as sensor orientations on their common clock."""
    return _real_leg(realdata)


@pytest.mark.parametrize("psi", [0.7, -2.4, 3.0])
def test_real_leg_angles_do_not_depend_on_the_facing(tmp_path, real_leg, psi):
    t, sensors = real_leg
    a = _ingest_csv(tmp_path, "a", t, sensors, skeleton="leg")
    b = _ingest_csv(tmp_path, "b", t, _turned(sensors, psi), skeleton="leg")
    assert a.demonstration.metadata["heading_method"] == "hinge"
    np.testing.assert_allclose(np.degrees(b.demonstration.angles), np.degrees(a.demonstration.angles),
                               atol=0.1)


def test_real_knee_functional_axis_removes_the_rotation_at_peak_flexion(tmp_path, real_leg):
    """The real knee: the knee rotation at the top 5 % of flexion, 28 deg -> under 5 deg."""
    t, sensors = real_leg
    leg = load_skeleton("leg")
    func = replace(leg, joints=tuple(replace(j, functional=True) if j.name == "knee" else j
                                     for j in leg.joints))
    out = {}
    for name, skel in (("segment", leg), ("functional", func)):
        demo = _ingest_csv(tmp_path, name, t, sensors, skeleton=skel).demonstration
        names = list(demo.joint_names)
        flex, z = (np.degrees(demo.angles[:, names.index(k)]) for k in ("knee_flexion", "knee_z"))
        top = flex >= np.percentile(flex, 95)
        out[name] = (np.percentile(flex, 95) - np.percentile(flex, 5), abs(np.median(z[top])))
    assert out["segment"][0] > 45 and out["segment"][1] > 20  # measured: 52.5 deg, 28.5 deg
    assert out["functional"][0] > out["segment"][0] and out["functional"][1] < 5  # 57.7, 1.5


# ----------------------------------------------------------------------------- synthetic hinge chains


def _chain_skeleton(kind: str, functional: bool):
    prox, dist, sign = ("thigh", "shank", 1) if kind == "leg" else ("upper_arm", "forearm", -1)
    return skeleton_from_dict({
        "name": kind,
        "segments": {prox: {}, dist: {}},
        "joints": [
            {"name": "root", "proximal": "world", "distal": prox, "sequence": "YXZ",
             "dofs": [{"angle": a, "robot_joint": f"root_{a}"} for a in "yxz"]},
            {"name": "hinge", "proximal": prox, "distal": dist, "sequence": "YXZ", "hinge": "y",
             "functional": functional,
             "dofs": [{"angle": "y", "robot_joint": "flexion", "sign": sign},
                      {"angle": "x", "robot_joint": "cross_x"}, {"angle": "z", "robot_joint": "cross_z"}]},
        ],
    })


def _chain_recording(kind: str, seed: int, n: int = 400, noise: bool = True):
    """Noisy sensors of a thigh/shank (or upper arm/forearm) whose hinge axis is 3 to 6 deg off y."""
    rng = np.random.default_rng(seed)
    s = np.clip((np.arange(n) - 30) / (n - 60), 0, 1)
    flexion = np.radians(rng.uniform(60, 110)) * np.sin(np.pi * s) ** 2 * (0.8 + 0.2 * np.sin(6 * s))
    tilt = np.radians(rng.uniform(3, 6))
    toward = rng.uniform(0, 2 * np.pi)  # the axis leans toward x and z by this mix
    axis = Rotation.from_rotvec(tilt * np.array([np.cos(toward), 0.0, np.sin(toward)])).apply([0, 1, 0])
    sign = 1 if kind == "leg" else -1
    root = Rotation.from_euler("YXZ", np.column_stack([
        -np.radians(30) * np.sin(np.pi * s), np.radians(8) * np.sin(2 * np.pi * s), np.radians(10) * s]))
    facing = Rotation.from_euler("z", rng.uniform(-np.pi, np.pi))
    prox = facing * root
    dist = prox * Rotation.from_rotvec(sign * flexion[:, None] * axis)
    offsets = [Rotation.random(random_state=int(rng.integers(1 << 30))) for _ in range(2)]
    names = ("thigh", "shank") if kind == "leg" else ("upper_arm", "forearm")
    # each sensor's orientation filter errs by 1.5 deg RMS (the paper's X-Sens precision)
    errs = [orientation_noise(rng, n) if noise else Rotation.identity(n) for _ in range(2)]
    sensors = {names[0]: errs[0] * prox * offsets[0].inv(), names[1]: errs[1] * dist * offsets[1].inv()}
    return np.arange(n) / 100.0, sensors, flexion


@pytest.mark.parametrize("kind", ["leg", "arm"])
@pytest.mark.parametrize("seed", range(4))
def test_synthetic_hinge_with_a_tilted_axis(tmp_path, kind, seed):
    """Exact orientations: flexion within 2 deg of the truth and cross-talk under 5 deg, every frame."""
    t, sensors, flexion = _chain_recording(kind, seed, noise=False)
    err = _hinge_errors(tmp_path, kind, t, sensors, flexion, functional=True)
    assert np.max(np.abs(err["flexion"])) < 2 and np.max(np.abs(err["cross"])) < 5  # measured 0.00, 0.00
    # the segments' own axes: the flexion is still right, the tilt leaks (measured up to 5.5 deg)
    plain = _hinge_errors(tmp_path, kind, t, sensors, flexion, functional=False)
    assert np.max(np.abs(plain["flexion"])) < 2 and np.max(np.abs(plain["cross"])) > 1


@pytest.mark.parametrize("kind", ["leg", "arm"])
@pytest.mark.parametrize("seed", range(4))
def test_synthetic_hinge_with_sensor_noise(tmp_path, kind, seed):
    """Sensors erring by 1.5 deg RMS each: cross-talk under 5 deg on every frame, and the flexion
    as good as the two sensors allow (their relative error is about 2.1 deg RMS)."""
    t, sensors, flexion = _chain_recording(kind, seed, noise=True)
    err = _hinge_errors(tmp_path, kind, t, sensors, flexion, functional=True)
    assert np.sqrt(np.mean(err["flexion"] ** 2)) < 3  # measured 2.1 deg RMS at most
    assert np.max(np.abs(err["cross"])) < 5  # measured 4.0 deg at most


def _hinge_errors(tmp_path, kind, t, sensors, flexion, functional: bool) -> dict:
    """Errors (deg) of the recovered flexion and the cross-talk (both other angles, stacked)."""
    demo = _ingest_csv(tmp_path, "h", t, sensors, skeleton=_chain_skeleton(kind, functional)).demonstration
    assert demo.metadata["heading_method"] == "hinge"
    names = list(demo.joint_names)
    a = np.degrees(demo.angles)
    return {"flexion": a[:, names.index("flexion")] - np.degrees(flexion),
            "cross": np.r_[a[:, names.index("cross_x")], a[:, names.index("cross_z")]]}


# ----------------------------------------------------------------------------- the estimators


def test_functional_axes_of_a_pure_hinge():
    axis = Rotation.from_euler("xz", [4, -3], degrees=True).apply([0, 1, 0])
    rel = Rotation.from_rotvec(np.linspace(0, 1.5, 50)[:, None] * axis)
    found = kin.functional_hinge_axes(rel, "y")
    np.testing.assert_allclose(found.proximal, axis, atol=1e-12)
    np.testing.assert_allclose(found.distal, axis, atol=1e-12)
    assert found.tilt_deg == pytest.approx(np.degrees(np.arccos(axis[1])))
    c1, c2 = kin.functional_frames(found, "y")
    euler = kin.cardan_angles(c1.inv() * rel * c2, "YXZ")
    np.testing.assert_allclose(euler[:, 1:], 0, atol=1e-12)
    np.testing.assert_allclose(euler[:, 0], np.linspace(0, 1.5, 50), atol=1e-12)


def test_heading_from_hinges_needs_bending_and_hinge_like_motion():
    skel = load_skeleton("leg")
    still = {"knee": Rotation.from_rotvec(np.linspace(0, 0.2, 50)[:, None] * [0, 1, 0])}
    found, why = kin.heading_from_hinges(still, skel)
    assert found is None and "bend less than 20 deg" in why
    rng = np.random.default_rng(0)
    wobble = {"knee": Rotation.from_rotvec(rng.normal(0, 0.8, (200, 3)))}
    found, why = kin.heading_from_hinges(wobble, skel)
    assert found is None


def test_heading_refusal_says_what_to_add(tmp_path):
    theta = np.zeros((200, 16))
    sensors = H.sensor_recording(theta + 1e-3 * np.sin(np.arange(200))[:, None], seed=1)
    with pytest.raises(DataError, match=r"hinge = \"y\".*forward.*--heading world"):
        _ingest_csv(tmp_path, "still", np.arange(200) / 100.0, sensors)
    # with the skeleton's forward rule the same recording ingests
    skel = tmp_path / "fwd.toml"
    skel.write_text('extends = "default"\n[calibration]\nforward = "torso:x"\n')
    res = _ingest_csv(tmp_path, "still2", np.arange(200) / 100.0, sensors, skeleton=skel)
    assert res.demonstration.metadata["heading_method"] == "forward"
    assert "forward" in res.heading and "bend less than" in res.heading


def test_cross_talk_grid_is_the_per_heading_one_bit_for_bit():
    """The heading grid composed with numpy equals scipy's composition per heading exactly."""
    rel = Rotation.random(700, random_state=12)
    grid = np.deg2rad(np.arange(-180.0, 180.0, 5.0))
    for joint in load_skeleton("default").hinges:
        want = np.stack([kin.hinge_cross_talk(rel, joint, p) for p in grid])
        np.testing.assert_array_equal(kin.hinge_cross_talk_grid(rel, joint, grid), want)
