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
    if fmt == "jointstate":
        t = np.arange(n) / 100.0
        return H.write_joint_bag(folder / "js", t, {f"j{k}": theta[:, k] for k in range(7)})
    raise ValueError(fmt)


_SCRIPT = r"""
import json, sys, tracemalloc, warnings
from pathlib import Path
warnings.simplefilter("ignore")
fmt, path = sys.argv[1], Path(sys.argv[2])
CAPACITY = int(sys.argv[3])
from gesturecli.ingest.pipeline import ingest, read_input


def run():
    if fmt.startswith("ingest-"):
        steps = int(fmt.rsplit("-", 1)[1])
        demo = ingest([path], steps=steps, heading="world", skeleton=str(path.parent / "lab.toml"),
                      capacity=CAPACITY if steps else None).demonstration
        return [demo.time, demo.angles]
    kind = {"jointstate": "rosbag"}.get(fmt, fmt)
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
    return {"xsens": 1, "csv": SEGMENTS, "joint-csv": 16, "mvnx": SEGMENTS + 1, "jointstate": 7}.get(fmt, SEGMENTS)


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
