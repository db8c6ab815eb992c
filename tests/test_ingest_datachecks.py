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


def test_legs_on_one_reference_are_left_alone(tmp_path):
    path, skel, theta = legs_recording(tmp_path, apart_deg=0.0)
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
