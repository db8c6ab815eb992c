"""Reproductions as ROS bags (issue 12, part 4): JointTrajectory + JointState, read back, re-ingested."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from synthetic import synthetic_demonstration

from gesturecli import model as gm
from gesturecli import storage
from gesturecli.errors import EXIT_OUTPUT, EXIT_USAGE
from gesturecli.gmm import GMM
from gesturecli.gmr import gmr, gmr_mean_derivative

from conftest import assert_clean_error, run_cli

ARM = tuple(f"lwr_arm_{i}_joint" for i in range(7))


@pytest.fixture(scope="module")
def humanoid_model(tmp_path_factory):
    model = gm.fit_model([synthetic_demonstration(1, seed=s) for s in range(3)])
    path = tmp_path_factory.mktemp("rosout") / "wave.h5"
    storage.write_model(model, path)
    return model, path


def test_gmr_mean_derivative_matches_central_differences():
    rng = np.random.default_rng(3)
    k, d = 4, 5
    a = rng.standard_normal((k, d, d))
    covs = a @ np.transpose(a, (0, 2, 1)) + 0.5 * np.eye(d)
    gmm = GMM(priors=np.array([0.1, 0.2, 0.3, 0.4]), means=rng.standard_normal((k, d)),
              covariances=covs, cumulated_posteriors=np.array([1.0, 2.0, 3.0, 4.0]))
    x = rng.standard_normal((7, 2))  # two inputs, three outputs: the general case
    jac = gmr_mean_derivative(gmm, x, in_idx=(0, 1))
    h = 1e-6
    for p in range(2):
        e = np.zeros(2)
        e[p] = h
        fd = (gmr(gmm, x + e, in_idx=(0, 1)).mean - gmr(gmm, x - e, in_idx=(0, 1)).mean) / (2 * h)
        np.testing.assert_allclose(jac[:, :, p], fd, rtol=1e-6, atol=1e-8)


def test_joint_velocities_are_the_time_derivative_of_the_reproduction(humanoid_model):
    model, _ = humanoid_model
    traj = gm.reproduce(model, steps=37)
    vel = gm.joint_velocities(model, traj.steps)
    h = 1e-5  # in steps
    up = model.latent.back_project(gmr(model.gmm, traj.steps + h).mean)
    down = model.latent.back_project(gmr(model.gmm, traj.steps - h).mean)
    seconds_per_step = model.mean_duration / (model.steps - 1)
    np.testing.assert_allclose(vel, (up - down) / (2 * h) / seconds_per_step, rtol=1e-6, atol=1e-8)
    assert np.abs(vel).max() > 0.1  # the gesture moves


def read_bag(path: Path):
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        topics = {c.topic: c for c in reader.connections}
        assert set(topics) == {"/joint_trajectory", "/joint_states"}
        assert topics["/joint_trajectory"].msgtype == "trajectory_msgs/msg/JointTrajectory"
        assert topics["/joint_states"].msgtype == "sensor_msgs/msg/JointState"
        trajs = [reader.deserialize(raw, c.msgtype)
                 for c, _, raw in reader.messages(connections=[topics["/joint_trajectory"]])]
        states = [(t, reader.deserialize(raw, c.msgtype))
                  for c, t, raw in reader.messages(connections=[topics["/joint_states"]])]
    return trajs, states


@pytest.mark.parametrize("target,extra", [("traj.bag", ()), ("traj/", ()),
                                           ("traj-sql", ("--ros2-storage", "sqlite3"))])
def test_bag_reads_back_with_rosbags_and_ingests_to_the_reproduction(humanoid_model, tmp_path, target, extra):
    model, model_path = humanoid_model
    out = str(tmp_path / target) + ("/" if target.endswith("/") else "")
    proc = run_cli("reproduce", model_path, "-o", out, *extra)
    assert proc.returncode == 0, proc.stderr
    bag = Path(out.rstrip("/"))
    if target.endswith(".bag"):
        assert bag.is_file()
    else:
        assert (bag / "metadata.yaml").is_file()
        suffix = ".db3" if "sqlite3" in extra else ".mcap"
        assert [p.suffix for p in bag.iterdir() if p.name != "metadata.yaml"] == [suffix]
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no temporary left
    traj = gm.reproduce(model)
    vel = gm.joint_velocities(model, traj.steps)
    (jt,), states = read_bag(bag)
    assert tuple(jt.joint_names) == model.joint_names and len(jt.points) == model.steps
    assert jt.header.stamp.sec == 0 and jt.header.stamp.nanosec == 0
    pos = np.array([p.positions for p in jt.points])
    np.testing.assert_array_equal(pos, traj.angles)
    np.testing.assert_array_equal(np.array([p.velocities for p in jt.points]), vel)
    tfs = np.array([p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in jt.points])
    np.testing.assert_allclose(tfs, traj.time, atol=1e-9)
    assert len(states) == model.steps
    stamps = np.array([s.header.stamp.sec * 10**9 + s.header.stamp.nanosec for _, s in states])
    np.testing.assert_array_equal(stamps, [t for t, _ in states])  # log time = header stamp
    np.testing.assert_allclose((stamps - stamps[0]) * 1e-9, traj.time, atol=1e-9)
    np.testing.assert_array_equal(np.array([s.position for _, s in states]), traj.angles)
    np.testing.assert_array_equal(np.array([s.velocity for _, s in states]), vel)
    assert all(tuple(s.name) == model.joint_names for _, s in states)
    # ingest (humanoid joint names, so the default skeleton takes them) gives the reproduction back
    demo_path = tmp_path / "back.h5"
    proc = run_cli("ingest", bag, "-o", demo_path, "--steps", "0")
    assert proc.returncode == 0, proc.stderr
    back = storage.read_demonstration(demo_path)
    assert back.joint_names == model.joint_names and not back.is_partial
    np.testing.assert_allclose(back.angles, traj.angles, rtol=0, atol=1e-9)
    np.testing.assert_allclose(back.time, traj.time, rtol=0, atol=1e-9)
    if target.endswith(".bag"):  # a ROS 1 bag file is replaced, atomically, by a new reproduction
        proc = run_cli("reproduce", model_path, "-o", out, "--steps", "11")
        assert proc.returncode == 0, proc.stderr
        assert len(read_bag(bag)[1]) == 11


def test_bag_output_errors(humanoid_model, tmp_path):
    _, model_path = humanoid_model
    (tmp_path / "old").mkdir()
    proc = run_cli("reproduce", model_path, "-o", str(tmp_path / "old") + "/")
    assert_clean_error(proc, EXIT_OUTPUT)
    assert "exists" in proc.stderr
    proc = run_cli("reproduce", model_path, "-o", tmp_path / "t.bag", "--ros2-storage", "mcap")
    assert_clean_error(proc, EXIT_OUTPUT)
    proc = run_cli("reproduce", model_path, "-o", tmp_path / "t2", "--ros2-storage", "zip")
    assert proc.returncode == EXIT_USAGE and "Traceback" not in proc.stderr
    proc = run_cli("reproduce", model_path, "-o", tmp_path / "missing" / "t.bag")
    assert_clean_error(proc, EXIT_OUTPUT)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old"]


def test_native_names_bag_ingests_back(tmp_path):
    model = gm.fit_model([synthetic_demonstration(2, seed=s, joint_names=ARM) for s in range(2)])
    path = tmp_path / "arm.h5"
    storage.write_model(model, path)
    proc = run_cli("reproduce", path, "-o", tmp_path / "arm.bag")
    assert proc.returncode == 0, proc.stderr
    proc = run_cli("ingest", tmp_path / "arm.bag", "-o", tmp_path / "back.h5", "--steps", "0")
    assert proc.returncode == 0, proc.stderr
    back = storage.read_demonstration(tmp_path / "back.h5")
    assert back.joint_names == ARM
    np.testing.assert_allclose(back.angles, gm.reproduce(model).angles, rtol=0, atol=1e-9)
