"""A reproduction the robot can run (issue 28): --start, --via, --goal, --duration, --speed, retiming.

The conditioning is checked against a dense reference (the whole trajectory as one Gaussian,
conditioned with numpy's solver), the rates against central differences, the retiming against
the limits it was given; on three sample gestures and on the KUKA LWR model of the real
JointState bag.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from realdata_helpers import KUKA_BAG, KUKA_JOINTS, joint_state_demo

from gesturecli import conditioning as cd
from gesturecli import model as gm
from gesturecli import storage
from gesturecli import timescale as ts
from gesturecli.demonstration import Demonstration
from gesturecli.errors import EXIT_DATA, EXIT_INPUT, EXIT_USAGE, DataError, UsageError
from gesturecli.ingest.pipeline import last_joint_positions
from gesturecli.joints import ROBOT_JOINTS
from gesturecli.robot import ready
from gesturecli.robot.motion import frame_phases, load_motion, sample
from gesturecli.sampledata import variation as var
from gesturecli.sampledata.gestures import get_gesture

from conftest import assert_clean_error, run_cli

PROPS = settings(max_examples=15, deadline=None, derandomize=True,
                 suppress_health_check=[HealthCheck.function_scoped_fixture])
SAMPLE_GESTURES = ("cancel-score", "beckoning-in", "blocking")
KUKA_URDF = "kuka_iiwa/model.urdf"
IIWA = tuple(f"lbr_iiwa_joint_{i}" for i in range(1, 8))


def sample_gesture_model(name: str, n_demos: int = 5) -> gm.GestureModel:
    """A model of one of the sample gestures, from noise-free joint angles of 5 demonstrators."""
    rng = np.random.default_rng(7)
    g = get_gesture(name)
    demos = []
    for _ in range(n_demos):
        v = var.draw_variation(rng)
        t = np.arange(0.0, v.total_duration, 0.02)
        demos.append(Demonstration(t, var.demonstration_angles(g, v, t), ROBOT_JOINTS,
                                   np.ones(len(ROBOT_JOINTS), dtype=bool), gesture=name))
    return gm.fit_model(demos, gesture=name)


@pytest.fixture(scope="module")
def sample_models():
    return {name: sample_gesture_model(name) for name in SAMPLE_GESTURES}


@pytest.fixture(scope="module")
def kuka(tmp_path_factory):
    from conftest import REALDATA

    if not REALDATA.is_dir():
        pytest.skip(f"real-data folder {REALDATA} is absent")
    bag = REALDATA.joinpath(*KUKA_BAG)
    demo = joint_state_demo(bag, gesture="kuka")
    model = gm.fit_model([demo], n_components=3)
    folder = tmp_path_factory.mktemp("kuka-ready")
    storage.write_model(model, folder / "kuka.h5")
    jmap = folder / "kuka.toml"
    jmap.write_text("[joints]\n" + "".join(f'{a} = "{b}"\n' for a, b in zip(KUKA_JOINTS, IIWA)), encoding="utf-8")
    return model, folder / "kuka.h5", jmap, bag, demo


def dense_reference(model, steps, constraints, length):
    """The whole trajectory as one Gaussian over every (time, joint), conditioned by numpy's solver.

    Times: the output steps, then those the constraints need (a velocity is the central
    difference of the values at ``s +- h`` plus the closed-form ``mu'(s)``, as
    ``condition_trajectory`` computes it). Covariance
    ``K[(i, a), (k, b)] = rho(s_i, s_k) (S_i S_k)[a, b]``. Returns the posterior mean (n, J) and
    the per-time covariances (n, J, J) at the output steps.
    """
    s = np.asarray(steps, dtype=float)
    h = cd.DIFFERENCE_STEP
    extra = [t for c in constraints for t in ((c.step,) if c.order == 0 else (c.step + h, c.step - h))]
    times = np.concatenate([s, extra])
    mu, cov = cd.joint_gaussians(model, times)
    lam, vec = np.linalg.eigh(cov)
    root = np.stack([v @ np.diag(np.sqrt(w)) @ v.T for w, v in zip(lam, vec)])
    n, j = mu.shape
    rho = np.exp(-0.5 * ((times[:, None] - times[None, :]) / length) ** 2)
    big = np.einsum("ik,iab,kbc->iakc", rho, root, root).reshape(n * j, n * j)
    rows, values, noise = [], [], []
    k = s.size
    for c in constraints:
        expected = gm.joint_velocities(model, np.array([c.step]))[0] * (model.mean_duration / (model.steps - 1))
        for a, y in zip(c.joints, c.values):
            row = np.zeros(n * j)
            if c.order == 0:
                row[k * j + a] = 1.0
                values.append(y - mu[k, a])
            else:
                row[k * j + a], row[(k + 1) * j + a] = 0.5 / h, -0.5 / h
                values.append(y - expected[a])
            rows.append(row)
            noise.append(c.tolerance ** 2)
        k += 1 if c.order == 0 else 2
    obs = np.array(rows)
    gram = obs @ big @ obs.T + np.diag(noise)
    gain = np.linalg.solve(gram, obs @ big).T  # (nJ, M)
    mean = mu.reshape(-1) + gain @ np.array(values)
    post = big - gain @ (obs @ big)
    blocks = np.stack([post[i * j:(i + 1) * j, i * j:(i + 1) * j] for i in range(s.size)])
    return mean.reshape(n, j)[:s.size], blocks


# ----------------------------------------------------------------------------- the numerical core


def test_no_constraint_is_todays_reproduction_exactly(sample_models):
    for model in sample_models.values():
        for steps, kind in ((None, "paper"), (257, "exact")):
            result = ready.reproduce_for_robot(model, steps=steps, covariance=kind)
            base = gm.reproduce(model, steps=steps, covariance=kind)
            t = result.trajectory
            for field in ("time", "steps", "angles", "angle_covariances", "latent_mean", "latent_covariances"):
                assert np.array_equal(getattr(t, field), getattr(base, field)), field
            assert np.array_equal(t.velocities, gm.joint_velocities(model, base.steps))
            assert result.constraints == () and result.start_offset is None and not result.limited


def test_accelerations_are_the_derivative_of_the_velocities(sample_models):
    """The acceleration (central differences of the closed-form velocity, h = 0.01 step) against
    np.gradient of the closed-form velocity on a grid 100 times finer (second-order, h = 0.01)."""
    model = sample_models["blocking"]
    coarse = ready.reproduce_for_robot(model, steps=34)
    fine_steps = np.linspace(1.0, model.steps, 33 * 300 + 1)
    fine_v = gm.joint_velocities(model, fine_steps)
    fine_a = np.gradient(fine_v, fine_steps * model.mean_duration / (model.steps - 1), axis=0)
    expected = fine_a[::300]
    scale = np.abs(expected).max()
    assert np.abs(coarse.trajectory.accelerations[1:-1] - expected[1:-1]).max() < 1e-5 * scale


def test_conditioning_equals_the_dense_reference(sample_models):
    model = sample_models["cancel-score"]
    steps = np.linspace(1.0, model.steps, 26)
    base = gm.reproduce(model, steps=26)
    rng = np.random.default_rng(0)
    start = cd.Constraint(1.0, tuple(range(16)), base.angles[0] + rng.normal(0, 0.2, 16), 0.0, "start")
    via = cd.Constraint(steps[13], (4, 10), base.angles[13, [4, 10]] + 0.3, 0.02, "via")
    goal = cd.Constraint(steps[-1], (0, 1, 2), base.angles[-1, :3] - 0.1, 0.0, "goal")
    length = cd.correlation_length(model)
    cond = cd.condition_trajectory(model, steps, [start, via, goal], length)
    # the dense reference with the observation variances the tolerance search settled on
    used = [cd.Constraint(c.step, c.joints, c.values, math.sqrt(v)) for c, v in
            zip((start, via, goal), cond.variances)]
    mean, cov = dense_reference(model, steps, used, length)
    assert np.abs(cond.mean - mean).max() < 1e-9
    assert np.abs(cond.covariance - cov).max() < 1e-9
    assert cond.variances[1] <= 0.02 ** 2 and cond.residuals[1] <= 0.02
    # with the velocities at both ends: zero (--at-rest)
    still = [cd.Constraint(c, tuple(range(16)), np.zeros(16), 0.0, "rest", order=1) for c in (1.0, steps[-1])]
    cond = cd.condition_trajectory(model, steps, [start, via, goal, *still], length)
    used = used + still
    used[1] = cd.Constraint(via.step, via.joints, via.values, math.sqrt(cond.variances[1]))
    mean, cov = dense_reference(model, steps, used, length)
    assert np.abs(cond.mean - mean).max() < 1e-9
    assert np.abs(cond.covariance - cov).max() < 1e-9
    assert np.abs(cond.velocity[[0, -1]]).max() < 1e-10  # rad per step (peak 0.11)
    assert np.abs(cond.mean[0] - start.values).max() < 1e-12


@pytest.mark.parametrize("name", SAMPLE_GESTURES)
@PROPS
@given(data=st.data())
def test_start_is_exact_and_vias_within_tolerance(sample_models, name, data):
    model = sample_models[name]
    n_j = len(model.joint_names)
    joints = data.draw(st.lists(st.integers(0, n_j - 1), min_size=1, max_size=n_j, unique=True))
    offsets = data.draw(st.lists(st.floats(-0.6, 0.6), min_size=len(joints), max_size=len(joints)))
    share = data.draw(st.floats(0.2, 0.8))
    tol = data.draw(st.sampled_from([0.0, 0.005, 0.05]))
    via_joint = data.draw(st.integers(0, n_j - 1))
    base = gm.reproduce(model)
    start = base.angles[0, joints] + np.array(offsets)
    via_step = 1.0 + share * (model.steps - 1)
    via_value = gm.reproduce(model, steps=model.steps).angles[int(round(via_step)) - 1, via_joint] + 0.25
    cons = [cd.Constraint(1.0, tuple(joints), start, 0.0, "start"),
            cd.Constraint(via_step, (via_joint,), np.array([via_value]), tol, "via")]
    length = cd.correlation_length(model)
    cond = cd.condition_trajectory(model, base.steps, cons, length)
    assert np.abs(cond.mean[0, joints] - start).max() <= 1e-9
    at_via = cd.condition_trajectory(model, np.array([via_step]), cons, length).mean[0, via_joint]
    assert abs(at_via - via_value) <= tol + 1e-9
    assert cond.residuals[1] == pytest.approx(abs(at_via - via_value), abs=1e-12)


def test_far_from_the_constraints_the_trajectory_stays_in_the_2_sigma_band(sample_models):
    for model in sample_models.values():
        base = gm.reproduce(model, steps=400)
        _, prior = cd.joint_gaussians(model, base.steps)
        sigma = np.sqrt(np.einsum("nii->ni", prior))
        length = cd.correlation_length(model)
        cons = [cd.Constraint(1.0, tuple(range(16)), base.angles[0] + 0.5, 0.0, "start"),
                cd.Constraint(1 + 0.5 * (model.steps - 1), (4, 10), base.angles[200, [4, 10]] - 0.4, 0.0, "via")]
        cond = cd.condition_trajectory(model, base.steps, cons, length)
        far = np.min(np.abs(base.steps[:, None] - np.array([c.step for c in cons])[None]), axis=1) > 4 * length
        assert far.sum() > 50
        assert np.all(np.abs(cond.mean - base.angles)[far] <= 2 * sigma[far])
        # and the GMR's own band (rank D - 1): where it is not degenerate
        gmr_sigma = base.angle_std[far]
        wide = gmr_sigma > 1e-3
        assert np.all(np.abs(cond.mean - base.angles)[far][wide] <= 2 * gmr_sigma[wide])


def test_conditioned_velocity_and_acceleration_are_its_derivatives(sample_models):
    model = sample_models["beckoning-in"]
    base = gm.reproduce(model)
    cons = [cd.Constraint(1.0, tuple(range(16)), base.angles[0] - 0.3, 0.0, "start")]
    length = cd.correlation_length(model)
    s = base.steps[2:-2]
    cond = cd.condition_trajectory(model, s, cons, length)
    h = 1e-3
    plus, minus = (cd.condition_trajectory(model, s + d, cons, length).mean for d in (h, -h))
    assert np.abs(cond.velocity - (plus - minus) / (2 * h)).max() < 1e-5 * np.abs(cond.velocity).max()
    assert np.abs(cond.acceleration - (plus - 2 * cond.mean + minus) / h ** 2).max() < \
        1e-3 * np.abs(cond.acceleration).max()


def test_rejoin_time_reads_the_deviation():
    t = np.linspace(0, 1, 11)
    assert cd.rejoin_time(np.array([1.0, 0.5, 0.2, 0.04] + [0.0] * 7), t, 1.0) == pytest.approx(0.3)
    assert cd.rejoin_time(np.zeros(11), t, 0.0) == 0.0
    assert cd.rejoin_time(np.full(11, 0.5), t, 1.0) == math.inf


# ----------------------------------------------------------------------------- timing and limits


def test_shortest_duration_closed_form():
    """A sine of amplitude A and period P per step over T steps: peaks A w and A w^2 per step."""
    steps = 101
    s = np.linspace(1, steps, 2001)
    w = 2 * np.pi / 50
    vel, acc = (0.3 * w * np.cos(w * s))[:, None], (-0.3 * w ** 2 * np.sin(w * s))[:, None]
    d_v = ts.shortest_duration(vel, acc, steps, np.array([0.1]), np.array([np.inf]))
    assert d_v == pytest.approx(100 * 0.3 * w / 0.1, rel=1e-6)
    d_a = ts.shortest_duration(vel, acc, steps, np.array([np.inf]), np.array([0.05]))
    assert d_a == pytest.approx(100 * math.sqrt(0.3 * w ** 2 / 0.05), rel=1e-6)
    v, a = ts.rates_in_seconds(vel, acc, steps, d_v)
    assert np.abs(v).max() == pytest.approx(0.1, rel=1e-12)


@pytest.mark.parametrize("name", SAMPLE_GESTURES)
@PROPS
@given(speed=st.floats(0.5, 8.0), v_share=st.floats(0.2, 2.0), a_share=st.floats(0.2, 2.0))
def test_retiming_keeps_every_joint_within_its_limits(sample_models, tmp_path, name, speed, v_share, a_share):
    """Limits a share of the peaks at the learned speed: after retiming every joint is within its
    limits, the binding one at its limit (as slowly as needed, not more), never faster than asked."""
    model = sample_models[name]
    plain = ready.reproduce_for_robot(model)
    v_peak = np.abs(plain.trajectory.velocities).max(axis=0)
    a_peak = np.abs(plain.trajectory.accelerations).max(axis=0)
    moving = v_peak > 1e-3
    profile = tmp_path / f"{name}-{speed}-{v_share}-{a_share}.toml"
    profile.write_text("[velocity]\n" + "".join(f"{n} = {v_share * v:.17g}\n" for n, v, m in
                                                 zip(model.joint_names, v_peak, moving) if m)
                       + "[acceleration]\n" + "".join(f"{n} = {a_share * a:.17g}\n" for n, a, m in
                                                      zip(model.joint_names, a_peak, moving) if m),
                       encoding="utf-8")
    result = ready.reproduce_for_robot(model, ready.ReadyOptions(speed=speed, profile=profile))
    t = result.trajectory
    assert result.duration >= result.requested_duration * (1 - 1e-12)
    assert result.requested_duration == pytest.approx(model.mean_duration / speed)
    ratios = [max(r.velocity_ratio, r.acceleration_ratio) for r in result.rates]
    assert max(ratios) <= 1 + 1e-9
    if result.duration > result.requested_duration * (1 + 1e-9):
        assert max(ratios) == pytest.approx(1.0, rel=1e-9)  # slowed just enough
    v_lim = np.array([r.velocity_limit for r in result.rates])
    assert np.all(np.abs(t.velocities) <= v_lim * (1 + 1e-9))
    # the path is kept: only played more slowly
    assert np.array_equal(t.angles, plain.trajectory.angles)
    assert t.time[-1] == pytest.approx(result.duration)


def test_no_retime_reports_the_violations(sample_models):
    model = sample_models["blocking"]
    opts = ready.ReadyOptions(speed=4.0, max_acceleration="1", retime=False)
    result = ready.reproduce_for_robot(model, opts)
    assert result.duration == pytest.approx(model.mean_duration / 4)
    assert result.violations and all(r.acceleration_ratio > 1 for r in result.violations)
    with pytest.raises(UsageError, match="not both"):
        ready.reproduce_for_robot(model, ready.ReadyOptions(speed=2.0, duration=3.0))


# ----------------------------------------------------------------------------- the KUKA arm


def test_kuka_start_from_its_own_bag_and_via_points(kuka, tmp_path):
    """--start at the bag's last sample (where the arm stopped), a via-point and a goal, on the
    KUKA LWR model; the HDF5 trajectory's first point is the bag's last sample to 1e-9."""
    model, model_path, jmap, bag, demo = kuka
    out = tmp_path / "k.h5"
    proc = run_cli("reproduce", model_path, "-o", out, "--start", bag, "--robot", KUKA_URDF, "--joint-map", jmap,
                   "--via", "50%:lbr_iiwa_joint_2=0.2", "--goal", "lwr_arm_0_joint=0.1,lwr_arm_3_joint=-5deg",
                   "--tolerance", "0.01")
    assert proc.returncode == 0, proc.stderr
    import h5py

    with h5py.File(out) as f:
        angles, vel, acc, time = f["angles"][()], f["velocities"][()], f["accelerations"][()], f["time"][()]
    assert np.abs(angles[0] - demo.angles[-1]).max() <= 1e-9
    assert abs(angles[-1, 0] - 0.1) <= 0.01 + 1e-9 and abs(angles[-1, 3] - math.radians(-5)) <= 0.01 + 1e-9
    assert "via 1 (--via 50%) at 20.500 s as written: residual" in proc.stderr
    assert "start: offset" in proc.stderr and "lwr_arm_3_joint: peak" in proc.stderr
    assert np.all(np.abs(vel) <= 10.0) and np.isfinite(acc).all()
    assert time[0] == 0.0 and time[-1] == pytest.approx(model.mean_duration)


def test_kuka_at_rest_starts_and_ends_still(kuka, tmp_path):
    """--at-rest: the arm leaves the bag's last posture from rest and stops at the end (the
    learned gesture starts moving at 0.06 rad/s), within the acceleration limit after retiming."""
    import h5py

    model, model_path, jmap, bag, demo = kuka
    assert np.abs(gm.joint_velocities(model, np.array([1.0]))).max() > 0.03
    out = tmp_path / "rest.h5"
    proc = run_cli("reproduce", model_path, "-o", out, "--start", bag, "--at-rest", "--robot", KUKA_URDF,
                   "--joint-map", jmap, "--max-acceleration", "0.05")
    assert proc.returncode == 0, proc.stderr
    with h5py.File(out) as f:
        angles, vel, acc = f["angles"][()], f["velocities"][()], f["accelerations"][()]
    assert np.abs(angles[0] - demo.angles[-1]).max() <= 1e-9
    assert np.abs(vel[[0, -1]]).max() <= 1e-9
    assert np.abs(acc).max() <= 0.05 * (1 + 1e-9)


def test_kuka_retimed_bag_has_accelerations(kuka, tmp_path):
    from test_rosout import read_bag

    model, model_path, jmap, bag, demo = kuka
    out = tmp_path / "k.bag"
    proc = run_cli("reproduce", model_path, "-o", out, "--start", bag, "--robot", KUKA_URDF, "--joint-map", jmap,
                   "--speed", "60", "--max-acceleration", "2")
    assert proc.returncode == 0, proc.stderr
    assert "slowed" in proc.stderr
    traj, states = read_bag(out)
    (msg,) = traj
    acc = np.array([p.accelerations for p in msg.points])
    vel = np.array([p.velocities for p in msg.points])
    assert acc.shape == vel.shape == (model.steps, 7)
    assert np.abs(acc).max() <= 2 * (1 + 1e-9) and np.abs(vel).max() <= 10 * (1 + 1e-9)
    assert np.isclose(np.abs(acc).max(), 2, rtol=1e-9) or np.isclose(np.abs(vel).max(), 10, rtol=1e-9)


def test_kuka_render_with_start_has_no_jump(kuka, tmp_path):
    """Rendering on kuka_iiwa what reproduce --start wrote: the first frame is where the arm is,
    and no joint moves further between two frames than its velocity limit allows (10 rad/s at
    25 fps: 0.4 rad); the plain reproduction would start 0.4+ rad away (one jump)."""
    model, model_path, jmap, bag, demo = kuka
    away = ",".join(f"{n}={v + 0.45:.12g}" for n, v in zip(KUKA_JOINTS, gm.reproduce(model).angles[0]))
    traj = tmp_path / "k.csv"
    proc = run_cli("reproduce", model_path, "-o", traj, "--start", away, "--robot", KUKA_URDF, "--joint-map", jmap,
                   "--speed", "8")
    assert proc.returncode == 0, proc.stderr
    frames = tmp_path / "frames"
    proc = run_cli("render", traj, "-o", frames, "--robot", KUKA_URDF, "--joint-map", jmap, "--size", "64x48",
                   "--fps", "25")
    assert proc.returncode == 0, proc.stderr
    motion = load_motion(traj)
    _, played = sample(motion, frame_phases(motion.duration, 25.0))
    assert len(list(frames.glob("*.png"))) == played.shape[0]
    steps = np.abs(np.diff(played, axis=0)).max()
    assert steps <= 10.0 / 25.0
    start = np.array([float(x.split("=")[1]) for x in away.split(",")])
    assert np.abs(played[0] - start).max() < 1e-8
    plain_first = gm.reproduce(model).angles[0]
    assert np.abs(start - plain_first).max() > 10.0 / 25.0  # what the robot would have had to jump


def test_kuka_render_takes_reproduces_options(kuka, tmp_path):
    """render MODEL --start ... --speed ... plays what reproduce writes: the frame count is the
    retimed duration at 25 fps, and no joint steps further between frames than its limit allows."""
    model, model_path, jmap, bag, demo = kuka
    frames = tmp_path / "frames"
    args = ("--robot", KUKA_URDF, "--joint-map", jmap, "--start", bag, "--speed", "8", "--max-acceleration", "0.5")
    proc = run_cli("render", model_path, "-o", frames, "--size", "64x48", *args)
    assert proc.returncode == 0, proc.stderr
    opts = ready.ReadyOptions(start=str(bag), speed=8.0, max_acceleration="0.5", robot=Path(KUKA_URDF),
                              joint_map=jmap, recording=last_joint_positions)
    result = ready.reproduce_for_robot(model, opts)
    assert result.duration > model.mean_duration / 8 * 1.5  # the acceleration limit slowed it down
    motion = load_motion(model_path, ready=opts)
    _, played = sample(motion, frame_phases(motion.duration, 25.0))
    assert len(list(frames.glob("*.png"))) == played.shape[0] == round(result.duration * 25) + 1
    assert f"for {result.duration:.2f} s of gesture" in proc.stderr
    assert np.abs(played[0] - demo.angles[-1]).max() < 1e-9
    a_max = 0.5
    # |theta(t + dt) - theta(t)| <= v dt + a dt^2 / 2 with the peak velocity the limits allow
    v_peak = max(r.peak_velocity for r in result.rates)
    assert np.abs(np.diff(played, axis=0)).max() <= v_peak / 25 + a_max / 25 ** 2 / 2 + 1e-12
    storage.write_trajectory(gm.reproduce(model), tmp_path / "k.csv")
    proc = run_cli("render", tmp_path / "k.csv", "-o", tmp_path / "x", "--speed", "2")
    assert_clean_error(proc, EXIT_DATA)
    assert "need a model as the input" in proc.stderr and not (tmp_path / "x").exists()


# ----------------------------------------------------------------------------- the command line


def test_postures_map_robot_names_back_and_limits_come_from_the_urdf(tmp_path):
    from gesturecli.robot import postures as rp
    from gesturecli.robot import urdf as ru

    jmap_path = tmp_path / "map.toml"
    jmap_path.write_text('[joints]\nl_hand = { joint = "grip", sign = -1, offset = 0.1 }\nhead_pan = false\n',
                         encoding="utf-8")
    jmap = ru.read_joint_map(jmap_path)
    p = rp.read_posture("grip=0.5,waist_yaw=10deg", ROBOT_JOINTS, jmap)
    assert p.joints == (ROBOT_JOINTS.index("l_hand"), ROBOT_JOINTS.index("waist_yaw"))
    assert p.values == pytest.approx(((0.5 - 0.1) / -1, math.radians(10)), abs=1e-15)
    with pytest.raises(UsageError, match="given twice"):
        rp.read_posture("grip=0.5,l_hand=0.1", ROBOT_JOINTS, jmap)
    with pytest.raises(DataError, match="no usable value"):
        rp._resolve([("l_hand", float("nan"))], ROBOT_JOINTS, None, "--start now.bag", strict=False)
    assert rp.split_via("12.5%:a=1") == (12.5, "%", "a=1") and rp.split_via("2s:x.csv") == (2.0, "s", "x.csv")
    desc = ru.read_urdf(ru.resolve_urdf(KUKA_URDF))
    assert [j.velocity for j in desc.joints] == [10.0] * 7  # <limit velocity="10"> of PyBullet's kuka_iiwa
    kmap = tmp_path / "k.toml"
    kmap.write_text("[joints]\n" + "".join(f'{a} = "{b}"\n' for a, b in zip(KUKA_JOINTS, IIWA)), encoding="utf-8")
    assert rp.urdf_velocities(desc, KUKA_JOINTS, ru.read_joint_map(kmap)) == dict.fromkeys(range(7), 10.0)
    assert rp.urdf_velocities(desc, KUKA_JOINTS) == {}  # no joint of that name without the map
    profile = tmp_path / "p.toml"
    profile.write_text("[velocity]\nlbr_iiwa_joint_2 = 1.5\n[acceleration]\nlwr_arm_0_joint = 3\n", encoding="utf-8")
    assert rp.read_profile(profile, KUKA_JOINTS, ru.read_joint_map(kmap)) == ({1: 1.5}, {0: 3.0})
    assert rp.parse_max_acceleration("2.5", KUKA_JOINTS) == dict.fromkeys(range(7), 2.5)


def test_cli_start_from_a_one_row_csv_and_errors(sample_models, tmp_path):
    model = sample_models["cancel-score"]
    path = tmp_path / "m.h5"
    storage.write_model(model, path)
    posture = tmp_path / "now.csv"
    posture.write_text("# where the robot is\ntime,l_elbow_flexion,r_elbow_flexion,unknown_joint\n3.2,0.5,30deg,1\n",
                       encoding="utf-8")
    out = tmp_path / "t.csv"
    proc = run_cli("reproduce", path, "-o", out, "--start", posture, "--via", "1.0s:l_hand=0.2")
    assert proc.returncode == 0, proc.stderr
    assert "ignored: unknown_joint" in proc.stderr
    time, names, angles, kind = storage.read_trajectory(out)
    assert kind == "trajectory" and names == ROBOT_JOINTS
    first = angles[0, [names.index("l_elbow_flexion"), names.index("r_elbow_flexion")]]
    assert np.allclose(first, [0.5, math.radians(30)], rtol=1e-8, atol=1e-9)
    cases = [
        (("--via", "0.5:l_hand=1"), EXIT_USAGE, "T:POSTURE"),
        (("--via", "150%:l_hand=1"), EXIT_USAGE, "beyond the trajectory"),
        (("--start", "nope=1"), EXIT_USAGE, "not a joint of the model"),
        (("--start", "l_hand=abc"), EXIT_USAGE, "not an angle"),
        (("--duration", "2", "--speed", "2"), EXIT_USAGE, "not both"),
        (("--start", "l_hand=0", "--via", "0%:l_hand=1"), EXIT_USAGE, "same time"),
        (("--max-acceleration", "l_hand=-1"), EXIT_USAGE, "positive"),
        (("--goal", "l_hand=1", "--tolerance", "-1deg"), EXIT_USAGE, "zero or positive"),
        (("--start", str(path)), EXIT_INPUT, "--start: "),
        (("--start", str(tmp_path / "missing.csv")), EXIT_INPUT, "missing.csv"),
    ]
    two = tmp_path / "two.csv"
    two.write_text("l_hand\n0.1\n0.2\n", encoding="utf-8")
    bad_profile = tmp_path / "bad.toml"
    bad_profile.write_text("[velocity]\nl_hand = -1\n", encoding="utf-8")
    cases += [(("--start", str(two)), EXIT_INPUT, "one row of values"),
              (("--limits", str(bad_profile)), EXIT_INPUT, "positive number")]
    for args, code, text in cases:
        proc = run_cli("reproduce", path, "-o", tmp_path / "x.csv", *args)
        assert_clean_error(proc, code)
        assert text in proc.stderr, (args, proc.stderr)
        assert not (tmp_path / "x.csv").exists()


def test_cli_no_retime_warns(sample_models, tmp_path):
    model = sample_models["blocking"]
    path = tmp_path / "m.h5"
    storage.write_model(model, path)
    proc = run_cli("reproduce", path, "-o", tmp_path / "t.csv", "--speed", "4", "--max-acceleration", "1",
                   "--no-retime")
    assert proc.returncode == 0, proc.stderr
    assert "exceeds its limits (--no-retime)" in proc.stderr
    proc = run_cli("reproduce", path, "-o", tmp_path / "t2.csv", "--speed", "4", "--max-acceleration", "1")
    assert proc.returncode == 0 and "slowed" in proc.stderr and "exceeds" not in proc.stderr
    header = Path(tmp_path / "t2.csv").read_text().splitlines()[1].split(",")
    assert header[-1] == "r_hand_acc"


def test_reproduction_bytes_counts_the_arrays_of_gmr_and_conditioning():
    """16 joints, 3 latent dimensions, 100 points: 3 float64 arrays of (D^2 + d^2) per point for GMR
    (3 * 8 * 100 * 265 = 636,000 bytes), 12 more when conditioned (15 * 8 * 100 * 265)."""
    from types import SimpleNamespace

    model = SimpleNamespace(joint_names=[f"j{i}" for i in range(16)], n_latent=3)
    assert ready.reproduction_bytes(model, 100, constrained=False) == 636_000
    assert ready.reproduction_bytes(model, 100, constrained=True) == 3_180_000
    assert ready.reproduction_bytes(model, 200, constrained=False) == 2 * 636_000
