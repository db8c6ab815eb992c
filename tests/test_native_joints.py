"""Models over the joints that were recorded (issue 12, part 1): any joint names, any joint set."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from realdata_helpers import KUKA_BAG, KUKA_JOINTS, ROS2_BAG, joint_state_demo
from synthetic import synthetic_demonstration

from gesturecli import storage
from gesturecli.demonstration import (
    Demonstration,
    common_recorded_joints,
    resample,
    select_joints,
)
from gesturecli.errors import EXIT_DATA, DataError, SettingError
from gesturecli.incremental import update_model
from gesturecli.model import (
    complete_demonstration,
    demonstration_log_likelihood,
    fit_model,
    model_joints,
    reproduce,
)
from gesturecli.recognition import classify

from conftest import assert_clean_error, run_cli

ARM = tuple(f"lwr_arm_{i}_joint" for i in range(7))


def arm_demo(seed: int, recorded=None) -> Demonstration:
    return synthetic_demonstration(2, seed=seed, joint_names=ARM, recorded=recorded, n_samples=120)


@pytest.fixture(scope="module")
def arm_model():
    return fit_model([arm_demo(0), arm_demo(1)], n_components=3)


def test_select_joints_reorders_and_marks_missing_unrecorded():
    d = arm_demo(0)
    sel = select_joints(d, ("lwr_arm_3_joint", "lwr_arm_0_joint", "gripper"))
    assert sel.joint_names == ("lwr_arm_3_joint", "lwr_arm_0_joint", "gripper")
    np.testing.assert_array_equal(sel.recorded, [True, True, False])
    np.testing.assert_array_equal(sel.angles[:, 0], d.angles[:, 3])
    np.testing.assert_array_equal(sel.angles[:, 1], d.angles[:, 0])
    assert np.all(np.isnan(sel.angles[:, 2]))
    with pytest.raises(DataError, match="recorded none of the joints a, b"):
        select_joints(d, ("a", "b"))


def test_common_recorded_joints_in_first_order():
    mask = np.array([True, False, True, True, False, True, True])
    a, b = arm_demo(0), arm_demo(1, recorded=mask)
    assert common_recorded_joints([a, b]) == tuple(n for n, m in zip(ARM, mask) if m)


def test_fit_learns_the_joints_every_demonstration_recorded():
    mask = np.zeros(7, dtype=bool)
    mask[:4] = True
    with pytest.warns(UserWarning, match="left out lwr_arm_4_joint, lwr_arm_5_joint, lwr_arm_6_joint"):
        model = fit_model([arm_demo(0), arm_demo(1, recorded=mask)], n_components=2)
    assert model.joint_names == ARM[:4]
    assert model.latent.n_joints == 4
    # The same model as one fitted on the four columns alone.
    cut = [select_joints(d, ARM[:4]) for d in (arm_demo(0), arm_demo(1))]
    ref = fit_model(cut, n_components=2)
    np.testing.assert_allclose(model.gmm.means, ref.gmm.means, rtol=0, atol=1e-12)


def test_fit_joints_option_picks_and_orders():
    chosen = ("lwr_arm_5_joint", "lwr_arm_1_joint")
    model = fit_model([arm_demo(0), arm_demo(1)], n_components=2, joints=chosen)
    assert model.joint_names == chosen
    traj = reproduce(model)
    assert traj.angles.shape == (100, 2)
    assert model_joints([arm_demo(0)]) == ARM


def test_fit_joints_option_errors_are_plain():
    mask = np.ones(7, dtype=bool)
    mask[2] = False
    with pytest.raises(DataError) as exc:
        fit_model([arm_demo(0), arm_demo(1, recorded=mask)], joints=["lwr_arm_2_joint", "lwr_arm_0_joint"])
    msg = str(exc.value)
    assert "seed=1) did not record lwr_arm_2_joint (it recorded lwr_arm_0_joint, lwr_arm_1_joint, " \
        "lwr_arm_3_joint" in msg
    assert "np.str_" not in msg and "['" not in msg
    assert "--joints" in msg and "--rename" in msg
    with pytest.raises(SettingError, match="joints lwr_arm_2_joint,lwr_arm_2_joint: names lwr_arm_2_joint more "):
        fit_model([arm_demo(0)], joints=["lwr_arm_2_joint", "lwr_arm_2_joint"])


def test_fit_without_common_joints_says_how_to_fix():
    other = replace(arm_demo(1), joint_names=tuple(f"q{i}" for i in range(7)))
    with pytest.raises(DataError) as exc:
        fit_model([arm_demo(0), other])
    msg = str(exc.value)
    assert "no recorded joint in common" in msg and "q0, q1" in msg and "--rename" in msg
    assert "np.str_" not in msg


def test_partial_subset_demonstration_is_completed_from_the_model(arm_model):
    """A demonstration holding only some of the model's columns (paper 3.2): the rest is played."""
    full = arm_demo(3)
    subset = select_joints(full, ARM[:3])  # a file with three columns only
    done = complete_demonstration(arm_model, subset)
    assert done.joint_names == ARM and np.all(np.isfinite(done.angles))
    played = reproduce(arm_model).angles
    np.testing.assert_array_equal(done.angles[:, 3:], played[:, 3:])
    np.testing.assert_allclose(done.angles[:, :3], resample(full, 100).angles[:, :3], atol=0)
    # The same as the same demonstration with the other four columns present but unrecorded.
    mask = np.array([True] * 3 + [False] * 4)
    masked = full.with_angles(np.where(mask, full.angles, np.nan), mask)
    assert demonstration_log_likelihood(arm_model, subset) == pytest.approx(
        demonstration_log_likelihood(arm_model, masked), abs=1e-12)
    new, report = update_model(arm_model, subset, "direct", force=True)
    assert report.filled_joints == ARM[3:]
    assert new.joint_names == ARM


def test_columns_in_another_order_and_extra_joints(arm_model):
    d = arm_demo(4)
    shuffled = select_joints(d, ARM[::-1])
    assert demonstration_log_likelihood(arm_model, shuffled) == pytest.approx(
        demonstration_log_likelihood(arm_model, d), abs=1e-12)
    wider = Demonstration(d.time, np.column_stack([d.angles, d.angles[:, 0]]), (*ARM, "gripper"),
                          np.ones(8, dtype=bool), source="wider")
    with pytest.warns(UserWarning, match="joints the model does not have, ignored: gripper"):
        ll = demonstration_log_likelihood(arm_model, wider)
    assert ll == pytest.approx(demonstration_log_likelihood(arm_model, d), abs=1e-12)


def test_demonstration_without_the_model_joints_is_refused_plainly(arm_model):
    humanoid = synthetic_demonstration(0, seed=1)
    with pytest.raises(DataError) as exc:
        complete_demonstration(arm_model, humanoid)
    msg = str(exc.value)
    assert "recorded none of the model's joints (lwr_arm_0_joint, lwr_arm_1_joint" in msg
    assert "waist_yaw, head_pan" in msg and "--rename" in msg and "--joints" in msg
    assert "np.str_" not in msg
    with pytest.raises(DataError, match="no model has the demonstration's joints"):
        classify(humanoid, [("arm", arm_model)])


def test_cli_native_joint_set(tmp_path):
    """fit / update / classify / evaluate / reproduce with a 7-joint arm and a 3-column partial file."""
    for seed in (0, 1, 2):
        storage.write_demonstration(arm_demo(seed), tmp_path / f"arm{seed}.csv")
    storage.write_demonstration(select_joints(arm_demo(5), ARM[:3]), tmp_path / "partial.csv")
    model = tmp_path / "arm.h5"
    proc = run_cli("fit", tmp_path / "arm0.csv", tmp_path / "arm1.csv", "-o", model, "-k", "3")
    assert proc.returncode == 0, proc.stderr
    assert "7 joints" in proc.stderr
    proc = run_cli("update", model, tmp_path / "partial.csv", "--force")
    assert proc.returncode == 0, proc.stderr
    assert "filled from the model: lwr_arm_3_joint, lwr_arm_4_joint" in proc.stderr
    proc = run_cli("classify", tmp_path / "arm2.csv", model)
    assert proc.returncode == 0, proc.stderr
    proc = run_cli("evaluate", model, tmp_path / "arm2.csv", tmp_path / "partial.csv", "-f", "csv")
    assert proc.returncode == 0, proc.stderr
    proc = run_cli("reproduce", model, "-o", tmp_path / "traj.csv")
    assert proc.returncode == 0, proc.stderr
    header = [ln for ln in (tmp_path / "traj.csv").read_text().splitlines() if not ln.startswith("#")][0]
    assert header.split(",")[1:8] == list(ARM)
    storage.write_demonstration(synthetic_demonstration(0, seed=1), tmp_path / "humanoid.csv")
    proc = run_cli("update", model, tmp_path / "humanoid.csv")
    assert_clean_error(proc, EXIT_DATA)
    assert "recorded none of the model's joints" in proc.stderr and "np.str_" not in proc.stderr
    proc = run_cli("fit", tmp_path / "arm0.csv", "-o", tmp_path / "x.h5", "--joints", "lwr_arm_0_joint,nope")
    assert_clean_error(proc, EXIT_DATA)
    assert "did not record nope" in proc.stderr


@pytest.fixture
def kuka_demos(realdata, tmp_path_factory):
    whole = joint_state_demo(realdata.joinpath(*KUKA_BAG), gesture="kuka")
    n = whole.n_samples // 2
    halves = [Demonstration(whole.time[s] - whole.time[s][0], whole.angles[s], whole.joint_names,
                            whole.recorded, modality="kinesthetic", gesture="kuka", source=f"kuka half {i}")
              for i, s in enumerate((slice(0, n), slice(n, None)))]
    folder = tmp_path_factory.mktemp("kuka")
    paths = []
    for i, d in enumerate([whole, *halves]):
        paths.append(folder / f"kuka-{i}.h5")
        storage.write_demonstration(d, paths[-1])
    return folder, paths


def test_kuka_bag_end_to_end_with_native_names(kuka_demos, tmp_path):
    """The KUKA LWR bag's 7 native joints: fit, partial update, reproduce, classify (no skeleton)."""
    folder, (whole, half0, half1) = kuka_demos
    model = tmp_path / "kuka.h5"
    proc = run_cli("fit", whole, "-o", model)
    assert proc.returncode == 0, proc.stderr
    m = storage.read_model(model)
    assert m.joint_names == KUKA_JOINTS
    # A partial demonstration: the teacher moved the first three joints only.
    d = storage.read_demonstration(half1)
    partial = tmp_path / "partial.h5"
    storage.write_demonstration(select_joints(d, KUKA_JOINTS[:3]), partial)
    proc = run_cli("update", model, partial, "--force", "-o", tmp_path / "kuka2.h5")
    assert proc.returncode == 0, proc.stderr
    assert "filled from the model: lwr_arm_3_joint" in proc.stderr
    proc = run_cli("reproduce", model, "-o", tmp_path / "traj.csv")
    assert proc.returncode == 0, proc.stderr
    # The reproduction of a one-demonstration model follows that demonstration (eq. 4-6): with
    # the few components BIC allows for 100 points in 6 dimensions, it explains more than half of
    # the posture variance of the 41 s recording (0.75 measured), pooled over the 7 joints.
    traj = reproduce(m)
    ref = resample(storage.read_demonstration(whole), m.steps).angles
    explained = 1 - np.sum((traj.angles - ref) ** 2) / np.sum((ref - ref.mean(axis=0)) ** 2)
    assert explained > 0.5
    assert np.ptp(ref, axis=0).max() > 1.0
    proc = run_cli("classify", whole, model)
    assert proc.returncode == 0, proc.stderr


def test_kuka_bag_ingest_keeps_native_names(realdata, tmp_path):
    bag = realdata.joinpath(*KUKA_BAG)
    out = tmp_path / "kuka.h5"
    proc = run_cli("ingest", bag, "-o", out)
    assert proc.returncode == 0, proc.stderr
    demo = storage.read_demonstration(out)
    assert demo.joint_names == KUKA_JOINTS and not demo.is_partial
    proc = run_cli("fit", out, "-o", tmp_path / "kuka-model.h5")
    assert proc.returncode == 0, proc.stderr
    assert storage.read_model(tmp_path / "kuka-model.h5").joint_names == KUKA_JOINTS


def test_rosbag2_ingest_fit_reproduce_native_names(realdata, tmp_path):
    bag = realdata.joinpath(*ROS2_BAG)
    out = tmp_path / "ats.h5"
    # q1, q2 are on three JointState topics of this bag: the servos' measured state is one
    proc = run_cli("ingest", bag, "-o", out, "--topic", "/servo/out/state")
    assert proc.returncode == 0, proc.stderr
    demo = storage.read_demonstration(out)
    assert demo.joint_names == ("q0", "q1", "q2") and not demo.is_partial
    proc = run_cli("fit", out, "-o", tmp_path / "ats-model.h5", "-k", "2")
    assert proc.returncode == 0, proc.stderr
    proc = run_cli("reproduce", tmp_path / "ats-model.h5", "-o", tmp_path / "ats.csv")
    assert proc.returncode == 0, proc.stderr


THREE_JOINT_URDF = """<robot name="three_servos">
  <link name="base"><visual><origin xyz="0 0 0.05"/><geometry><box size="0.1 0.1 0.1"/></geometry>
    </visual><inertial><mass value="1"/>
    <inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/></inertial></link>
  <link name="l1"><visual><origin xyz="0 0 0.1"/><geometry><box size="0.04 0.04 0.2"/></geometry>
    </visual><inertial><mass value="0.1"/>
    <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial></link>
  <link name="l2"><visual><origin xyz="0 0 0.1"/><geometry><box size="0.04 0.04 0.2"/></geometry>
    </visual><inertial><mass value="0.1"/>
    <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial></link>
  <link name="l3"><visual><origin xyz="0 0 0.05"/><geometry><box size="0.03 0.03 0.1"/></geometry>
    </visual><inertial><mass value="0.05"/>
    <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial></link>
  <joint name="q0" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.1"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="q1" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0 0.2"/>
    <axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
  <joint name="q2" type="revolute"><parent link="l2"/><child link="l3"/><origin xyz="0 0 0.2"/>
    <axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>
"""


def test_rosbag2_bag_end_to_end_with_native_names(realdata, tmp_path):
    """The ROS 2 bag's 3 servos q0..q2 (beside non-standard message types): fit, partial update,
    reproduce, render on a URDF whose joints have the same names (no joint map), limit report."""
    demo = joint_state_demo(realdata.joinpath(*ROS2_BAG), topic="/servo/out/state")
    assert demo.joint_names == ("q0", "q1", "q2") and demo.n_samples == 124
    storage.write_demonstration(demo, tmp_path / "servo.h5")
    storage.write_demonstration(select_joints(demo, ("q0",)), tmp_path / "q0-only.h5")
    model = tmp_path / "servo-model.h5"
    proc = run_cli("fit", tmp_path / "servo.h5", "-o", model, "-k", "2")
    assert proc.returncode == 0, proc.stderr
    assert storage.read_model(model).joint_names == ("q0", "q1", "q2")
    proc = run_cli("update", model, tmp_path / "q0-only.h5", "-o", tmp_path / "m2.h5")
    assert proc.returncode == 0, proc.stderr
    assert "filled from the model: q1, q2" in proc.stderr
    urdf = tmp_path / "servos.urdf"
    urdf.write_text(THREE_JOINT_URDF, encoding="utf-8")
    # q2 goes down to -1.83 rad, beyond the URDF's -1 rad: the reproduction's report says so
    proc = run_cli("reproduce", model, "-o", tmp_path / "servo.csv", "--robot", urdf)
    assert proc.returncode == 0, proc.stderr
    assert "clamped to the robot's joint limits: q2" in proc.stderr
    proc = run_cli("render", model, "-o", tmp_path / "frames", "--robot", urdf, "--size", "64x48",
                   "--frames", "3")
    assert proc.returncode == 0, proc.stderr
    assert len(list((tmp_path / "frames").glob("frame_*.png"))) == 3
    assert "ignored" not in proc.stderr and "stay at zero" not in proc.stderr
