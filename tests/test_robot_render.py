"""Headless rendering: frames, camera geometry, writers and the render pipeline (small images)."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
from PIL import Image

from gesturecli.errors import DataError, OutputError, SettingError
from gesturecli.joints import ROBOT_JOINTS
from gesturecli.robot import hoap3_model as hm
from gesturecli.robot import render as rr
from gesturecli.robot.motion import Motion, frame_phases, sample
from gesturecli.robot.simulation import Simulation
from gesturecli.robot.urdf import urdf_file

W, H = 64, 48


@pytest.fixture(scope="module")
def scene():
    with urdf_file() as path, Simulation(path) as sim:
        view = rr.place_camera(rr.CameraSpec(), W, H, hm.ROBOT_HEIGHT)
        yield sim, view, rr.FrameRenderer(sim, view, floor_radius=1.0)


def robot_pixels(frame, background):
    return np.any(frame != background, axis=2)


def test_frame_is_not_blank_and_shows_the_whole_robot(scene):
    sim, view, renderer = scene
    sim.set_posture(np.zeros(16))
    frame = renderer.draw()
    assert frame.shape == (H, W, 3) and frame.dtype == np.uint8
    mask = robot_pixels(frame, renderer.background)
    # the robot, 0.6 m tall seen from 1.2 m, covers a few percent of the image, not all of it
    assert 0.03 < mask.mean() < 0.5
    assert frame.std() > 10
    rows = np.flatnonzero(mask.any(axis=1))
    assert rows[0] > 0 and rows[-1] < H - 1  # head and feet inside the frame


def test_frames_differ_as_the_arms_move(scene):
    sim, _, renderer = scene
    idx = sim.joint_names.index("l_shoulder_abduction")
    sim.set_posture(np.zeros(16))
    rest = renderer.draw()
    raised = np.zeros(16)
    raised[idx] = math.pi / 2
    sim.set_posture(raised)
    moved = renderer.draw()
    changed = np.any(rest != moved, axis=2)
    assert changed.mean() > 0.005
    # the arm went to the robot's left, which the front camera shows on the image's right half
    cols = np.flatnonzero(changed.any(axis=0))
    assert cols.mean() > W / 2


def test_projection_matches_pybullet_rendering(scene):
    """Our camera model (used for the floor and labels) puts the hand on the robot's pixels."""
    sim, view, renderer = scene
    raised = np.zeros(16)
    raised[sim.joint_names.index("r_shoulder_abduction")] = math.pi / 2
    sim.set_posture(raised)
    frame = renderer.draw()
    mask = robot_pixels(frame, renderer.background)
    # the palm centre (30 mm back from the hand point, towards the shoulder), the head, a foot
    points = np.array([sim.link_positions(["r_hand_point"])[0] + [0.0, 0.03, 0.0],
                       [0.0, 0.0, hm.ROBOT_HEIGHT - 0.04],
                       [0.01, hm.HIP_HALF_WIDTH, 0.02]])
    pixels, in_front = view.project(points)
    assert in_front.all()
    for u, v in pixels:
        assert mask[int(v) - 1:int(v) + 2, int(u) - 1:int(u) + 2].any(), (u, v)
    # beside the robot, at shoulder height: background
    (u, v), = view.project(np.array([[0.0, 0.25, hm.SHOULDER_HEIGHT]]))[0]
    assert not mask[int(v) - 1:int(v) + 2, int(u) - 1:int(u) + 2].any()
    above = view.project(np.array([[0.0, 0.0, 2.0]]))[0][0]
    assert above[1] < 0  # 2 m up is above the top edge


def test_backdrop_has_a_floor_below_and_background_above(scene):
    _, view, renderer = scene
    bg = renderer.background
    np.testing.assert_array_equal(bg[0, 0], np.rint(rr.BACKGROUND).astype(np.uint8))
    floor = bg[-3:, :, :].reshape(-1, 3).astype(float)
    tiles = np.array(rr.FLOOR_TILES)
    dist = np.min(np.linalg.norm(floor[:, None, :] - tiles[None], axis=2), axis=1)
    assert np.mean(dist < 2) > 0.9  # the bottom rows are floor tiles
    below = rr.backdrop(rr.View((1.0, 0.0, -0.5), (0.0, 0.0, 0.0), 45.0, W, H), 1.0)
    assert np.all(below == np.rint(rr.BACKGROUND).astype(np.uint8))  # no floor seen from below


def test_camera_defaults_and_errors():
    view = rr.place_camera(rr.CameraSpec(), 320, 240, 0.6)
    assert view.target == (0.0, 0.0, pytest.approx(0.36))
    assert view.eye[0] > 1.0 and abs(view.eye[1]) < 1e-12 and view.eye[2] > view.target[2]
    side = rr.place_camera(rr.CameraSpec(yaw=90, pitch=0, distance=2.0), 320, 240, 0.6)
    np.testing.assert_allclose(side.eye, [0.0, 2.0, 0.36], atol=1e-12)
    wide = rr.place_camera(rr.CameraSpec(), 320, 240, 0.6, half_span=0.45)
    assert np.linalg.norm(np.subtract(wide.eye, wide.target)) > np.linalg.norm(
        np.subtract(view.eye, view.target))
    with pytest.raises(SettingError, match="camera_pitch 90.5: must be between -90 and 90"):
        rr.place_camera(rr.CameraSpec(pitch=90.5), 320, 240, 0.6)
    down = rr.place_camera(rr.CameraSpec(pitch=90), 320, 240, 0.6)  # straight down, drawn at 89.9 (issue 29)
    drop = np.subtract(down.eye, down.target)
    assert drop[2] / np.linalg.norm(drop) == pytest.approx(math.sin(math.radians(rr.MAX_DRAWN_PITCH)))
    with pytest.raises(SettingError, match="camera_distance -1: must be positive"):
        rr.place_camera(rr.CameraSpec(distance=-1), 320, 240, 0.6)


def test_decorate_draws_timeline_and_text():
    blank = np.full((H, W, 3), 255, np.uint8)
    start = np.asarray(rr.decorate(blank, 0.0, ""))
    end = np.asarray(rr.decorate(blank, 1.0, "t = 1 s"))
    bar = max(2, H // 80)
    assert np.all(end[-bar:, :, :] == rr.TIMELINE_COLOUR)
    assert np.sum(np.any(start[-bar:] != 255, axis=2)) <= bar  # only a stub at phase 0
    assert np.any(end[: H // 3] != 255)  # the corner text


def test_output_kinds(tmp_path):
    assert rr.output_kind(tmp_path / "a.gif") == "gif"
    assert rr.output_kind(tmp_path / "a.MP4") == "mp4"
    assert rr.output_kind(str(tmp_path / "frames") + "/") == "png"
    assert rr.output_kind(tmp_path) == "png"
    with pytest.raises(OutputError, match="use a .gif or .mp4"):
        rr.output_kind(tmp_path / "a.avi")
    with pytest.raises(OutputError, match="does not exist"):
        rr.check_output(tmp_path / "missing" / "a.gif")
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "notes.txt").write_text("x")
    with pytest.raises(OutputError, match="holds other files"):
        rr.check_output(busy)


def gradient_frames(n):
    return [np.full((H, W, 3), 20 * k, np.uint8) for k in range(n)]


def test_gif_has_the_requested_number_of_frames(tmp_path):
    out = tmp_path / "a.gif"
    assert rr.write_animation(gradient_frames(7), out, fps=20) == 7
    with Image.open(out) as im:
        assert im.n_frames == 7
        assert im.info["duration"] == 50
    assert [p.name for p in tmp_path.iterdir()] == ["a.gif"]  # no temporary file left


def test_png_folder_replaces_earlier_frames(tmp_path):
    out = tmp_path / "frames"
    assert rr.write_animation(gradient_frames(4), out, fps=10) == 4
    assert rr.write_animation(gradient_frames(2), out, fps=10) == 2
    assert sorted(p.name for p in out.iterdir()) == ["frame_00000.png", "frame_00001.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["frames"]


def test_failed_write_leaves_nothing(tmp_path):
    def broken():
        yield np.zeros((H, W, 3), np.uint8)
        raise KeyboardInterrupt

    for name in ("a.gif", "frames"):
        with pytest.raises(KeyboardInterrupt):
            rr.write_animation(broken(), tmp_path / name, fps=10)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.skipif(not rr.video_writer_available(), reason="imageio-ffmpeg (video extra) not installed")
def test_mp4_frame_count_and_odd_size(tmp_path):
    import imageio.v2 as imageio

    out = tmp_path / "a.mp4"
    frames = [np.full((H + 1, W + 1, 3), 30 * k, np.uint8) for k in range(6)]
    assert rr.write_animation(frames, out, fps=12) == 6
    reader = imageio.get_reader(str(out))
    try:
        assert reader.count_frames() == 6
        assert tuple(reader.get_meta_data()["size"]) == (W + 2, H + 2)
    finally:
        reader.close()


def test_mp4_without_the_video_extra_is_refused(tmp_path, monkeypatch):
    monkeypatch.setattr(rr, "video_writer_available", lambda: False)
    with pytest.raises(OutputError, match="gesturecli\\[video\\]"):
        rr.check_output(tmp_path / "a.mp4")


# ----------------------------------------------------------------------------- sampling and pipeline


def test_frame_phases_and_sampling():
    assert len(frame_phases(2.0, 25)) == 51
    assert len(frame_phases(2.0, 25, n_frames=7)) == 7
    with pytest.raises(SettingError, match="fps 0: must be positive"):
        frame_phases(2.0, 0)
    with pytest.raises(SettingError, match="frames 1: must be at least 2"):
        frame_phases(2.0, 25, n_frames=1)
    with pytest.raises(DataError, match="an animation needs at least 2 frames"):
        frame_phases(0.01, 25)
    m = Motion(np.array([1.0, 2.0, 3.0]), ("a", "b"), np.array([[0.0, np.nan], [1.0, np.nan], [4.0, np.nan]]),
               "x", "trajectory", "x")
    t, a = sample(m, np.array([0.0, 0.25, 1.0]))
    np.testing.assert_allclose(t, [0.0, 0.5, 2.0])
    np.testing.assert_allclose(a[:, 0], [0.0, 0.5, 4.0])
    assert np.all(np.isnan(a[:, 1]))


def test_load_motion_reads_models_trajectories_and_demonstrations(tmp_path):
    from synthetic import synthetic_demonstration

    from gesturecli import model as gm
    from gesturecli import storage
    from gesturecli.robot.motion import load_motion

    demo = synthetic_demonstration(1, seed=4, n_samples=50)
    model = gm.fit_model([demo], steps=30, n_components=2, seed=0)
    storage.write_model(model, tmp_path / "m.h5")
    traj = gm.reproduce(model)
    for name in ("t.csv", "t.h5"):
        storage.write_trajectory(traj, tmp_path / name)
    for name in ("d.csv", "d.h5"):
        storage.write_demonstration(demo, tmp_path / name)
    m = load_motion(tmp_path / "m.h5", steps=12)
    assert (m.kind, m.label, m.angles.shape) == ("model", demo.gesture, (12, 16))
    np.testing.assert_allclose(m.angles, gm.reproduce(model, steps=12).angles)
    for name in ("t.csv", "t.h5"):
        t = load_motion(tmp_path / name)
        assert t.kind == "trajectory" and t.joint_names == ROBOT_JOINTS  # no *_std columns
        np.testing.assert_allclose(t.angles, traj.angles, atol=1e-6)
    for name in ("d.csv", "d.h5"):
        d = load_motion(tmp_path / name)
        assert d.kind == "demonstration"
        np.testing.assert_allclose(d.angles, demo.angles, atol=1e-12)
        assert d.duration == pytest.approx(demo.duration)


def write_trajectory_csv(path, n=30, duration=1.2, abduction_overshoot=0.3):
    """Left arm raised forward, right arm sideways; left abduction dips below its 0 limit."""
    t = np.linspace(0.0, duration, n)
    s = np.sin(np.pi * t / duration)
    a = np.zeros((n, len(ROBOT_JOINTS)))
    a[:, ROBOT_JOINTS.index("l_shoulder_flexion")] = 1.5 * s
    a[:, ROBOT_JOINTS.index("r_shoulder_abduction")] = 1.2 * s
    a[:, ROBOT_JOINTS.index("l_shoulder_abduction")] = -abduction_overshoot * s
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time", *ROBOT_JOINTS])
        for row in np.column_stack([t, a]):
            w.writerow([repr(float(v)) for v in row])
    return t, a


def test_render_pipeline_with_hand_paths_and_beside(tmp_path):
    src = tmp_path / "traj.csv"
    t, a = write_trajectory_csv(src)
    out = tmp_path / "anim.gif"
    calls = []
    result = rr.render_gesture(
        rr.RenderRequest(input=src, output=out, width=W, height=H, n_frames=6, beside=src, hand_paths=True),
        progress=lambda done, total, _what: calls.append((done, total)))
    assert calls == [(k, 6) for k in range(1, 7)]
    assert result.n_frames == 6
    with Image.open(out) as im:
        assert im.n_frames == 6 and im.size == (W, H)
    (demo, main) = result.motions
    assert (demo.label, main.label) == ("demonstration", "traj")
    # l_shoulder_abduction < 0 (beyond the 0 limit) wherever sin > 0: every frame but the two ends
    clamped = {c.name: c.share for c in main.clamped}
    assert list(clamped) == ["l_shoulder_abduction"]
    assert clamped["l_shoulder_abduction"] == pytest.approx(4 / 6)
    csv_path, png_path = result.hand_path_files
    assert png_path.stat().st_size > 1000
    rows = list(csv.reader(line for line in open(csv_path) if not line.startswith("#")))
    assert rows[0][:7] == ["time", "l_hand_x", "l_hand_y", "l_hand_z", "r_hand_x", "r_hand_y", "r_hand_z"]
    assert rows[0][7] == "demonstration_l_hand_x"
    data = np.array(rows[1:], dtype=float)
    assert data.shape == (len(t), 13)  # the input's own samples
    np.testing.assert_allclose(data[:, 1:7], data[:, 7:13], atol=1e-6)  # same motion on both robots
    # at the middle sample the left arm is 1.5 rad forward: hand in front at ~shoulder height
    mid = len(t) // 2
    flex = a[mid, ROBOT_JOINTS.index("l_shoulder_flexion")]
    np.testing.assert_allclose(
        data[mid, 1:4],
        [hm.ARM_LENGTH * math.sin(flex), hm.SHOULDER_HALF_WIDTH, hm.SHOULDER_HEIGHT - hm.ARM_LENGTH * math.cos(flex)],
        atol=1e-4)
