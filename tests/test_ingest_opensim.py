"""Issue 24, section 1: OpenSim lower-body and whole-body sets out of the box.

The shipped ``opensim-body`` and ``opensim-lower`` skeletons (OpenSim body names as segments,
OpenSim coordinates as output joints), chosen by themselves when the sensor map names OpenSim
lower-body bodies; ``only_joints``/``drop_joints`` in an extending skeleton; ``--map`` over an
inherited mapping; the sensor map in an input folder used instead of "unknown format".
"""

from __future__ import annotations

import shutil
import warnings

import ingest_helpers as H
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gesturecli.errors import InputError
from gesturecli.ingest import joint_angles as kin
from gesturecli.ingest import opensense
from gesturecli.ingest.pipeline import ingest
from gesturecli.ingest.skeleton import load_skeleton, select_joints

from conftest import run_cli

#: The sensors of OpenSense's 8-sensor example trial (myIMUMappings.xml): id -> OpenSim body.
OPENSENSE_8 = {"00B42268": "torso", "00B42279": "pelvis", "00B4227D": "tibia_r", "00B4227C": "femur_r",
               "00B421ED": "tibia_l", "00B421EE": "femur_l", "00B421EF": "calcn_r", "00B421E6": "calcn_l"}
TRIAL = "MT_012005D6_009-001"
REAL_PAIR = ("MT_012005D6_031-000_00B421AF.txt", "MT_012005D6_031-000_00B4227B.txt")  # shank, thigh


def gait(n: int = 700, rate: float = 100.0, still: int = 40) -> dict[str, np.ndarray]:
    """OpenSim coordinates of a walk (radians): still, then strides of 1.1 s, the legs in antiphase;
    knees 0..65 deg, hips -20..25 deg (a 45 deg range), ankles -15..10 deg, a little pelvis and lumbar motion."""
    t = np.arange(n) / rate
    on = (t >= still / rate).astype(float)
    p = 2 * np.pi * np.clip(t - still / rate, 0, None) / 1.1
    out = {}
    for side, shift in (("r", 0.0), ("l", np.pi)):
        q = p + shift
        out[f"knee_angle_{side}"] = np.deg2rad(32.5) * (1 - np.cos(q)) * on
        out[f"hip_flexion_{side}"] = np.deg2rad(22.5) * np.sin(q + 0.6) * on
        out[f"hip_adduction_{side}"] = np.deg2rad(4) * np.sin(q) * on
        out[f"ankle_angle_{side}"] = np.deg2rad(12.5) * np.sin(q - 0.8) * on
    out["pelvis_rotation"] = np.deg2rad(5) * np.sin(p) * on
    out["pelvis_list"] = np.deg2rad(3) * np.sin(2 * p) * on
    out["lumbar_extension"] = np.deg2rad(4) * np.sin(2 * p) * on
    return out


def write_trial(folder, skel, theta, ids: dict[str, str], heading_deg: float = -50.0, seed: int = 3) -> list:
    """One MT Manager export per sensor of ``ids`` (id -> segment), random mountings, named as OpenSense's."""
    folder.mkdir(parents=True, exist_ok=True)
    theta = {k: v for k, v in theta.items() if k in skel.robot_joints}
    segs = kin.segment_orientations_from_joint_angles(theta, skel,
                                                      heading=Rotation.from_euler("z", heading_deg, degrees=True))
    rng = np.random.default_rng(seed)
    n = next(iter(theta.values())).size
    paths = []
    for sid, seg in ids.items():
        mount = Rotation.random(random_state=int(rng.integers(1 << 30)))
        rot = segs[seg] * mount
        paths.append(H.write_mtmanager(folder / f"{TRIAL}_{sid}.txt", rot, 1000 + np.arange(n), device=sid))
    return paths


def _quiet(fn, *a, **k):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = fn(*a, **k)
    return out, [str(w.message) for w in caught]


# ----------------------------------------------------------------------------- the shipped skeletons


def test_opensim_skeletons_load_and_name_opensim_coordinates():
    body, lower = load_skeleton("opensim-body"), load_skeleton("opensim-lower")
    assert set(body.segments) == {"pelvis", "femur_r", "tibia_r", "calcn_r", "femur_l", "tibia_l", "calcn_l",
                                  "torso", "humerus_r", "ulna_r", "hand_r", "humerus_l", "ulna_l", "hand_l"}
    assert lower.robot_joints == ("pelvis_tilt", "pelvis_list", "pelvis_rotation", "hip_flexion_r",
                                  "hip_adduction_r", "hip_rotation_r", "knee_angle_r", "ankle_angle_r",
                                  "hip_flexion_l", "hip_adduction_l", "hip_rotation_l", "knee_angle_l",
                                  "ankle_angle_l")
    assert set(lower.segments) == {"pelvis", "femur_r", "tibia_r", "calcn_r", "femur_l", "tibia_l", "calcn_l"}
    assert {"lumbar_extension", "arm_flex_r", "elbow_flex_l", "wrist_flex_r"} <= set(body.robot_joints)
    assert [j.name for j in body.hinges] == ["knee_r", "knee_l", "elbow_r", "elbow_l"]


@pytest.mark.parametrize("coordinate, axis, sign, side", [
    # OpenSim's sign conventions, from their physical meaning (docs/skeleton.md#opensim-skeletons):
    ("hip_flexion_r", "femur_r", +1, "the thigh swings forward: its lower end (-z) moves to +x"),
    ("hip_flexion_l", "femur_l", +1, "the same on the left"),
    ("knee_angle_r", "tibia_r", +1, "the shank swings backward: its lower end moves to -x"),
    ("hip_adduction_r", "femur_r", +1, "the right thigh moves toward the left leg: its lower end to +y"),
    ("hip_adduction_l", "femur_l", +1, "the left thigh moves toward the right leg: its lower end to -y"),
    ("arm_flex_r", "humerus_r", +1, "the arm rises forward"),
    ("elbow_flex_l", "ulna_l", +1, "the forearm bends forward"),
])
def test_opensim_signs_move_the_segments_as_opensim_says(coordinate, axis, sign, side):
    """20 deg of one coordinate moves the distal segment's long axis (-z, down) the way OpenSim defines."""
    skel = load_skeleton("opensim-body")
    segs = kin.segment_orientations_from_joint_angles({coordinate: np.array([np.deg2rad(20.0)])}, skel)
    tip = segs[axis].apply([0.0, 0.0, -1.0])[0]
    expect = {"hip_flexion_r": (0, 1), "hip_flexion_l": (0, 1), "knee_angle_r": (0, -1), "arm_flex_r": (0, 1),
              "elbow_flex_l": (0, 1), "hip_adduction_r": (1, 1), "hip_adduction_l": (1, -1)}[coordinate]
    component, direction = expect
    assert np.sign(tip[component]) == direction * sign, (coordinate, tip, side)
    assert abs(tip[component]) == pytest.approx(np.sin(np.deg2rad(20.0)))


def test_ankle_dorsiflexion_lifts_the_toes():
    skel = load_skeleton("opensim-body")
    segs = kin.segment_orientations_from_joint_angles({"ankle_angle_r": np.array([np.deg2rad(15.0)])}, skel)
    toes = segs["calcn_r"].apply([1.0, 0.0, 0.0])[0]  # the foot's forward axis
    assert toes[2] == pytest.approx(np.sin(np.deg2rad(15.0)))  # up
    segs = kin.segment_orientations_from_joint_angles({"pelvis_tilt": np.array([np.deg2rad(10.0)])}, skel)
    assert segs["pelvis"].apply([1.0, 0.0, 0.0])[0][2] == pytest.approx(np.sin(np.deg2rad(10.0)))  # posterior


# ----------------------------------------------------------------------------- only_joints, drop_joints


def test_extends_selects_and_drops_joints(tmp_path):
    f = tmp_path / "legs.toml"
    f.write_text('extends = "opensim-body"\nname = "legs"\nonly_joints = ["hip_r", "knee_r", "knee_l"]\n'
                 'drop_joints = ["hip_rotation_r"]\n')
    skel = load_skeleton(f)
    assert skel.robot_joints == ("hip_flexion_r", "hip_adduction_r", "knee_angle_r", "knee_angle_l")
    assert set(skel.segments) == {"pelvis", "femur_r", "tibia_r", "femur_l", "tibia_l"}
    f.write_text('extends = "opensim-lower"\ndrop_joints = ["ankle_r", "ankle_l", "pelvis"]\n')
    assert "calcn_r" not in load_skeleton(f).segments and "pelvis_tilt" not in load_skeleton(f).robot_joints
    f.write_text('extends = "opensim-body"\nonly_joints = ["elbow"]\n')
    with pytest.raises(InputError, match=r"only_joints/drop_joints name\(s\) \['elbow'\] are neither joints"):
        load_skeleton(f)
    with pytest.raises(InputError, match="leave no joint"):
        select_joints(load_skeleton("leg"), drop=["hip", "knee"])
    knee_only = select_joints(load_skeleton("leg"), only=["knee_x"])  # the knee without its flexion
    assert knee_only.hinges == () and knee_only.robot_joints == ("knee_x",)


# ----------------------------------------------------------------------------- --map over an inherited map


def test_map_overrides_an_inherited_mapping(tmp_path):
    """A base skeleton maps 00B4227B to the thigh; --map puts another sensor there instead."""
    base = tmp_path / "base.toml"
    base.write_text('extends = "leg"\nname = "lab"\n[sensors]\n"00B4227B" = "thigh"\n"00B421AF" = "shank"\n')
    child = tmp_path / "child.toml"
    child.write_text('extends = "base.toml"\nname = "lab2"\n')
    wave = np.clip(np.sin(np.linspace(-0.5, 6, 400)), 0, None)
    theta = {"knee_flexion": np.deg2rad(40) * wave, "thigh_flexion": np.deg2rad(15) * wave}
    leg = load_skeleton("leg")
    segs = kin.segment_orientations_from_joint_angles(theta, leg)
    folder = tmp_path / "rec"
    folder.mkdir()
    for sid, seg in (("00B4227B", "thigh"), ("00B42AAA", "thigh"), ("00B421AF", "shank")):
        H.write_mtmanager(folder / f"t_{sid}.txt", segs[seg] * Rotation.from_euler("x", 0.3), 10 + np.arange(400),
                          device=sid)
    with pytest.raises(InputError, match="both map to segment 'thigh'"):
        ingest([folder], skeleton=child, steps=0, mapping={"00B42AAA": "thigh"} | {"00B4227B": "thigh"})
    result, caught = _quiet(ingest, [folder], skeleton=child, steps=0, mapping={"00B42AAA": "thigh"})
    assert any("matching no segment" in w and "00B4227B" in w for w in caught), caught
    sensors = result.demonstration.metadata["sensors"]
    assert '"thigh": "00B42AAA' in sensors and '"shank": "00B421AF' in sensors


# ----------------------------------------------------------------------------- chosen by the sensor map


def test_sensor_map_of_opensim_bodies_chooses_the_opensim_skeleton(realdata):
    skel = opensense.skeleton_for(opensense.read_sensor_map(realdata / "xsens-mtmanager" / "myIMUMappings.xml"))
    assert skel.name == "opensim-body" and [j.name for j in skel.joints] == [
        "pelvis", "hip_r", "knee_r", "ankle_r", "hip_l", "knee_l", "ankle_l", "lumbar"]
    assert "myIMUMappings.xml names" in skel.source
    upper = opensense.SensorMap(entries={"a": "torso_imu", "b": "humerus_r_imu"}, source="arm.xml")
    assert opensense.skeleton_for(upper) is None  # an upper-limb map keeps the default skeleton


def test_opensense_trial_folder_ingests_out_of_the_box(tmp_path, realdata):
    """A synthetic 8-sensor walk in OpenSense's layout: a folder of MT Manager exports named by the
    trial prefix and sensor id, with the real myIMUMappings.xml beside them; no option given."""
    truth = gait()
    skel = opensense.skeleton_for(opensense.read_sensor_map(realdata / "xsens-mtmanager" / "myIMUMappings.xml"))
    folder = tmp_path / "trial"
    write_trial(folder, skel, truth, {sid: body for sid, body in OPENSENSE_8.items()})
    shutil.copy(realdata / "xsens-mtmanager" / "myIMUMappings.xml", folder)
    result, caught = _quiet(ingest, [folder], steps=0)
    assert not any("unknown format" in w or "disagree" in w or "wrong way" in w for w in caught), caught
    demo = result.demonstration
    skeleton = demo.metadata["skeleton"]
    assert skeleton.startswith("opensim-body (") and "myIMUMappings.xml names" in skeleton
    got = {n: np.degrees(demo.angles[:, k]) for k, n in enumerate(demo.joint_names)}
    for name, value in truth.items():
        np.testing.assert_allclose(got[name], np.degrees(value), atol=1e-4, err_msg=name)
    for side in "rl":  # the figures: knees peak at 55-70 deg, hip flexion ranges about 40 deg
        assert 55 <= got[f"knee_angle_{side}"].max() <= 70
        assert 35 <= np.ptp(got[f"hip_flexion_{side}"]) <= 50
    # through the CLI, with --sensor-map given the folder's map is skipped silently too
    proc = run_cli("ingest", folder, "-o", tmp_path / "walk.h5", "--sensor-map",
                   realdata / "xsens-mtmanager" / "myIMUMappings.xml")
    assert proc.returncode == 0 and "unknown format" not in proc.stderr, proc.stderr
    assert "wrote " in proc.stderr and "16 joints" in proc.stderr


def test_two_maps_in_a_folder_are_refused(tmp_path, realdata):
    folder = tmp_path / "trial"
    write_trial(folder, load_skeleton("opensim-lower"), gait(200), {"00B4227C": "femur_r", "00B4227D": "tibia_r"})
    for name in ("a.xml", "b.xml"):
        shutil.copy(realdata / "xsens-mtmanager" / "myIMUMappings.xml", folder / name)
    with pytest.raises(InputError, match="hold 2 sensor maps .*choose one with --sensor-map"):
        ingest([folder], steps=0)


def test_real_thigh_shank_pair_with_the_opensim_skeleton(realdata, tmp_path):
    """The real MT Manager pair mapped to femur_r/tibia_r by a sensor map: the OpenSim knee only, equal
    to the leg skeleton's knee_flexion (the same + flexion convention)."""
    folder = realdata / "xsens-mtmanager"
    files = [folder / n for n in REAL_PAIR]
    smap = tmp_path / "pair.toml"
    smap.write_text('[sensors]\n"00B4227B" = "femur_r"\n"00B421AF" = "tibia_r"\n')
    osim, _ = _quiet(ingest, files, sensor_map=smap, steps=0)
    demo = osim.demonstration
    assert demo.joint_names == ("knee_angle_r",) and demo.metadata["skeleton"].startswith("opensim-body")
    leg, _ = _quiet(ingest, files, skeleton="leg", mapping={"00B4227B": "thigh", "00B421AF": "shank"}, steps=0)
    knee = leg.demonstration.angles[:, leg.demonstration.joint_names.index("knee_flexion")]
    np.testing.assert_allclose(demo.angles[:, 0], knee, atol=1e-9)
    assert -12 < np.degrees(knee).min() < -5 and 60 < np.degrees(knee).max() < 66  # measured: -9.4..63.1 deg
