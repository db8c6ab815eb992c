"""Peak memory of each reader, and of ``ingest``, against the length of the recording.

Used by bench_ingest.py: synthetic recordings of each format, one and ten times long, each read
in a fresh process (``python reader_memory.py FORMAT PATH``) that prints the Python-traced peak
(tracemalloc) of the read and the bytes of what it returns. A reader is flat when the peak per
sample stays near the bytes per sample of its output arrays (time, values, places).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
SEGMENTS = 8


def write_recording(folder: Path, fmt: str, n: int) -> Path:
    """A synthetic recording of ``n`` samples in format ``fmt``; returns the path to read."""
    sys.path.insert(0, str(HERE.parent / "tests"))
    import ingest_helpers as H

    theta = H.gesture_angles(n, still=min(200, n // 4), seed=3)
    folder.mkdir(parents=True, exist_ok=True)
    if fmt in ("xsens", "ingest-xsens-0", "ingest-xsens-100"):
        paths = H.write_mtmanager_set(folder / "mt", theta, seed=3)
        return paths[0] if fmt == "xsens" else folder / "mt"
    if fmt == "csv":
        return H.write_orientation_csv(folder / "o.csv", np.arange(n) / 100.0, H.sensor_recording(theta, 3))
    if fmt == "joint-csv":
        path = folder / "j.csv"
        rows = np.column_stack([np.arange(n) / 100.0, theta])
        header = "time," + ",".join(f"j{k}" for k in range(theta.shape[1]))
        np.savetxt(path, rows, delimiter=",", header=header, comments="", fmt="%.17g")
        return path
    if fmt == "mvnx":
        return H.write_mvnx_recording(folder / "r.mvnx", theta, rate=100.0)
    if fmt in ("jointstate", "jointstate-ros1", "ingest-jointstate-100"):
        t = np.arange(n) / 100.0
        ros2 = fmt != "jointstate-ros1"
        return H.write_joint_bag(folder / ("js" if ros2 else "js.bag"), t, {f"j{k}": theta[:, k] for k in range(7)},
                                 ros2=ros2)
    if fmt == "apdm":
        return write_apdm(folder / "apdm.csv", H.sensor_recording(theta, 3))
    if fmt == "xsensdot":
        return write_xsensdot(folder / "dot_D4-22-CD-00-8C-B7.csv", H.sensor_recording(theta, 3))
    if fmt == "bvh":
        return write_bvh(folder / "r.bvh", theta)
    raise ValueError(fmt)


def write_apdm(path: Path, sensors: dict) -> Path:
    """An APDM ``Format=7`` export: Time (us), then per sensor an Orientation block S X Y Z."""
    row1, row2, row3, cols = ["Format=7"], ["Time"], [""], []
    for k, (name, rot) in enumerate(sensors.items()):
        row1 += [str(5700 + k), "", "", name]
        row2 += ["Orientation", "", "", ""]
        row3 += ["S", "X", "Y", "Z"]
        cols.append(rot.as_quat()[:, [3, 0, 1, 2]])
    n = cols[0].shape[0]
    data = np.column_stack([1_600_000_000_000_000 + np.arange(n) * 7812] + cols)
    fmt = ["%d"] + ["%.9f"] * (data.shape[1] - 1)
    with open(path, "w") as fh:
        fh.write("\n".join(",".join(r) for r in (row1, row2, row3)) + "\n")
        np.savetxt(fh, data, delimiter=",", fmt=fmt)
    return path


def write_xsensdot(path: Path, sensors: dict) -> Path:
    """An Xsens DOT PC SDK log of one sensor: SampleTimeFine (us) and Quat_W..Z."""
    rot = next(iter(sensors.values()))
    n = len(rot)
    data = np.column_stack([1000 + np.arange(n) * 16667, rot.as_quat()[:, [3, 0, 1, 2]]])
    with open(path, "w") as fh:
        fh.write("DeviceTag: Xsens DOT,FirmwareVersion: 2.0.0,OutputRate: 60\n")
        fh.write("SampleTimeFine,Quat_W,Quat_X,Quat_Y,Quat_Z\n")
        np.savetxt(fh, data, delimiter=",", fmt=["%d"] + ["%.9f"] * 4)
    return path


def write_bvh(path: Path, theta: np.ndarray) -> Path:
    """A BVH file: a root with position and rotation channels and a chain of 7 rotating joints."""
    joints = 8
    lines = ["HIERARCHY", "ROOT Hips", "{", "  OFFSET 0 0 0",
             "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"]
    for k in range(1, joints):
        lines += [f"JOINT J{k}", "{", "  OFFSET 0 10 0", "  CHANNELS 3 Zrotation Xrotation Yrotation"]
    lines += ["End Site", "{", "  OFFSET 0 5 0", "}"] + ["}"] * joints
    n = theta.shape[0]
    deg = np.rad2deg(np.concatenate([theta, theta], axis=1)[:, :3 * joints])
    values = np.column_stack([np.zeros((n, 3)), deg])
    with open(path, "w") as fh:
        fh.write("\n".join(lines + ["MOTION", f"Frames: {n}", "Frame Time: 0.01"]) + "\n")
        np.savetxt(fh, values, fmt="%.6f")
    return path


_SCRIPT = r"""
import json, sys, tracemalloc, warnings
from pathlib import Path
warnings.simplefilter("ignore")
fmt, path = sys.argv[1], Path(sys.argv[2])
CAPACITY = int(sys.argv[3])
from gesturecli.ingest.pipeline import ingest, read_input


def run():
    if fmt.startswith("ingest-jointstate-"):
        steps = int(fmt.rsplit("-", 1)[1])
        demo = ingest([path], steps=steps, modality="kinesthetic", capacity=CAPACITY).demonstration
        return [demo.time, demo.angles]
    if fmt.startswith("ingest-"):
        steps = int(fmt.rsplit("-", 1)[1])
        demo = ingest([path], steps=steps, heading="world", skeleton=str(path.parent / "lab.toml"),
                      capacity=CAPACITY if steps else None).demonstration
        return [demo.time, demo.angles]
    kind = {"jointstate": "rosbag", "jointstate-ros1": "rosbag"}.get(fmt, fmt)
    arrays = {}
    for s in read_input(path, kind):
        for a in (s.time, getattr(s, "quat", getattr(s, "position", None)), s.place):
            if a is not None:
                arrays[id(a)] = a
    return list(arrays.values())


run()  # warm-up: imports and one-time caches
tracemalloc.start()
out = run()
peak = tracemalloc.get_traced_memory()[1]
print(json.dumps([peak, sum(a.nbytes for a in out)]))
"""


#: Samples kept per stream by ``ingest --steps 100`` here (the default, max(20000, 100 x steps), is
#: reached only by recordings longer than these): small enough to show the bound at these sizes.
CAPACITY = 2000


def measure(fmt: str, path: Path) -> tuple[int, int]:
    """(traced peak bytes, output bytes) of reading ``path`` in a fresh process."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(HERE.parent) + os.pathsep + env.get("PYTHONPATH", "")
    out = subprocess.run([sys.executable, "-c", _SCRIPT, fmt, str(path), str(CAPACITY)],
                         capture_output=True, text=True, env=env, check=True, timeout=3600)
    peak, size = json.loads(out.stdout.strip().splitlines()[-1])
    return int(peak), int(size)


def samples_per_row(fmt: str) -> int:
    """Samples (one per sensor, segment or joint and time step) in one time step of the recording."""
    return {"xsens": 1, "xsensdot": 1, "csv": SEGMENTS, "joint-csv": 16, "mvnx": SEGMENTS + 1,
            "jointstate": 7, "jointstate-ros1": 7}.get(fmt, SEGMENTS)


if __name__ == "__main__":
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        for fmt in sys.argv[1:]:
            for n in (3000, 30000):
                p = write_recording(Path(folder) / f"{fmt}-{n}", fmt, n)
                if fmt.startswith("ingest"):
                    sys.path.insert(0, str(HERE.parent / "tests"))
                    import ingest_helpers as H

                    H.mapping_toml(p.parent / "lab.toml")
                print(fmt, n, measure(fmt, p), flush=True)
