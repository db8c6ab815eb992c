"""Retargeting: the robot takes the person's limb directions (gesturecli/retarget/).

References are independent of the code under test: the person's figures come from the files'
own geometry (MVNX segment positions, BVH forward kinematics, the synthetic person's segments),
the robot's from PyBullet's forward kinematics of the URDF driven by the ingested angles.
"""

from __future__ import annotations

import math
import warnings

import ingest_helpers as H
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gesturecli.ingest import bvh
from gesturecli.ingest.pipeline import ingest
from gesturecli.ingest.skeleton import load_skeleton
from gesturecli.retarget import check, solve
from gesturecli.retarget.chains import build_chains, group_axes
from gesturecli.robot.chain import read_tree
from gesturecli.robot.hoap3_model import shipped_path

MVN_BVH = {"left": ("LeftShoulder", "LeftElbow", "LeftWrist"), "right": ("RightShoulder", "RightElbow", "RightWrist")}
CMU = {"left": ("LeftArm", "LeftForeArm", "LeftHand"), "right": ("RightArm", "RightForeArm", "RightHand")}


def _chains():
    skel = load_skeleton("default")
    drive = skel.retarget.robots["hoap3_like"]
    return skel, build_chains(read_tree(shipped_path()), "hoap3_like", drive.root, drive.links, drive.ends)


# ----------------------------------------------------------------------------- the maths


def test_best_angle_about_axis_is_the_closed_form_of_wahba_on_one_axis():
    """Against a brute-force search of the angle: the same maximum of sum w v . R(n, q) u."""
    rng = np.random.default_rng(1)
    n = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    u, v = rng.normal(size=(5, 3, 3)), rng.normal(size=(5, 3, 3))
    w = [2.0, 1.0, 0.5]
    q = solve.best_angle_about_axis(n, u, v, w)
    grid = np.linspace(-np.pi, np.pi, 20001)
    for t in range(5):
        score = [sum(wk * v[t, k] @ Rotation.from_rotvec(n * g).apply(u[t, k]) for k, wk in enumerate(w))
                 for g in grid[::20]]
        best = grid[::20][int(np.argmax(score))]
        assert abs(np.angle(np.exp(1j * (q[t] - best)))) < 2 * np.pi / 1000


def test_axis_rotation_is_scipys_rotation_vector_for_one_axis_or_one_per_frame():
    rng = np.random.default_rng(4)
    q = rng.uniform(-4.0, 4.0, 50)
    n = rng.standard_normal(3)
    n /= np.linalg.norm(n)
    per_frame = rng.standard_normal((50, 3))
    per_frame /= np.linalg.norm(per_frame, axis=1, keepdims=True)
    for axis, rotvec in ((n, n[None, :] * q[:, None]), (per_frame, per_frame * q[:, None])):
        want = Rotation.from_rotvec(rotvec).as_matrix()
        np.testing.assert_allclose(solve.axis_rotation(axis, q), want, rtol=0, atol=2e-15)


def test_split_three_gives_both_solutions_of_the_urdf_axes():
    _, chains = _chains()
    group = next(g for g in chains.groups if g.link == "l_elbow")
    rot = Rotation.random(50, random_state=3).as_matrix()
    first, second = solve.split_three(rot, group.axes)
    for q in (first, second):
        np.testing.assert_allclose(solve.group_rotation(group, q), rot, atol=1e-9)
    assert np.all(np.abs(first[:, 1]) <= np.pi / 2 + 1e-12)


def test_split_three_of_stacked_series_is_each_series_split_alone():
    """Blocks split in one call to scipy give the bits of each block split on its own."""
    _, chains = _chains()
    group = next(g for g in chains.groups if g.link == "l_elbow")
    a, b = Rotation.random(40, random_state=6).as_matrix(), Rotation.random(40, random_state=7).as_matrix()
    first, second = solve.split_three(np.concatenate([a, b]), group.axes, blocks=2)
    for k, part in enumerate((a, b)):
        alone = solve.split_three(part, group.axes)
        assert first[40 * k:40 * (k + 1)].tobytes() == alone[0].tobytes()
        assert second[40 * k:40 * (k + 1)].tobytes() == alone[1].tobytes()


def test_hinges_are_the_elbows_and_the_hands():
    """The one-joint groups of another segment hanging on a link with their axis square to its limb:
    the elbows below the shoulders, the hands below the forearms' rotations."""
    _, chains = _chains()
    hinges = {link: g.link for link, g in chains.hinges.items() if g is not None}
    assert hinges == {"l_elbow": "l_forearm", "r_elbow": "r_forearm", "l_wrist": "l_palm", "r_wrist": "r_palm"}
    assert chains.hinges is chains.hinges  # worked out once


def test_shortest_rotation_is_scipys_aligned_vectors_and_kept():
    a, b = np.array([0.0, 0.0, -1.0]), np.array([0.6, 0.0, -0.8])
    want, _ = Rotation.align_vectors(b[None, :], a[None, :])
    got = solve.shortest_rotation(a, b)
    assert got.tobytes() == want.as_matrix().tobytes()
    np.testing.assert_allclose(got @ a, b, atol=1e-15)
    assert solve.shortest_rotation(a.copy(), b.copy()) is got and not got.flags.writeable
    assert np.array_equal(solve.shortest_rotation(np.zeros(3), b), np.eye(3))


def test_group_axes_move_the_origin_rotations_to_the_left():
    """O1 R(a1) O2 R(a2) = F R(b1) R(b2), checked with scipy on random origins and angles."""
    from gesturecli.robot.chain import TreeJoint

    rng = np.random.default_rng(4)
    o = Rotation.random(2, random_state=5).as_matrix()
    a = rng.normal(size=(2, 3))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    path = [TreeJoint(f"j{k}", "revolute", f"p{k}", f"c{k}", np.zeros(3), o[k], a[k]) for k in range(2)]
    fixed, axes, movable = group_axes(path)
    q = rng.uniform(-3, 3, 2)
    direct = o[0] @ Rotation.from_rotvec(a[0] * q[0]).as_matrix() @ o[1] @ Rotation.from_rotvec(a[1] * q[1]).as_matrix()
    moved = fixed @ Rotation.from_rotvec(axes[0] * q[0]).as_matrix() @ Rotation.from_rotvec(axes[1] * q[1]).as_matrix()
    np.testing.assert_allclose(moved, direct, atol=1e-12)
    assert [j.name for j in movable] == ["j0", "j1"]


def test_the_skeletons_own_angles_come_back_exactly():
    """Segments built from the robot's angles by the skeleton's Cardan tables (the sample data's
    generator) retarget to the same angles: the shipped robot has exactly those joints."""
    skel, chains = _chains()
    lim = chains.limits()
    rng = np.random.default_rng(0)
    names = skel.robot_joints
    q = np.column_stack([rng.uniform(max(lim[n][0], -1.4), min(lim[n][1], 1.4), 300) for n in names])
    from gesturecli.ingest import joint_angles as kin

    segs = kin.segment_orientations_from_joint_angles(q, skel)
    res = solve.retarget({k: v.as_matrix() for k, v in segs.items()}, chains,
                         {k: np.array(v) for k, v in skel.retarget.neutral.items()})
    got = res.angles[:, [res.joint_names.index(n) for n in names]]
    assert np.max(np.abs(got - q)) < 1e-9
    assert max(solve.dropped_rotation(res).values()) < 1e-6


# ----------------------------------------------------------------------------- synthetic people


def _person(n: int, seed: int, facing: float):
    """Segment orientations (heading frame turned by ``facing``) of a person in random arm postures.

    40 neutral frames (arms hanging), then postures: the upper arm anywhere in front, to the side or
    above, the elbow bent 15-130 deg with a carrying angle up to 25 deg and pronation +-90 deg,
    the trunk leaning up to 10 deg, the head turned.
    """
    rng = np.random.default_rng(seed)
    m = n - 40
    out = {}
    torso = Rotation.from_euler("XYZ", np.column_stack([rng.uniform(-0.17, 0.17, m), rng.uniform(-0.17, 0.17, m),
                                                        rng.uniform(-0.5, 0.5, m)]))
    out["torso"] = torso
    out["head"] = torso * Rotation.from_euler("XYZ", rng.uniform(-0.2, 0.2, (m, 3)))
    for side, s in (("left", 1.0), ("right", -1.0)):
        up = torso * Rotation.from_euler("XYZ", np.column_stack([s * rng.uniform(-0.3, 1.6, m),
                                                                 rng.uniform(-1.5, 2.2, m),
                                                                 s * rng.uniform(-1.2, 1.2, m)]))
        elbow = Rotation.from_euler("YXZ", np.column_stack([-rng.uniform(0.26, 2.27, m),
                                                            s * rng.uniform(-0.44, 0.44, m),
                                                            rng.uniform(-np.pi / 2, np.pi / 2, m)]))
        out[f"{side}_upper_arm"] = up
        out[f"{side}_forearm"] = up * elbow
        out[f"{side}_hand"] = up * elbow * Rotation.from_euler("x", rng.uniform(-0.5, 0.5, (m, 1)))
    face = Rotation.from_euler("z", facing)
    return {k: face * Rotation.concatenate([Rotation.identity(40), v]) for k, v in out.items()}


def _figures_of(segments, side):
    """The person's check figures from the segments: limbs along -z, chest along +z."""
    up, fore = segments[f"{side}_upper_arm"].apply([0, 0, -1]), segments[f"{side}_forearm"].apply([0, 0, -1])
    elbow = 0.28 * up
    arm = check.Arm(np.zeros_like(up), elbow, elbow + 0.26 * fore, segments["torso"].apply([0, 0, 1]),
                    segments["torso"].as_matrix())
    return check.arm_figures(arm)


@pytest.mark.parametrize("seed", [0, 1])
def test_synthetic_people_with_carrying_angles_and_mounted_sensors(tmp_path, seed):
    """Through ingest (CSV of sensors mounted at random, calibrated on the neutral frames, any
    facing): every figure within 1 deg on every frame, and the forearm's orientation (its
    pronation) within 1 deg of the person's in the chest frame."""
    n = 240
    rng = np.random.default_rng(seed + 10)
    segs = _person(n, seed, facing=float(rng.uniform(-np.pi, np.pi)))
    demo = H.ingest_mounted_person(tmp_path / "person.csv", segs, rng)
    robot = check.robot_arms(shipped_path(), demo.angles, demo.joint_names)
    from gesturecli.robot.simulation import Simulation

    with Simulation(shipped_path()) as sim:
        wrist = {}
        for side, link in (("left", "l_wrist"), ("right", "r_wrist")):
            rots = []
            for t in range(40, n):
                sim.set_posture(demo.angles[t], demo.joint_names)
                rots.append(sim.link_rotation("torso").T @ sim.link_rotation(link))
            wrist[side] = np.array(rots)
    for side in check.SIDES:
        errors = check.compare(_figures_of(segs, side), check.arm_figures(robot[side]))
        for figure, err in errors.items():
            assert np.max(err[40:]) < 1.0, (side, figure, float(np.max(err[40:])))
        person = (segs["torso"][40:].inv() * segs[f"{side}_forearm"][40:]).as_matrix()
        angle = np.degrees(solve.angle_between_rotations(wrist[side], person))
        assert np.max(angle) < 1.0, (side, float(np.max(angle)))


def test_the_windows_change_neither_the_angles_nor_what_was_dropped(tmp_path, monkeypatch):
    """Retargeting a window of frames at a time (``stage.WINDOW``) and summing what was not followed
    window by window gives the angles and the RMS of one window over the whole clock."""
    import json

    from gesturecli.retarget import stage

    segs = _person(240, 3, facing=0.7)
    out = {}
    for window in (7, 100_000):  # 35 windows, the last one short; one window
        monkeypatch.setattr(stage, "WINDOW", window)
        out[window] = H.ingest_mounted_person(tmp_path / f"person-{window}.csv", segs, np.random.default_rng(3))
    np.testing.assert_allclose(out[7].angles, out[100_000].angles, rtol=0, atol=1e-12)
    many, one = (json.loads(out[w].metadata["retarget_dropped_rms_deg"]) for w in (7, 100_000))
    assert many == one and max(one.values()) > 1.0  # the upper arms' twist is dropped: not all zeros


# ----------------------------------------------------------------------------- shared takes


@pytest.fixture(scope="module")
def takes():
    paths = H.shared_takes()
    mvnx, mvn_bvh, pymo = paths["mvnx"], paths["mvn_bvh"], paths["pymo"]
    return {
        "mvnx": (H.quiet_ingest([mvnx], skeleton="mvn").demonstration, check.mvnx_arms(mvnx)),
        "mvn_bvh": (H.quiet_ingest([mvn_bvh]).demonstration, check.bvh_arms(mvn_bvh, MVN_BVH, ("Chest4", "Neck"))),
        "pymo": (H.quiet_ingest([pymo]).demonstration, check.bvh_arms(pymo, CMU, ("Spine", "Head"))),
    }


@pytest.mark.parametrize("take", ["mvnx", "mvn_bvh", "pymo"])
def test_shared_takes_every_figure_within_5_deg_at_the_95th_percentile(takes, take):
    demo, person = takes[take]
    robot = check.robot_arms(shipped_path(), demo.angles, demo.joint_names)
    result = check.check_take(person, robot)
    for side in check.SIDES:
        expected = 5 if take == "mvnx" else 3  # directions in the chest frame where both are x forward, z up
        assert len(result[side]) == expected
        for figure, p95 in result[side].items():
            assert p95 < 5.0, (take, side, figure, p95)  # measured: below 0.05 deg on all three


def test_mvnx_and_its_bvh_export_give_the_same_robot_angles(takes):
    """Frame k of the BVH is frame k of the MVNX take, after the BVH's frame 0 (MVN's rest pose)."""
    a, _ = takes["mvnx"]
    b, _ = takes["mvn_bvh"]
    assert a.joint_names == b.joint_names and a.angles.shape == b.angles.shape
    diff = np.degrees(np.abs(np.angle(np.exp(1j * (a.angles[1:] - b.angles[1:])))))
    assert diff.max() < 2.0  # measured: 0.63 deg (waist, the heading from frames 0-9), else 0.04


def test_mvn_bvh_needs_no_skeleton_and_says_frame_0_is_a_rest_pose(realdata):
    path = realdata / "bvh" / "mvn_test_mocap.bvh"
    with pytest.warns(UserWarning, match="frame 0 is a pose of its own"):
        res = ingest([path], steps=0)
    assert res.demonstration.metadata["skeleton"].startswith("bvh")
    assert "retargeted to hoap3_like" in res.retarget


def test_the_metadata_says_what_was_dropped_and_the_frames_past_the_limits(takes):
    import json

    demo, _ = takes["mvnx"]
    meta = demo.metadata
    dropped = json.loads(meta["retarget_dropped_rms_deg"])
    assert dropped["left_forearm"] < 0.1 and dropped["right_forearm"] < 0.1  # forearms followed whole
    assert dropped["left_upper_arm"] > 10  # its twist goes to the humeral rotation the hinge needs
    limits = json.loads(meta["limit_frames"])
    assert limits["l_elbow_flexion"]["above"] > 0  # the person bends the left elbow to 117 deg (limit 115)
    col = demo.joint_names.index("l_elbow_flexion")
    assert np.degrees(demo.angles[:, col]).max() > 115.5  # kept as the person moved, not clamped


# ----------------------------------------------------------------------------- BVH from any exporter


NAMINGS = {
    "mvn": {"chest": ["Chest", "Chest2", "Chest3", "Chest4"], "neck": "Neck", "head": "Head",
            "arm": ["{S}Collar", "{S}Shoulder", "{S}Elbow", "{S}Wrist"], "leg": ["{S}Hip", "{S}Knee", "{S}Ankle"],
            "side": ("Left", "Right")},
    "cmu": {"chest": ["LowerBack", "Spine", "Spine1"], "neck": "Neck", "head": "Head",
            "arm": ["{S}Shoulder", "{S}Arm", "{S}ForeArm", "{S}Hand"], "leg": ["{S}UpLeg", "{S}Leg", "{S}Foot"],
            "side": ("Left", "Right")},
    "mixamo": {"chest": ["mixamorig:Spine", "mixamorig:Spine1", "mixamorig:Spine2"], "neck": "mixamorig:Neck",
               "head": "mixamorig:Head", "arm": ["mixamorig:{S}Shoulder", "mixamorig:{S}Arm", "mixamorig:{S}ForeArm",
                                                 "mixamorig:{S}Hand"],
               "leg": ["mixamorig:{S}UpLeg", "mixamorig:{S}Leg", "mixamorig:{S}Foot"], "side": ("Left", "Right")},
}


def _bvh_text(naming: str, rest: str, frames: np.ndarray) -> tuple[str, list[str]]:
    """A humanoid BVH (y up, z forward, x left) of a naming and rest pose; its joint names.

    ``frames``: (T, n_joints, 3) ZXY degrees per joint (root position zero).
    """
    nm = NAMINGS[naming]
    joints: list[tuple[str, int, tuple]] = []

    def add(name, parent, offset):
        joints.append((name, parent, offset))
        return len(joints) - 1

    root = add("Hips", -1, (0, 0, 0))
    parent = root
    for k, name in enumerate(nm["chest"]):
        parent = add(name, parent, (0, 10 if k else 8, 0))
    chest = parent
    neck = add(nm["neck"], chest, (0, 9, 0))
    add(nm["head"], neck, (0, 8, 1))
    arm_dir = {"tpose": (1, 0, 0), "apose": (math.cos(0.7), -math.sin(0.7), 0)}[rest]
    for sign, side in ((1, nm["side"][0]), (-1, nm["side"][1])):
        names = [a.replace("{S}", side) for a in nm["arm"]]
        p = add(names[0], chest, (sign * 3, 6, 0))
        for name, length in zip(names[1:], (12, 27, 24)):
            p = add(name, p, tuple(sign * length * arm_dir[0] if i == 0 else length * arm_dir[i] for i in range(3)))
    for sign, side in ((1, nm["side"][0]), (-1, nm["side"][1])):
        names = [a.replace("{S}", side) for a in nm["leg"]]
        p = add(names[0], root, (sign * 9, -1, 0))
        p = add(names[1], p, (0, -40, 0))
        add(names[2], p, (0, -40, 0))
    kids = {k: [c for c, (_, par, _) in enumerate(joints) if par == k] for k in range(len(joints))}
    lines = ["HIERARCHY"]

    def write(k, depth):
        name, par, off = joints[k]
        pad = "  " * depth
        lines.append(f"{pad}{'ROOT' if par < 0 else 'JOINT'} {name}")
        lines.append(pad + "{")
        lines.append(f"{pad}  OFFSET {off[0]:.6f} {off[1]:.6f} {off[2]:.6f}")
        chans = "6 Xposition Yposition Zposition Zrotation Xrotation Yrotation" if par < 0 else \
            "3 Zrotation Xrotation Yrotation"
        lines.append(f"{pad}  CHANNELS {chans}")
        for c in kids[k]:
            write(c, depth + 1)
        if not kids[k]:
            tip = (0, 0, 12) if name.endswith(("Ankle", "Foot")) else (0, 6, 0) if name == nm["head"] else \
                tuple(8 * v for v in np.sign(off) * np.abs(off) / (np.linalg.norm(off) or 1))
            lines.extend([f"{pad}  End Site", pad + "  {",
                          f"{pad}    OFFSET {tip[0]:.6f} {tip[1]:.6f} {tip[2]:.6f}", pad + "  }"])
        lines.append(pad + "}")

    write(root, 0)
    lines += ["MOTION", f"Frames: {frames.shape[0]}", "Frame Time: 0.01"]
    for f in frames:
        lines.append(" ".join(["0 0 0"] + [f"{v:.6f}" for v in f.reshape(-1)]))
    return "\n".join(lines) + "\n", [j[0] for j in joints]


@pytest.mark.parametrize("naming", ["mvn", "cmu", "mixamo"])
@pytest.mark.parametrize("rest", ["tpose", "apose"])
def test_bvh_of_any_exporter_body_parts_and_retargeting(tmp_path, naming, rest):
    rng = np.random.default_rng(7)
    n_joints = 1 + len(NAMINGS[naming]["chest"]) + 2 + 8 + 6
    text, names = _bvh_text(naming, rest, np.zeros((1, n_joints, 3)))
    frames = rng.uniform(-25, 25, (60, n_joints, 3))
    for side in ("Left", "Right"):  # the arms move a lot, the elbows bend 20-120 deg
        arm = [a.replace("{S}", side) for a in NAMINGS[naming]["arm"]]
        frames[:, names.index(arm[1])] = rng.uniform(-80, 80, (60, 3))
        sign = -1 if side == "Left" else 1  # forward about the file's vertical axis (Y, the third channel)
        frames[:, names.index(arm[2])] = np.column_stack([rng.uniform(-15, 15, (60, 2)),
                                                          sign * rng.uniform(20, 120, 60)])
    text, names = _bvh_text(naming, rest, frames)
    path = tmp_path / f"{naming}-{rest}.bvh"
    path.write_text(text)
    motion = bvh.parse_bvh(path)
    parts = {k: motion.joints[v].name for k, v in bvh.body_parts(motion).items()}
    nm = NAMINGS[naming]
    for side, word in (("left", "Left"), ("right", "Right")):
        arm = [a.replace("{S}", word) for a in nm["arm"]]
        leg = [a.replace("{S}", word) for a in nm["leg"]]
        assert [parts[f"{side}_{p}"] for p in ("clavicle", "upper_arm", "forearm", "hand")] == arm
        assert [parts[f"{side}_{p}"] for p in ("thigh", "shank", "foot")] == leg
    assert parts["chest"] == nm["chest"][-1] and parts["head"] == nm["head"]
    np.testing.assert_array_equal(bvh.body_axes(motion), [[0, 0, 1], [1, 0, 0], [0, 1, 0]])
    demo = H.quiet_ingest([path]).demonstration  # a .bvh input: the bvh skeleton by default
    person = check.bvh_arms(path, {s: tuple(a.replace("{S}", w) for a in nm["arm"][1:])
                                   for s, w in (("left", "Left"), ("right", "Right"))},
                            (nm["chest"][-1], nm["neck"]))
    robot = check.robot_arms(shipped_path(), demo.angles, demo.joint_names)
    for side in check.SIDES:
        for figure, err in check.compare(check.arm_figures(person[side]), check.arm_figures(robot[side])).items():
            assert np.max(err) < 1.0, (naming, rest, side, figure, float(np.max(err)))  # measured: 1e-5 deg


# ----------------------------------------------------------------------------- limits


def _arm_pose(chains, abduction, flexion, rotation, elbow, n=1):
    """Segment orientations of a left arm the robot reaches with these angles (degrees)."""
    group = next(g for g in chains.groups if g.link == "l_elbow")
    q = np.radians(np.tile([abduction, flexion, rotation], (n, 1)))
    upper = solve.group_rotation(group, q)
    fore = upper @ Rotation.from_euler("y", -np.radians(elbow)).as_matrix()
    eye = np.broadcast_to(np.eye(3), (n, 3, 3))
    segs = {k: eye for k in ("torso", "head", "right_upper_arm", "right_forearm", "right_hand")}
    return {**segs, "left_upper_arm": upper, "left_forearm": fore, "left_hand": fore}


def test_a_shoulder_raised_forward_past_90_takes_the_solution_inside_the_limits():
    """Flexion 100 deg: the canonical Davenport split (flexion within +-90) would read flexion 80
    with abduction and rotation 180 deg, past their limits; the other solution is inside them."""
    skel, chains = _chains()
    res = solve.retarget(_arm_pose(chains, 0.0, 100.0, 20.0, 60.0), chains,
                         {k: np.array(v) for k, v in skel.retarget.neutral.items()})
    got = dict(zip(res.joint_names, np.degrees(res.angles[0])))
    assert got["l_shoulder_flexion"] == pytest.approx(100.0, abs=1e-6)
    assert got["l_shoulder_abduction"] == pytest.approx(0.0, abs=1e-6)
    assert got["l_shoulder_rotation"] == pytest.approx(20.0, abs=1e-6)
    assert got["l_elbow_flexion"] == pytest.approx(60.0, abs=1e-6)
    assert solve.frames_past_limits(res.angles, res.joint_names, chains.limits()) == {}


def test_angles_past_a_limit_are_kept_and_counted():
    skel, chains = _chains()
    res = solve.retarget(_arm_pose(chains, 10.0, 30.0, 0.0, 125.0, n=3), chains,
                         {k: np.array(v) for k, v in skel.retarget.neutral.items()})
    col = res.joint_names.index("l_elbow_flexion")
    np.testing.assert_allclose(np.degrees(res.angles[:, col]), 125.0, atol=1e-6)  # not clamped to 115
    assert solve.frames_past_limits(res.angles, res.joint_names, chains.limits()) == {
        "l_elbow_flexion": {"below": 0, "above": 3}}


def test_ingest_robot_option_errors(tmp_path):
    from conftest import run_cli

    bag = H.write_segment_bag(tmp_path / "bag", H.gesture_angles(60))
    out = tmp_path / "d.h5"
    res = run_cli("ingest", str(bag), "-o", str(out), "--robot", "kuka_iiwa/model.urdf", "--quiet")
    assert res.returncode == 3 and "no [retarget.robots.lbr_iiwa] table" in res.stderr
    assert not out.exists()
    res = run_cli("ingest", str(bag), "-o", str(out), "--robot", str(tmp_path / "none.urdf"), "--quiet")
    assert res.returncode == 3 and "does not exist" in res.stderr and not out.exists()
    from gesturecli.errors import InputError
    from gesturecli.retarget import stage

    leg = load_skeleton("leg")  # no [retarget]: its own Cardan angles, and no robot to name
    assert stage.robot_chains(leg) is None
    with pytest.raises(InputError, match=r"skeleton leg has no \[retarget\] table"):
        stage.robot_chains(leg, "kuka_iiwa/model.urdf")


def test_skeleton_command_shows_the_links_each_segment_drives():
    from conftest import run_cli

    proc = run_cli("skeleton", "bvh")
    assert proc.returncode == 0, proc.stderr
    assert "ingest retargets through robot hoap3_like's chain (root link pelvis)" in proc.stdout
    assert "l_forearm, l_wrist" in proc.stdout and "sensors: bvh:left_upper_arm" in proc.stdout


def test_motion_sensors_keep_the_segments_twist_within_their_noise():
    """For motion sensors (noisy), the hinge's plane is taken only where it differs clearly from
    the segment's twist: a 40-degree difference on an elbow bent 60 deg is followed (forearm
    direction exact), a 2-degree one (the sensors' noise) is not, and the forearm is then off by
    at most twist_band_bound() (6.9 deg); for motion capture both are followed."""
    rng = np.random.default_rng(3)
    limb, hinge = np.array([0.0, 0.0, -1.0]), np.array([0.0, -1.0, 0.0])
    for twist_deg, followed in ((40.0, True), (2.0, False)):
        target = Rotation.from_euler("z", [[twist_deg]], degrees=True).as_matrix()  # its twist off the plane's
        bend = np.radians(60.0)
        fore = np.array([[np.sin(bend), 0.0, -np.cos(bend)]])  # bent forward in the x-z plane
        for noisy in (False, True):
            got = solve.hinge_reaching_twist(target, limb, hinge, fore, 1.0, noisy=noisy)
            normal = np.cross(got[0] @ limb, fore[0])
            off = np.degrees(solve.angle_between(got[0] @ hinge, normal / np.linalg.norm(normal)))
            if followed or not noisy:
                assert off < 0.1, (twist_deg, noisy, off)
            else:
                assert off == pytest.approx(twist_deg, abs=0.1)
    psi = np.radians(rng.uniform(-10, 10, 2000))
    bend = np.radians(rng.uniform(10, 130, 2000))
    target = Rotation.from_rotvec(psi[:, None] * limb).as_matrix()
    fore = np.column_stack([np.sin(bend), np.zeros(2000), -np.cos(bend)])
    got = solve.hinge_reaching_twist(target, limb, hinge, fore, 1.0, noisy=True)
    axis = np.einsum("tij,j->ti", got, hinge)  # the robot's hinge axis: it reaches the plane square to it
    off = np.degrees(np.abs(np.pi / 2 - solve.angle_between(axis, fore)))
    assert np.max(off) <= np.degrees(solve.twist_band_bound()) + 1e-9


def test_a_hierarchy_without_a_body_is_warned_about(tmp_path):
    """One arm on a spine and no head: the parts it lacks are named, with what to do."""
    path = tmp_path / "arm.bvh"
    path.write_text("\n".join([
        "HIERARCHY", "ROOT Hips", "{", "OFFSET 0 0 0", "CHANNELS 3 Zrotation Xrotation Yrotation",
        "JOINT Spine", "{", "OFFSET 0 10 0", "CHANNELS 3 Zrotation Xrotation Yrotation",
        "JOINT Arm", "{", "OFFSET 12 0 0", "CHANNELS 3 Zrotation Xrotation Yrotation",
        "End Site", "{", "OFFSET 25 0 0", "}", "}", "}", "}",
        "MOTION", "Frames: 2", "Frame Time: 0.01", "0 0 0 0 0 0 0 0 0", "0 0 0 0 0 0 1 0 0"]) + "\n")
    with pytest.warns(UserWarning, match=r"shows no chest, head, left_upper_arm.*--map JOINT=SEGMENT"):
        bvh.read_bvh(path)


def test_a_robot_whose_groups_cannot_be_split_is_refused():
    """Two joints on one link, or three whose middle axis is not square: an error naming them."""
    from gesturecli.errors import InputError

    tree = read_tree(shipped_path())
    links = {"left_upper_arm": ("l_upper_arm",)}  # abduction and flexion only: two joints
    with pytest.raises(InputError, match=r"2 joints \(l_shoulder_abduction, l_shoulder_flexion\) move link"):
        build_chains(tree, "hoap3_like", "torso", links)


def test_the_shipped_robot_tree_is_read_once_and_equals_its_urdf_read_again():
    import dataclasses

    from gesturecli.retarget.stage import _shipped_tree, robot_chains
    from gesturecli.robot.urdf import urdf_file

    tree = _shipped_tree()
    assert _shipped_tree() is tree
    with urdf_file(None) as path:
        fresh = read_tree(path)
    assert (tree.path, tree.root, tree.name, list(tree.joints)) == (fresh.path, fresh.root, fresh.name,
                                                                     list(fresh.joints))
    for child, joint in tree.joints.items():
        for f in dataclasses.fields(joint):
            assert np.array_equal(getattr(joint, f.name), getattr(fresh.joints[child], f.name)), (child, f.name)
    skel = load_skeleton()
    shipped, explicit = robot_chains(skel).chains, robot_chains(skel, urdf=path).chains
    assert repr(shipped.__dict__.keys()) == repr(explicit.__dict__.keys())
    for name in vars(shipped):
        a, b = getattr(shipped, name), getattr(explicit, name)
        assert repr(a) == repr(b), name  # the same chains from the tree read once as from the file


def test_a_joint_past_its_limit_in_most_frames_is_warned_about_and_a_turn_round_is_named():
    from gesturecli.retarget.stage import warn_past_limits

    t = np.linspace(0.0, 1.0, 100)
    angles = np.column_stack([np.radians(-200.0 * t), np.radians(60.0 + 0.0 * t), np.radians(47.0 + 0.0 * t)])
    names = ("waist_yaw", "elbow", "wrist")
    limits = {n: (np.radians(-45.0), np.radians(45.0)) for n in names}
    past = solve.frames_past_limits(angles, names, limits)
    with pytest.warns(UserWarning) as rec:
        warn_past_limits(angles, names, limits, past)
    messages = [str(w.message) for w in rec]
    assert len(messages) == 2  # the wrist is past by 2 deg only, within the 5-deg margin
    # waist: past -50 deg from t = 0.25 (frames 25..99 of 100), a turn of 200 deg
    assert messages[0].startswith("waist_yaw is past the robot's limits (-45 .. 45 deg) by more than 5 deg "
                                  "in most of the take (from -200 to 0 deg)")
    assert "turns through 200 deg, more than half a turn: the demonstrator turned round" in messages[0]
    assert messages[1].startswith("elbow is past") and "(from 60 to 60 deg)" in messages[1]
    assert "turned round" not in messages[1]


def test_the_walk_that_turns_round_warns_that_the_waist_takes_the_turn(realdata):
    """PyMO's figure-8 walk: the chest's heading turns 276 deg; the waist follows it past its limit."""
    with pytest.warns(UserWarning, match=r"waist_yaw is past .* in most of the take \(from -200 to 76 deg\).*"
                                         r"turns through 276 deg"):
        ingest([realdata / "bvh" / "pymo_AV_8Walk_Meredith_HVHA_Rep1.bvh"], steps=0)


def test_the_waist_follows_the_turn_of_the_persons_shoulder_line(realdata):
    """PyMO's figure-8 walk turns the chest through 288 deg (its shoulder line); waist_yaw is the chest's turn about the
    vertical from the heading, so it must follow the turn of the line between the shoulders (BVH
    forward kinematics, LeftArm - RightArm projected on the floor), sign included.

    The arm tests cannot see the waist: their directions are in the chest frame, which turns with
    it. Measured: 7.3 deg at the 95th percentile, 9.3 at most (the clavicles move the shoulder
    joints); with waist_yaw's sign flipped, 386 deg.
    """
    from gesturecli.ingest.bvh import body_axes, parse_bvh

    path = realdata / "bvh" / "pymo_AV_8Walk_Meredith_HVHA_Rep1.bvh"
    motion = parse_bvh(path)
    pos = motion.world_positions()
    k = {j.name: i for i, j in enumerate(motion.joints)}
    up = np.asarray(body_axes(motion)[2], dtype=float)
    line = pos[:, k["LeftArm"]] - pos[:, k["RightArm"]]
    line -= np.outer(line @ up, up)
    turn = np.unwrap(np.arctan2(np.cross(line[0], line) @ up, line @ line[0]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        demo = ingest([path], steps=0).demonstration
    waist = demo.angles[:, demo.joint_names.index("waist_yaw")]
    assert np.degrees(np.ptp(turn)) > 270.0
    error = np.degrees(waist - turn)
    error = np.abs(error - np.median(error))
    assert np.percentile(error, 95) < 10.0 and error.max() < 15.0, (np.percentile(error, 95), error.max())
