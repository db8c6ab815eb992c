"""Peak memory of ``ingest --steps 0`` on a long recording, against twice its output (issue 30).

Eight MT Manager exports of a synthetic person (``reader_memory.write_recording``, the same files
as the reader memory table, but an hour long at 100 Hz: 360,000 rows each, 120,000 in quick
mode), ingested with every sample kept and retargeted to the shipped robot, in a fresh process
after a warm-up ingest of a short set: the peak resident memory (``VmHWM``, reset through
``/proc/self/clear_refs`` after the warm-up) above the resident memory before the ingest, against
twice the bytes of the demonstration's arrays (time and angles), the target. A ratio above 1
means the ingest stayed under 2x its output. The long streams' quaternions are kept in a
temporary file (gesturecli/ingest/spill.py); docs/ingest.md (Memory) has the breakdown.
The same for a ROS 2 bag of 8 Imu topics (``bench_ingest.write_bag``, 1800 s, 600 s in quick mode,
warmed up on a 30 s one), whose topics are spilled as they are decoded.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent

_SCRIPT = r"""
import json, sys, warnings
from pathlib import Path
warnings.simplefilter("ignore")
from gesturecli.ingest.pipeline import ingest


def status(key):
    with open("/proc/self/status") as fh:
        return next(int(line.split()[1]) for line in fh if line.startswith(key + ":")) * 1024


def run(folder):
    if folder.is_dir() and (folder / "metadata.yaml").exists():  # a bag: the default skeleton and heading
        return ingest([folder], steps=0).demonstration
    return ingest([folder], steps=0, heading="world", skeleton=str(folder.parent / "lab.toml")).demonstration


run(Path(sys.argv[1]))  # imports and one-time caches
with open("/proc/self/clear_refs", "w") as fh:
    fh.write("5")  # VmHWM := VmRSS
before = status("VmRSS")
demo = run(Path(sys.argv[2]))
print(json.dumps([status("VmHWM") - before, demo.time.nbytes + demo.angles.nbytes, demo.n_samples]))
"""


def _recording(folder: Path, rows: int) -> Path:
    sys.path.insert(0, str(HERE))
    sys.path.insert(0, str(HERE.parent / "tests"))
    import ingest_helpers as H
    import reader_memory

    path = reader_memory.write_recording(folder / f"mt-{rows}", "ingest-xsens-0", rows)
    H.mapping_toml(path.parent / "lab.toml")
    return path


def _bags(folder: Path, seconds: float) -> tuple[Path, Path]:
    """A 30 s and a ``seconds`` ROS 2 sqlite3 bag of 8 Imu topics at 100 Hz (bench_ingest.write_bag)."""
    sys.path.insert(0, str(HERE))
    import bench_ingest

    short, long = folder / "bag-30", folder / f"bag-{seconds:g}"
    bench_ingest.write_bag(short, 30.0, ros2=True)
    bench_ingest.write_bag(long, seconds, ros2=True)
    return short, long


def _peak(short: Path, long: Path) -> tuple[int, int, int]:
    """(peak RSS above the RSS before, output bytes, frames) of ingesting ``long`` after ``short``."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(HERE.parent) + os.pathsep + env.get("PYTHONPATH", "")
    out = subprocess.run([sys.executable, "-c", _SCRIPT, str(short), str(long)], capture_output=True,
                         text=True, env=env, check=True, timeout=3600)
    return tuple(json.loads(out.stdout.strip().splitlines()[-1]))


def _row(what: str, peak: int, output: int) -> dict:
    return {"benchmark": f"peak RSS of ingest --steps 0 above the RSS before it, {what}",
            "ours": peak / 2**20, "alternative": "twice the output (time and angles: the target)",
            "theirs": 2 * output / 2**20, "unit": "MiB", "higher_is_better": False,
            "note": f"output {output / 2**20:.1f} MiB; peak {peak / output:.2f}x the output"}


def run(quick: bool = False) -> list[dict]:
    rows = 120_000 if quick else 360_000
    if not Path("/proc/self/clear_refs").exists():  # pragma: no cover - not Linux
        return []
    with tempfile.TemporaryDirectory() as folder:
        peak, output, frames = _peak(_recording(Path(folder), 3000), _recording(Path(folder), rows))
        out = [_row(f"8 MT Manager exports of {frames} frames ({frames / 360000:.3g} h at 100 Hz), retargeted",
                    peak, output)]
    with tempfile.TemporaryDirectory() as folder:  # a bag's topics are spilled as they are decoded
        peak, output, frames = _peak(*_bags(Path(folder), 600.0 if quick else 1800.0))
        out.append(_row(f"ROS 2 sqlite3 bag of 8 Imu topics, {frames} frames ({frames / 100:g} s at 100 Hz), "
                        "default skeleton, retargeted", peak, output))
    return out


if __name__ == "__main__":
    for row in run(quick="--quick" in sys.argv):
        print(row)
