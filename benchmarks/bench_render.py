"""Rendering benchmark: frames per second of ``gesturecli render`` at 320x240, whole robot.

Rows (see benchmarks/README.md):

1. Our frame loop (set the 16 joint angles, TinyRenderer, lay the robot over the ray-cast
   floor, draw the labels and timeline) against a bare ``getCameraImage`` loop on the same
   robot and camera with nothing else: the overhead of our pipeline over PyBullet itself.
2. The same frame loop against one whose floor is PyBullet geometry (a box under the robot,
   the straightforward way): why the floor is ray-cast once instead.
3. 100 frames end to end (``render_gesture``: read a trajectory, map, clamp, render, encode the
   GIF) against the bare ``getCameraImage`` time for 100 frames, a lower bound for any
   TinyRenderer pipeline.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np
from run import timeit

from gesturecli.joints import ROBOT_JOINTS
from gesturecli.robot import render as rr
from gesturecli.robot.hoap3_model import ROBOT_HEIGHT
from gesturecli.robot.simulation import Simulation
from gesturecli.robot.urdf import urdf_file

W, H = 320, 240


def postures(n: int) -> np.ndarray:
    """A two-arm wave within the joint limits, shape (n, 16)."""
    s = np.sin(np.linspace(0.0, np.pi, n))
    a = np.zeros((n, len(ROBOT_JOINTS)))
    for name, amp in (("l_shoulder_flexion", 2.0), ("l_elbow_flexion", 1.0), ("r_shoulder_abduction", 1.4),
                      ("r_elbow_flexion", 1.5), ("head_pan", 0.6), ("waist_yaw", 0.3)):
        a[:, ROBOT_JOINTS.index(name)] = amp * s
    return a


def _pipeline_loop(sim, renderer, angles):
    n = len(angles)
    for k in range(n):
        sim.set_posture(angles[k], ROBOT_JOINTS)
        rr.decorate(renderer.draw(), k / (n - 1), f"bench   t = {k / 25:.2f} s")


def _bare_loop(sim, view, n):
    pb = sim._pb
    vm, pm = view.matrices(pb)
    for _ in range(n):
        pb.getCameraImage(W, H, vm, pm, renderer=pb.ER_TINY_RENDERER, physicsClientId=sim.client)


def _floor_geometry_loop(sim, view, angles):
    pb = sim._pb
    vm, pm = view.matrices(pb)
    n = len(angles)
    for k in range(n):
        sim.set_posture(angles[k], ROBOT_JOINTS)
        _, _, rgba, _, _ = pb.getCameraImage(W, H, vm, pm, renderer=pb.ER_TINY_RENDERER,
                                             physicsClientId=sim.client, **rr.LIGHT)
        frame = np.asarray(rgba, dtype=np.uint8).reshape(H, W, 4)[:, :, :3]
        rr.decorate(frame, k / (n - 1), f"bench   t = {k / 25:.2f} s")


def run(quick: bool = False) -> list[dict]:
    n = 30 if quick else 100
    repeat = 1 if quick else 3
    angles = postures(n)
    rows = []
    with urdf_file() as urdf:
        with Simulation(urdf) as sim:
            view = rr.place_camera(rr.CameraSpec(), W, H, ROBOT_HEIGHT)
            renderer = rr.FrameRenderer(sim, view, floor_radius=1.6 * ROBOT_HEIGHT)
            ours = timeit(lambda: _pipeline_loop(sim, renderer, angles), repeat=repeat)
            bare = timeit(lambda: _bare_loop(sim, view, n), repeat=repeat)
        with Simulation(urdf) as sim:
            pb = sim._pb
            box = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[1.0, 1.0, 0.005], rgbaColor=[0.76, 0.75, 0.72, 1],
                                       physicsClientId=sim.client)
            pb.createMultiBody(0, baseVisualShapeIndex=box, basePosition=[0, 0, -0.005], physicsClientId=sim.client)
            floor = timeit(lambda: _floor_geometry_loop(sim, view, angles), repeat=repeat)
    rows.append({
        "benchmark": f"render {n} frames {W}x{H}, whole robot: our frame loop (postures, TinyRenderer, floor, labels)",
        "ours": n / ours, "alternative": "bare pybullet getCameraImage loop, robot only, same camera",
        "theirs": n / bare, "unit": "frames/s", "higher_is_better": True,
        "note": "ratio < 1 is our overhead over PyBullet itself",
    })
    rows.append({
        "benchmark": f"render {n} frames {W}x{H}: floor ray-cast once (ours)",
        "ours": n / ours, "alternative": "floor as PyBullet geometry (a 2 m box), same loop",
        "theirs": n / floor, "unit": "frames/s", "higher_is_better": True,
        "note": "TinyRenderer rasterises the big floor triangles in every frame",
    })
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "wave.csv"
        t = np.linspace(0.0, (n - 1) / 25, n)
        np.savetxt(src, np.column_stack([t, angles]), delimiter=",", header="time," + ",".join(ROBOT_JOINTS),
                   comments="")
        req = rr.RenderRequest(input=src, output=Path(tmp) / "wave.gif", width=W, height=H, fps=25.0)
        end_to_end = timeit(lambda: rr.render_gesture(req), repeat=repeat)
    rows.append({
        "benchmark": f"{n} frames {W}x{H} end to end to a GIF (read, map, clamp, render, encode)",
        "ours": end_to_end, "alternative": f"bare getCameraImage for {n} frames (lower bound)",
        "theirs": bare, "unit": "s", "higher_is_better": False,
        "note": "includes PyBullet start-up, URDF loading and GIF encoding",
    })
    return rows


if __name__ == "__main__":
    for row in run(quick="--quick" in sys.argv):
        print(row)
