"""Ingest benchmark: IMU bags into demonstrations, against plain ``rosbags`` on the same bags.

Bags of 8 ``sensor_msgs/Imu`` topics at 100 Hz (the paper's set-up) are written in a temporary
folder with rosbags' writers (ROS 1 ``.bag`` and ROS 2 sqlite3). Rows (see benchmarks/README.md):

* messages per second of ``read_imu_streams`` (gesturecli's bag reader: time and quaternion
  arrays) and of the whole ``ingest`` (reader, alignment, calibration, joint angles,
  resampling), against a plain rosbags loop that reads and deserialises every message;
* the same for the whole ``ingest`` of a ROS 1 bag of ``sensor_msgs/JointState`` (a 7-joint
  arm at 500 Hz: the kinesthetic path, read by :mod:`gesturecli.ingest.jointraw`);
* peak memory (max RSS of a fresh process) of ``ingest`` on a bag and on one 10 times
  longer, against a reader that keeps the deserialised messages in a list. With ``steps=100``
  the Imu streams are bounded (decimated past 20000 samples), so the ROS 2 figure should
  stay flat; the ROS 1 one still grows by rosbags' own index of the bag (~150 bytes/message);
* the markdown section: each reader's Python-traced peak on a recording and on one 10 times
  longer (:mod:`reader_memory`), per time step, beside the bytes per time step of what it
  returns (its output arrays).
"""

from __future__ import annotations

import json
import os
import statistics
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

SEGMENTS = ("torso", "head", "left_upper_arm", "left_forearm", "left_hand", "right_upper_arm",
            "right_forearm", "right_hand")
RATE = 100.0
T0_NS = 1_700_000_000 * 10**9


def sensor_quaternions(seconds: float, seed: int = 0) -> dict[str, np.ndarray]:
    """Sensor orientations (xyzw) of a repeated synthetic gesture, per segment, at 100 Hz."""
    from scipy.spatial.transform import Rotation

    from gesturecli.ingest import joint_angles as kin
    from gesturecli.ingest.skeleton import load_skeleton

    skel = load_skeleton("default")
    n = int(seconds * RATE)
    s = np.arange(n) / RATE
    rng = np.random.default_rng(seed)
    amp = rng.uniform(-0.8, 0.8, 16)
    theta = amp * np.sin(2 * np.pi * s[:, None] / 4.0) ** 2  # a 4 s gesture, repeated
    segs = kin.segment_orientations_from_joint_angles(theta, skel)
    offsets = {k: Rotation.random(random_state=int(rng.integers(1 << 30))) for k in SEGMENTS}
    sensors = kin.sensor_orientations_from_segments(segs, offsets)
    return {k: sensors[k].as_quat() for k in SEGMENTS}


def write_bag(path: Path, seconds: float, ros2: bool) -> int:
    """Write an 8-topic Imu bag; returns the number of messages.

    One message per topic is serialised by rosbags; the others patch its stamp and
    orientation bytes (the same layout), which keeps writing long bags fast.
    """
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE if ros2 else Stores.ROS1_NOETIC)
    T = ts.types
    quats = sensor_quaternions(seconds)
    if ros2:
        from rosbags.rosbag2 import StoragePlugin, Writer

        writer = Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3)
    else:
        from rosbags.rosbag1 import Writer

        writer = Writer(path)
    writer.open()
    templates, conns = {}, {}
    for seg in SEGMENTS:
        topic = f"/imu/{seg}"
        header = {"stamp": T["builtin_interfaces/msg/Time"](sec=0, nanosec=0), "frame_id": seg}
        if not ros2:
            header["seq"] = 0
        vec = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=9.81)
        msg = T["sensor_msgs/msg/Imu"](
            header=T["std_msgs/msg/Header"](**header),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
            orientation_covariance=np.full(9, 1e-3), angular_velocity=vec,
            angular_velocity_covariance=np.zeros(9), linear_acceleration=vec,
            linear_acceleration_covariance=np.zeros(9))
        raw = ts.serialize_cdr(msg, "sensor_msgs/msg/Imu") if ros2 else ts.serialize_ros1(msg, "sensor_msgs/msg/Imu")
        n = len(seg) + (1 if ros2 else 0)
        stamp_at = 4 if ros2 else 4
        quat_at = 4 + ((12 + n + 7) & ~7) if ros2 else 16 + len(seg)
        templates[seg] = (bytearray(raw), stamp_at, quat_at)
        conns[seg] = writer.add_connection(topic, "sensor_msgs/msg/Imu", typestore=ts)
    n_frames = len(next(iter(quats.values())))
    for k in range(n_frames):
        ns = T0_NS + int(round(k * 1e9 / RATE))
        for seg in SEGMENTS:
            buf, stamp_at, quat_at = templates[seg]
            struct.pack_into("<iI" if ros2 else "<II", buf, stamp_at, ns // 10**9, ns % 10**9)
            struct.pack_into("<4d", buf, quat_at, *quats[seg][k])
            writer.write(conns[seg], ns, bytes(buf))
    writer.close()
    return n_frames * len(SEGMENTS)


JOINTS = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3", "gripper")
JOINT_RATE = 500.0


def write_joint_bag(path: Path, seconds: float) -> int:
    """Write a ROS 1 bag of ``sensor_msgs/JointState`` on /joint_states (7 joints at 500 Hz, position,
    velocity and effort, as a robot arm's driver publishes); returns the number of messages.

    One message is serialised by rosbags; the others patch its seq, stamp and values.
    """
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    T = ts.types
    n = int(seconds * JOINT_RATE)
    k = len(JOINTS)
    header = T["std_msgs/msg/Header"](seq=0, stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
                                      frame_id="")
    msg = T["sensor_msgs/msg/JointState"](header=header, name=list(JOINTS), position=np.zeros(k),
                                         velocity=np.zeros(k), effort=np.zeros(k))
    template = bytearray(ts.serialize_ros1(msg, "sensor_msgs/msg/JointState"))
    values_at = len(template) - 3 * (4 + 8 * k)  # position, velocity, effort: count then float64s
    t = np.arange(n) / JOINT_RATE
    pos = 0.8 * np.sin(2 * np.pi * t[:, None] / 4.0 + np.arange(k))
    vel = np.gradient(pos, axis=0) * JOINT_RATE
    writer = Writer(path)
    writer.open()
    conn = writer.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=ts)
    for i in range(n):
        ns = T0_NS + int(round(i * 1e9 / JOINT_RATE))
        struct.pack_into("<III", template, 0, i, ns // 10**9, ns % 10**9)
        for j, block in enumerate((pos[i], vel[i], 0.1 * pos[i])):
            struct.pack_into(f"<{k}d", template, values_at + j * (4 + 8 * k) + 4, *block)
        writer.write(conn, ns, bytes(template))
    writer.close()
    return n


def ours_ingest_joints(path: Path) -> int:
    """Ingest a JointState bag to 100 steps; returns the samples of the clock the angles were put on.

    That is the bag's message count when every sample fits the reader's bound, fewer when the
    joints were decimated while read (more than max(20000, 100 x steps) samples a joint).
    """
    from gesturecli.ingest.pipeline import ingest

    demo = ingest([path], steps=100).demonstration
    assert demo.n_samples == 100 and demo.metadata["reader"] == "rosbag"
    return int(demo.metadata["native_samples"])


def plain_rosbags(path: Path, msgtype: str = "sensor_msgs/msg/Imu") -> int:
    """Read and deserialise every message of ``msgtype`` with rosbags' AnyReader (the alternative)."""
    from rosbags.highlevel import AnyReader

    n = 0
    with AnyReader([path]) as reader:
        conns = [c for c in reader.connections if c.msgtype == msgtype]
        for conn, _, raw in reader.messages(connections=conns):
            reader.deserialize(raw, conn.msgtype)
            n += 1
    return n


def ours_reader(path: Path) -> int:
    from gesturecli.ingest.rosbag import read_imu_streams

    return sum(len(s) for s in read_imu_streams(path))


def ours_ingest(path: Path) -> int:
    import warnings

    from gesturecli.ingest.pipeline import ingest

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        demo = ingest([path], steps=100).demonstration
    assert demo.n_samples == 100
    return int(demo.metadata["native_samples"]) * len(SEGMENTS)


def best_time(fn, path: Path, repeat: int) -> tuple[float, int]:
    times, count = [], 0
    for _ in range(repeat):
        t0 = time.perf_counter()
        count = fn(path)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), count


def interleaved_times(fns, path: Path, repeat: int) -> list[tuple[float, int]]:
    """Median time and count of each of ``fns`` on ``path``, the runs taken in turn.

    Running ours and the alternative one after the other in each round keeps their ratio
    robust to the load of a shared machine changing during the benchmark.
    """
    times: list[list[float]] = [[] for _ in fns]
    counts = [0] * len(fns)
    for _ in range(repeat):
        for k, fn in enumerate(fns):
            t0 = time.perf_counter()
            counts[k] = fn(path)
            times[k].append(time.perf_counter() - t0)
    return [(statistics.median(t), c) for t, c in zip(times, counts)]


_MEMORY_SCRIPT = r"""
import resource, sys, warnings, json
from pathlib import Path
path, mode = Path(sys.argv[1]), sys.argv[2]
warnings.simplefilter("ignore")
if mode in ("ours", "traced"):
    from gesturecli.ingest.pipeline import ingest
    if mode == "traced":
        import tracemalloc
        tracemalloc.start()
    ingest([path], steps=100)
    if mode == "traced":
        print(json.dumps(tracemalloc.get_traced_memory()[1] / 2**20))
        sys.exit(0)
elif mode == "baseline":
    from gesturecli.ingest.pipeline import ingest  # the same imports, no bag
    import numpy, scipy.spatial.transform, rosbags.highlevel
else:  # a reader that keeps every deserialised message, then builds arrays
    import numpy as np
    from rosbags.highlevel import AnyReader
    with AnyReader([path]) as r:
        msgs = [r.deserialize(raw, c.msgtype) for c, _, raw in r.messages()]
    q = np.array([[m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w] for m in msgs])
try:  # the high-water mark of this process image (ru_maxrss would include the forking parent)
    with open("/proc/self/status") as fh:
        hwm = next(int(line.split()[1]) for line in fh if line.startswith("VmHWM:"))
except (OSError, StopIteration):
    hwm = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps(hwm / 1024.0))
"""


def peak_rss_mib(path: Path, mode: str) -> float:
    """Max resident memory (MiB) of a fresh Python process ingesting ``path``.

    Mode ``traced`` returns instead the peak of Python-traced allocations (tracemalloc)
    during the ingest, which leaves out the interpreter and imported libraries.
    """
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parent.parent)
    env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
    out = subprocess.run([sys.executable, "-c", _MEMORY_SCRIPT, str(path), mode], capture_output=True,
                         text=True, env=env, check=True, timeout=3600)
    return float(json.loads(out.stdout.strip().splitlines()[-1]))


#: Reader memory figures of the last run, for :func:`markdown`.
_READER_MEMORY: list[tuple] = []
READER_FORMATS = ("xsens", "csv", "joint-csv", "mvnx", "apdm", "xsensdot", "bvh", "jointstate", "jointstate-ros1",
                  "ingest-xsens-100", "ingest-xsens-0", "ingest-jointstate-100")


def reader_memory(folder: Path, rows: int) -> list[tuple]:
    """(format, peak 1x, peak 10x, output 10x, time steps 1x, 10x) of each reader and ingest."""
    import reader_memory as rm

    out = []
    for fmt in READER_FORMATS:
        peaks, sizes = [], []
        for n in (rows, 10 * rows):
            path = rm.write_recording(folder / f"{fmt}-{n}", fmt, n)
            if fmt.startswith("ingest"):
                import ingest_helpers as H

                H.mapping_toml(path.parent / "lab.toml")
            peak, size = rm.measure(fmt, path)
            peaks.append(peak)
            sizes.append(size)
        out.append((fmt, peaks[0], peaks[1], sizes[1], rows, 10 * rows))
    return out


def markdown() -> str:
    """The reader memory table of the last run."""
    if not _READER_MEMORY:
        return ""
    names = {"xsens": "MT Manager export (1 sensor)", "csv": "orientation CSV (8 segments)",
             "joint-csv": "joint CSV (16 joints)", "mvnx": "MVNX (9 segments)",
             "apdm": "APDM Format=7 export (8 sensors)", "xsensdot": "Xsens DOT log (1 sensor)",
             "bvh": "BVH (8 rotating joints)", "jointstate": "JointState bag (7 joints, ROS 2)",
             "jointstate-ros1": "JointState bag (7 joints, ROS 1; rosbags' own index grows)",
             "ingest-xsens-100": "ingest, 8 MT Manager exports, --steps 100 (2000 samples kept a stream)",
             "ingest-xsens-0": "ingest, 8 MT Manager exports, --steps 0",
             "ingest-jointstate-100": "ingest, JointState bag (7 joints, ROS 2), --steps 100 (2000 samples kept)"}
    lines = ["## Reader memory against the recording's length", "",
             "Python-traced peak (tracemalloc, fresh process, after a warm-up read) of each reader on a "
             "synthetic recording and on one 10 times longer. *Growth* is the extra peak per extra time "
             "step; *output* is the bytes per time step of the arrays returned (time, values, places; "
             "for ingest the demonstration). A ratio near 1 means the reader holds little beyond what it "
             "returns. `ingest --steps 0` of these recordings (streams below the 1 MiB of quaternions from "
             "which ingest keeps them in a temporary file) holds the 8 streams' quaternions (256 bytes a "
             "step) with its output (136) until the joint angles are made; longer streams are spilled, and "
             "the peak RSS of ingesting 8 MT Manager files of 360000 steps (1 h at 100 Hz) is 1.67x the "
             "output above the RSS before it; a bag's topics are spilled as they are decoded, and on "
             "2026-12-24 a ROS 2 bag of 8 Imu topics took 1.73x its output at 1800 s (3.36x before), 3.23x "
             "at 600 s (4.33x: fixed costs), a ROS 1 bag of 600 s 13.86x (14.99x: rosbags' index of the "
             "bag) (docs/ingest.md, Memory).", "",
             "| reader | time steps | peak 1x | peak 10x | growth (bytes/step) | output (bytes/step) "
             "| growth / output |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    for fmt, p1, p10, size, n1, n10 in _READER_MEMORY:
        growth = (p10 - p1) / (n10 - n1)
        per = size / n10
        ratio = f"{growth / per:.2f}" if per >= 1 else "n/a (output fixed)"
        lines.append(f"| {names.get(fmt, fmt)} | {n1} / {n10} | {p1 / 2**20:.2f} MiB | {p10 / 2**20:.2f} MiB | "
                     f"{growth:.0f} | {per:.1f} | {ratio} |")
    return "\n".join(lines) + "\n"


def run(quick: bool = False) -> list[dict]:
    seconds = 60.0 if quick else 300.0
    repeat = 3 if quick else 5
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        for ros2 in (False, True):
            kind = "ROS 2 sqlite3" if ros2 else "ROS 1"
            path = folder / ("bag2" if ros2 else "bag1.bag")
            n = write_bag(path, seconds, ros2)
            ours_ingest(path)  # warm-up: imports, typestores
            (t_plain, n_plain), (t_read, n_read), (t_ingest, _) = interleaved_times(
                (plain_rosbags, ours_reader, ours_ingest), path, repeat)
            assert n_plain == n_read == n
            what = f"{kind} bag, 8 Imu topics x 100 Hz x {seconds:g} s ({n} messages)"
            alt = "rosbags AnyReader: read + deserialize every message"
            rows.append({"benchmark": f"read Imu messages: {what}", "ours": n / t_read, "alternative": alt,
                         "theirs": n / t_plain, "unit": "msg/s", "higher_is_better": True,
                         "note": "gesturecli read_imu_streams -> time and quaternion arrays"})
            rows.append({"benchmark": f"ingest to a 100-step demonstration: {what}", "ours": n / t_ingest,
                         "alternative": alt, "theirs": n / t_plain, "unit": "msg/s",
                         "higher_is_better": True,
                         "note": "read, align, calibrate, 16 joint angles, resample"})
        joint_s = 20.0 if quick else 120.0
        path = folder / "joints.bag"
        n = write_joint_bag(path, joint_s)
        ours_ingest_joints(path)  # warm-up
        (t_plain, n_plain), (t_ingest, n_clock) = interleaved_times(
            (lambda p: plain_rosbags(p, "sensor_msgs/msg/JointState"), ours_ingest_joints), path, repeat)
        assert n_plain == n and 0 < n_clock <= n
        rows.append({"benchmark": f"ingest to a 100-step demonstration: ROS 1 bag, JointState of {len(JOINTS)} "
                                  f"joints x {JOINT_RATE:g} Hz x {joint_s:g} s ({n} messages)",
                     "ours": n / t_ingest, "alternative": "rosbags AnyReader: read + deserialize every message",
                     "theirs": n / t_plain, "unit": "msg/s", "higher_is_better": True,
                     "note": f"read (ingest/jointraw.py), bounded while read, align on a clock of "
                             f"{n_clock} samples, resample"})
        # memory: a bag and one 10 times longer, fresh process each
        short_s = 30.0 if quick else 60.0
        for ros2 in (False, True):
            kind = "ROS 2 sqlite3" if ros2 else "ROS 1"
            short, long = folder / f"short{int(ros2)}.bag", folder / f"long{int(ros2)}.bag"
            if ros2:
                short, long = short.with_suffix(""), long.with_suffix("")
            n_short = write_bag(short, short_s, ros2=ros2)
            n_long = write_bag(long, 10 * short_s, ros2=ros2)
            base = peak_rss_mib(short, "baseline")
            ours_s, ours_l = peak_rss_mib(short, "ours"), peak_rss_mib(long, "ours")
            naive_s, naive_l = peak_rss_mib(short, "naive"), peak_rss_mib(long, "naive")
            traced_s, traced_l = peak_rss_mib(short, "traced"), peak_rss_mib(long, "traced")
            per_msg = (traced_l - traced_s) * 2**20 / (n_long - n_short)
            rows.append({
                "benchmark": f"peak RSS of ingest, {kind} bag of {10 * short_s:g} s ({n_long} messages)",
                "ours": ours_l, "alternative": "reader keeping the deserialised messages (same bag)",
                "theirs": naive_l, "unit": "MiB", "higher_is_better": False,
                "note": (f"{short_s:g} s bag ({n_short} msgs): ours {ours_s:.0f} MiB, keeping messages "
                         f"{naive_s:.0f} MiB; imports alone {base:.0f} MiB; Python-traced peak "
                         f"{traced_s:.1f} -> {traced_l:.1f} MiB, {per_msg:.0f} bytes/message"
                         + (", streams kept in bounded decimating accumulators (--steps 100)" if ros2 else
                            ", about 150 of them rosbags' own in-memory index of the ROS 1 bag, which "
                            "gesturecli cannot bound")),
            })
        _READER_MEMORY[:] = reader_memory(folder / "readers", 1000 if quick else 3000)
    return rows


if __name__ == "__main__":
    for row in run(quick="--quick" in sys.argv):
        print(row)
