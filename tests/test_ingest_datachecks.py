"""Issue 24, section 2: say when the data are not what they seem.

Synthetic recordings that show each case: two legs whose sensors' yaw references are 173 deg
apart, a knee bent backwards, a Franka-like joint log that never moves, a long walk squeezed
into too few steps, and fit errors that name the options to change.
"""

from __future__ import annotations

import warnings

import ingest_helpers as H
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gesturecli.ingest import chains
from gesturecli.ingest import joint_angles as kin
from gesturecli.ingest.pipeline import ingest
from gesturecli.ingest.skeleton import load_skeleton

#: One leg of :data:`LEGS`, ``{s}`` its side: the hip and the knee (a hinge about y, + bends it).
_LEG = """[[joints]]
name = "{s}_hip"
proximal = "pelvis"
distal = "{s}_thigh"
sequence = "YXZ"
dofs = [{{ angle = "y", robot_joint = "{s}_hip_flexion", sign = -1 }}, {{ angle = "x", robot_joint = "{s}_hip_x" }}]
[[joints]]
name = "{s}_knee"
proximal = "{s}_thigh"
distal = "{s}_shank"
sequence = "YXZ"
hinge = "y"
dofs = [{{ angle = "y", robot_joint = "{s}_knee", sign = 1 }}, {{ angle = "x", robot_joint = "{s}_knee_x" }}]
"""
#: Pelvis and two legs.
LEGS = """name = "legs"
[calibration]
heading = "auto"
[segments.pelvis]
[segments.l_thigh]
[segments.l_shank]
[segments.r_thigh]
[segments.r_shank]
[[joints]]
name = "pelvis"
proximal = "world"
distal = "pelvis"
sequence = "ZYX"
dofs = [{ angle = "z", robot_joint = "pelvis_yaw" }]
""" + _LEG.format(s="l") + _LEG.format(s="r")


def walk_angles(n: int = 600, rate: float = 100.0, still: int = 30) -> dict[str, np.ndarray]:
    """A walk: still first, then strides of 1.1 s; knees 0..60 deg, hips -20..30 deg, the legs in antiphase."""
    t = np.arange(n) / rate
    phase = 2 * np.pi * np.clip(t - still / rate, 0, None) / 1.1
    on = (t >= still / rate).astype(float)
    knee = lambda p: np.deg2rad(30) * (1 - np.cos(p)) * on  # noqa: E731
    hip = lambda p: (np.deg2rad(5) + np.deg2rad(25) * np.sin(p)) * on - np.deg2rad(5) * on  # noqa: E731
    return {"l_knee": knee(phase), "r_knee": knee(phase + np.pi), "l_hip_flexion": hip(phase),
            "r_hip_flexion": hip(phase + np.pi), "pelvis_yaw": np.deg2rad(8) * np.sin(phase) * on}


def legs_recording(tmp_path, apart_deg: float = 173.0, heading_deg: float = 35.0, seed: int = 4):
    """The sensors of a walk as an orientation CSV: each sensor mounted at random, the right leg's two
    sensors on a yaw reference ``apart_deg`` from the others'."""
    skel_path = tmp_path / "legs.toml"
    skel_path.write_text(LEGS)
    skel = load_skeleton(skel_path)
    theta = walk_angles()
    segs = kin.segment_orientations_from_joint_angles(theta, skel, heading=Rotation.from_euler("z", heading_deg,
                                                                                            degrees=True))
    rng = np.random.default_rng(seed)
    mounts = {s: Rotation.random(random_state=int(rng.integers(1 << 30))) for s in segs}
    sensors = kin.sensor_orientations_from_segments(segs, mounts)
    ref = Rotation.from_euler("z", apart_deg, degrees=True)
    for s in ("r_thigh", "r_shank"):
        sensors[s] = ref.inv() * sensors[s]  # R_i = Y^T R_true
    t = np.arange(600) / 100.0
    return H.write_orientation_csv(tmp_path / "walk.csv", t, sensors), skel_path, theta


def _ingest(path, skel, **kw):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = ingest([path], skeleton=skel, steps=0, **kw)
    return result, [str(w.message) for w in caught]


# ----------------------------------------------------------------------------- heading references


def test_hinge_chains_split_at_the_root(tmp_path):
    skel_path = tmp_path / "legs.toml"
    skel_path.write_text(LEGS)
    skel = load_skeleton(skel_path)
    got = chains.hinge_chains(skel, ["pelvis", "l_thigh", "l_shank", "r_thigh", "r_shank"])
    assert got == [chains.Chain(("l_knee",), ("l_thigh", "l_shank")), chains.Chain(("r_knee",), ("r_thigh", "r_shank"))]
    assert chains.hinge_chains(skel, ["pelvis", "l_thigh", "l_shank"]) == [got[0]]
    arms = chains.hinge_chains(load_skeleton("default"), H.SKELETON.used_segments)
    assert [c.segments for c in arms] == [("left_upper_arm", "left_forearm", "left_hand"),
                                          ("right_upper_arm", "right_forearm", "right_hand")]


def test_legs_on_references_173_deg_apart_are_turned_and_said_so(tmp_path):
    path, skel, theta = legs_recording(tmp_path, apart_deg=173.0)
    result, caught = _ingest(path, skel)
    demo = result.demonstration
    msg = next(w for w in caught if "disagree on which way" in w)
    # both estimates named, 173 deg apart, and the turn applied to the right leg
    est = dict(part.rsplit(" ", 2)[0:2] for part in msg.split("(", 1)[1].split(")")[0].split(", "))
    apart = (float(est["l_knee"]) - float(est["r_knee"]) + 180) % 360 - 180
    assert abs(apart) == pytest.approx(173.0, abs=1.0)
    assert "r_knee by " in msg and "onto l_knee's" in msg and "pelvis's sensor" in msg
    assert not any("wrong way" in w for w in caught), caught
    for joint in ("l_knee", "r_knee"):
        got = demo.angles[:, demo.joint_names.index(joint)]
        np.testing.assert_allclose(got, theta[joint], atol=np.deg2rad(0.5))
    assert "chains turned onto l_knee's heading reference" in result.heading


@pytest.mark.parametrize("apart", [60.0, -120.0])
def test_legs_on_references_further_apart(tmp_path, apart):
    path, skel, theta = legs_recording(tmp_path, apart_deg=apart)
    result, caught = _ingest(path, skel)
    assert any(f"r_knee by {apart:+.1f} deg" in w for w in caught), caught
    demo = result.demonstration
    for joint in ("l_knee", "r_knee", "l_hip_flexion", "r_hip_flexion"):
        np.testing.assert_allclose(demo.angles[:, demo.joint_names.index(joint)], theta[joint], atol=1e-6)


def test_legs_on_one_reference_are_left_alone(tmp_path, monkeypatch):
    path, skel, theta = legs_recording(tmp_path, apart_deg=0.0)

    def no_chain_fit(*_):
        raise AssertionError("the chains agree under the common heading: no chain is fitted alone")

    monkeypatch.setattr(chains, "chain_headings", no_chain_fit)
    result, caught = _ingest(path, skel)
    assert not any("disagree" in w or "wrong way" in w for w in caught), caught
    demo = result.demonstration
    for joint in ("l_knee", "r_knee", "l_hip_flexion", "r_hip_flexion"):
        np.testing.assert_allclose(demo.angles[:, demo.joint_names.index(joint)], theta[joint], atol=1e-6)


def test_reference_turns_closed_form():
    def heading(deg):
        return kin.Heading(Rotation.from_euler("z", deg, degrees=True), "hinge", "")

    a, b = chains.Chain(("l_knee",), ("l_thigh", "l_shank")), chains.Chain(("r_knee",), ("r_thigh",))
    turns, summary = chains.reference_turns([(a, heading(12.0)), (b, heading(-161.0))])
    assert turns == {"r_thigh": pytest.approx(np.deg2rad(173.0))}
    assert summary == "l_knee 12.0 deg, r_knee -161.0 deg"
    assert chains.reference_turns([(a, heading(12.0)), (b, heading(-10.0))])[0] == {}  # 22 deg: within 30
    turns, _ = chains.reference_turns([(a, heading(170.0)), (b, heading(-170.0))])
    assert turns == {"r_thigh": pytest.approx(np.deg2rad(-20.0))} or turns == {}  # 20 deg across +-180: agree


def test_a_knee_bent_backwards_is_warned(tmp_path):
    """One knee's sign reversed in the skeleton: its flexion reads mostly negative."""
    path, skel, _ = legs_recording(tmp_path, apart_deg=0.0)
    flipped = '{ angle = "y", robot_joint = "r_knee", sign = -1 }'
    skel.write_text(LEGS.replace('{ angle = "y", robot_joint = "r_knee", sign = 1 }', flipped))
    _, caught = _ingest(path, skel, heading="world")
    (msg,) = [w for w in caught if "wrong way" in w]
    assert msg.startswith("joint r_knee: r_knee flexes the wrong way (-") and "of its bent frames below zero" in msg


def test_wrong_way_closed_form():
    skel = load_skeleton("leg")
    n = 100
    flex = np.where(np.arange(n) < 30, 0.0, -np.deg2rad(40) * np.sin(np.linspace(0, np.pi, n)))
    angles = np.zeros((n, 6))
    names = ("thigh_flexion", "thigh_x", "thigh_z", "knee_flexion", "knee_x", "knee_z")
    angles[:, 3] = flex
    with pytest.warns(UserWarning, match=r"joint knee: knee_flexion flexes the wrong way \(-40\.\.0 deg, 100%"):
        assert chains.warn_wrong_way(angles, names, skel) == ["knee"]
    angles[:, 3] = -flex
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert chains.warn_wrong_way(angles, names, skel) == []
        angles[:, 3] = -np.deg2rad(3)  # never bent beyond 5 deg: not judged
        assert chains.warn_wrong_way(angles, names, skel) == []


# ----------------------------------------------------------------------------- a joint log that never moves

FRANKA = [f"panda_joint{i}" for i in range(1, 8)]


def _franka_bag(tmp_path, amplitude_deg: float, seconds: float = 12.0):
    """A Franka Panda-like JointState bag at 100 Hz: the arm held at a pose, each joint wandering by
    at most ``amplitude_deg`` (encoder noise, seeded)."""
    rng = np.random.default_rng(7)
    t = np.arange(0, seconds, 0.01)
    pose = np.deg2rad([0, -45, 0, -135, 0, 90, 45])
    noise = rng.uniform(-0.5, 0.5, (t.size, 7)) * np.deg2rad(amplitude_deg)
    return H.write_joint_bag(tmp_path / "franka.bag", t, {n: pose[k] + noise[:, k] for k, n in enumerate(FRANKA)},
                             ros2=False)


def test_a_joint_log_that_never_moves_is_refused(tmp_path):
    from gesturecli.errors import EXIT_DATA, DataError

    from conftest import assert_clean_error, run_cli

    path = _franka_bag(tmp_path, 0.0008)
    with pytest.raises(DataError, match=r"franka.bag: no joint moves: over 12 s the largest change of any of its 7 "
                                        r"joints is .* \(0.0008 deg for a joint in radians, panda_joint\d\), encoder "
                                        r"noise: is the robot moving in this recording\? \(--allow-constant"):
        ingest([path])
    out = tmp_path / "f.h5"
    proc = run_cli("ingest", path, "-o", out)
    assert_clean_error(proc, EXIT_DATA)
    assert "--allow-constant" in proc.stderr and not out.exists()
    with pytest.warns(UserWarning, match="no joint moves"):
        demo = ingest([path], allow_constant=True, steps=0).demonstration
    assert demo.joint_names == tuple(FRANKA) and np.ptp(demo.angles, axis=0).max() < np.deg2rad(0.0008) + 1e-12


def test_a_joint_log_that_moves_a_little_is_accepted(tmp_path):
    path = _franka_bag(tmp_path, 0.05)  # 0.05 deg: more than the 0.01 deg threshold
    _, caught = _ingest(path, None)
    assert not any("no joint moves" in w for w in caught), caught


def test_the_real_joint_logs_move(realdata):
    """The KUKA and servo bags of the real-data folder are not refused (they move)."""
    from realdata_helpers import KUKA_BAG, ROS2_BAG

    for parts, topics in ((KUKA_BAG, None), (ROS2_BAG, ["/servo/out/state"])):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            demo = ingest([realdata.joinpath(*parts)], steps=0, topics=topics).demonstration
        assert np.degrees(np.nanmax(np.ptp(demo.angles, axis=0))) > 1.0


# ----------------------------------------------------------------------------- a long take in few steps


def test_motion_spectrum_is_parseval():
    from gesturecli.ingest.datachecks import motion_spectrum

    rng = np.random.default_rng(1)
    for n in (400, 401):
        t = np.arange(n) / 50.0
        x = rng.normal(size=(n, 3))
        freq, power = motion_spectrum(t, x)
        centred = x - x.mean(axis=0)
        assert power.sum() / n == pytest.approx(float(np.sum(centred ** 2)), rel=1e-12)
        assert freq[-1] == pytest.approx(25.0 if n % 2 == 0 else 25.0 * (n - 1) / n)


def test_a_24_s_walk_in_100_steps_is_warned():
    """22 strides of 1.1 s in 100 points: 4.5 points per stride; the warning names --steps."""
    from gesturecli.ingest.datachecks import warn_undersampled

    t = np.arange(2400) / 100.0
    knee = np.deg2rad(30) * (1 - np.cos(2 * np.pi * t / 1.1))
    with pytest.warns(UserWarning) as caught:
        msg = warn_undersampled(t, knee[:, None], 100)
    assert str(caught[0].message) == msg
    assert msg.startswith("resampling 24 s to --steps 100 points (4.13 Hz) undersamples the motion: 0% of its "
                          "variance is above the new Nyquist rate (2.06 Hz), and it holds about 22 cycle(s) at "
                          "0.917 Hz (4.5 points per cycle); use --steps 221 or more")
    assert "crop the take, or cut it into its repetitions" in msg
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert warn_undersampled(t, knee[:, None], 221) == ""  # the suggestion is enough
        assert warn_undersampled(t[:300], knee[:300, None], 100) == ""  # 3 s, under 3 cycles: fine


def test_energy_above_the_new_nyquist_is_warned():
    """A 2 s gesture with a 6 Hz tremor holding 5% of its variance, in 20 steps (Nyquist 4.77 Hz)."""
    from gesturecli.ingest.datachecks import warn_undersampled

    t = np.arange(200) / 100.0
    slow = np.sin(np.pi * t / 2.0)
    tremor = np.sqrt(0.05 / 0.95 * np.var(slow) * 2) * np.sin(2 * np.pi * 6.0 * t)
    with pytest.warns(UserWarning, match=r"5% of its variance is above the new Nyquist rate \(4.77 Hz\)"):
        warn_undersampled(t, (slow + tremor)[:, None], 20)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert warn_undersampled(t, slow[:, None], 20) == ""


def test_ingest_warns_of_undersampling(tmp_path):
    """Through ingest: the synthetic walk (6 s, 5 strides) in 20 steps."""
    path, skel, _ = legs_recording(tmp_path, apart_deg=0.0)
    with pytest.warns(UserWarning, match=r"resampling 5.99 s to --steps 20 points .* use --steps \d+ or more"):
        ingest([path], skeleton=skel, steps=20)
    _, caught = _ingest(path, skel)  # steps 0: nothing resampled
    assert not any("undersamples" in w for w in caught)


# ----------------------------------------------------------------------------- fit errors name the options


def test_too_few_datapoints_names_latent_dims_and_steps(tmp_path):
    from synthetic import synthetic_demonstration

    from gesturecli import storage
    from gesturecli.errors import EXIT_DATA

    from conftest import assert_clean_error, run_cli

    path = tmp_path / "d.h5"
    storage.write_demonstration(synthetic_demonstration(0, seed=1), path)
    proc = run_cli("fit", path, "-o", tmp_path / "m.h5", "--latent-dims", "14", "--components", "1")
    assert_clean_error(proc, EXIT_DATA)
    assert "GMM in 15 dimensions" in proc.stderr
    for option in ("--latent-dims", "--steps", "--components"):
        assert option in proc.stderr, proc.stderr


def test_the_real_knee_take_in_100_steps_is_not_warned(realdata):
    """The real MT Manager thigh/shank take (33.7 s) in 100 steps: 1.1% of its variance above the new
    Nyquist rate (1.47 Hz), under the 2% warned about; the figure checked with the spectrum itself."""
    from gesturecli.ingest.datachecks import motion_spectrum

    folder = realdata / "xsens-mtmanager"
    files = [folder / "MT_012005D6_031-000_00B421AF.txt", folder / "MT_012005D6_031-000_00B4227B.txt"]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        demo = ingest(files, skeleton="leg", mapping={"00B4227B": "thigh", "00B421AF": "shank"},
                      steps=0).demonstration
        ingest(files, skeleton="leg", mapping={"00B4227B": "thigh", "00B421AF": "shank"}, steps=100)
    assert not any("undersamples" in str(w.message) for w in caught)
    freq, power = motion_spectrum(demo.time, demo.angles)
    share = power[freq > 0.5 * 99 / float(demo.time[-1])].sum() / power.sum()
    assert 0.01 < share < 0.02


def test_fit_warns_on_demonstrations_that_never_move(tmp_path):
    """The Franka-like log ingested with --allow-constant: fit says it learns noise (it fitted 6 latent
    dimensions of it without a word before)."""
    from gesturecli.model import fit_model

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        demo = ingest([_franka_bag(tmp_path, 0.0008)], allow_constant=True).demonstration
    with pytest.warns(UserWarning, match=r"no joint of the demonstrations moves: the largest change is 0.000\d+ deg "
                                         r"\(panda_joint\d\), under 0.01 deg; the latent space and the mixture are "
                                         r"fitted to noise"):
        fit_model([demo], seed=0)
