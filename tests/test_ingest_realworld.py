"""What real recordings do that the sample data does not (issue 11, parts 3 and 4), through the CLI.

Several JointState bags together; ``--calibration-frames 0``; header stamps that are all zero
(``--clock``, ``--rate``); orientations that never change (``--allow-constant``); a stated rate
that the timestamps contradict; gaps reported on the command line; plain joint names in errors.
"""

from __future__ import annotations

import ingest_helpers as H
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gesturecli import storage
from gesturecli.errors import EXIT_DATA

from conftest import assert_clean_error, run_cli


def _joint_bag_zero_stamps(path, n: int = 150, span_ns: int = 7_000_000, ros2: bool = False):
    """A JointState bag written offline: header stamps zero, record times 7 ms apart in all."""
    bag = H.BagWriter(path, ros2=ros2)
    JointState = bag.ts.types["sensor_msgs/msg/JointState"]
    Header = bag.ts.types["std_msgs/msg/Header"]
    Time = bag.ts.types["builtin_interfaces/msg/Time"]
    kw = {"seq": 0} if "seq" in Header.__dataclass_fields__ else {}
    t0 = 1_700_000_000_000_000_000
    for k in range(n):
        msg = JointState(header=Header(stamp=Time(sec=0, nanosec=0), frame_id="", **kw),
                         name=["r_elbow_flexion", "r_hand"],
                         position=np.array([np.sin(k / 20.0), 0.1]), velocity=np.zeros(0), effort=np.zeros(0))
        bag.write("/joint_states", "sensor_msgs/msg/JointState", msg, t0 + k * span_ns // (n - 1))
    bag.close()
    return path


def test_several_joint_state_bags_and_a_folder_of_them(tmp_path):
    """Two bags with different start times (the origin shift used to crash) and a folder of them."""
    t = np.arange(0, 1.0, 0.01)
    folder = tmp_path / "bags"
    folder.mkdir()
    H.write_joint_bag(folder / "a.bag", t, {"r_elbow_flexion": t}, ros2=False, t0=1_700_000_000.0)
    H.write_joint_bag(folder / "b.bag", t, {"r_elbow_flexion": 1 + t}, ros2=False, t0=1_700_000_001.0)
    for inputs in ([folder / "a.bag", folder / "b.bag"], [folder]):
        out = tmp_path / "k.csv"
        proc = run_cli("ingest", *inputs, "-o", out, "--steps", "0")
        assert proc.returncode == 0, proc.stderr
        demo = storage.read_demonstration(out)
        col = demo.joint_names.index("r_elbow_flexion")
        assert demo.duration == pytest.approx(1.99, abs=1e-6)  # joined on one clock
        np.testing.assert_allclose(demo.angles[:, col], demo.time, atol=1e-6)
    # two bags of different joints, overlapping in time
    H.write_joint_bag(tmp_path / "c.bag", t, {"r_hand": 0 * t}, ros2=False, t0=1_700_000_000.5)
    proc = run_cli("ingest", folder / "a.bag", tmp_path / "c.bag", "-o", tmp_path / "k2.csv", "--steps", "0")
    assert proc.returncode == 0, proc.stderr
    assert storage.read_demonstration(tmp_path / "k2.csv").duration == pytest.approx(0.49, abs=1e-6)


def test_calibration_frames_zero_means_no_rezeroing(tmp_path):
    theta = H.gesture_angles(200, seed=2)
    bag = H.write_segment_bag(tmp_path / "bag", theta)
    out = tmp_path / "o.h5"
    proc = run_cli("ingest", bag, "-o", out, "--calibration-frames", "0", "--heading", "world")
    assert proc.returncode == 0, proc.stderr
    assert "no re-zeroing" in storage.read_demonstration(out).metadata["calibration"]


def test_zero_header_stamps_warn_and_rate_gives_the_clock(tmp_path):
    bag = _joint_bag_zero_stamps(tmp_path / "offline.bag")
    proc = run_cli("ingest", bag, "-o", tmp_path / "a.csv", "--steps", "0")
    assert proc.returncode == 0, proc.stderr
    assert "header.stamp is zero in every message" in proc.stderr
    assert "not a plausible clock" in proc.stderr and "--rate" in proc.stderr
    proc = run_cli("ingest", bag, "-o", tmp_path / "b.csv", "--steps", "0", "--rate", "15")
    assert proc.returncode == 0, proc.stderr
    assert "plausible" not in proc.stderr
    demo = storage.read_demonstration(tmp_path / "b.csv")
    assert demo.duration == pytest.approx(149 / 15) and demo.n_samples == 150
    assert demo.metadata["time_source"] == "message number at 15 Hz (--rate)"
    # header stamps only: every message at time 0, a clean data error
    proc = run_cli("ingest", bag, "-o", tmp_path / "c.csv", "--clock", "header")
    assert_clean_error(proc, EXIT_DATA)
    proc = run_cli("ingest", bag, "-o", tmp_path / "d.csv", "--clock", "record", "--steps", "0")
    assert proc.returncode == 0 and "not a plausible clock" in proc.stderr


def test_constant_orientation_is_refused_unless_allowed(tmp_path):
    t = np.arange(300) / 100.0
    ident = np.tile([0.0, 0.0, 0.0, 1.0], (300, 1))
    theta = H.gesture_angles(300, seed=5)
    sensors = H.sensor_recording(theta, seed=5)
    streams = {f"/imu/{seg}": (t, r.as_quat()) for seg, r in sensors.items()}
    streams["/imu/torso"] = (t, ident)
    bag = H.write_imu_bag(tmp_path / "raw.bag", streams, ros2=False)
    proc = run_cli("ingest", bag, "-o", tmp_path / "x.h5")
    assert_clean_error(proc, EXIT_DATA)
    assert "orientation is constant over the whole recording; is this the raw topic?" in proc.stderr
    assert "/imu/torso" in proc.stderr
    proc = run_cli("ingest", bag, "-o", tmp_path / "y.h5", "--allow-constant")
    assert proc.returncode == 0, proc.stderr
    assert "warning:" in proc.stderr and "constant" in proc.stderr


def test_stated_rate_that_the_timestamps_contradict(tmp_path):
    rot = Rotation.from_euler("z", np.linspace(0, 1, 200)[:, None])
    path = H.write_mtmanager(tmp_path / "s_00B421AF.txt", rot, np.arange(200), rate=60.0)
    lines = path.read_text().splitlines()
    out = []
    k = 0
    for ln in lines:
        if ln.startswith("//") or ln.startswith("PacketCounter"):
            out.append(ln)
            continue
        cells = ln.split("\t")
        cells[1] = str(1000 + 100 * k)  # SampleTimeFine (100 us) at 100 Hz
        k += 1
        out.append("\t".join(cells))
    path.write_text("\n".join(out) + "\n")
    with pytest.warns(UserWarning, match="states 60 Hz but SampleTimeFine gives 100 Hz"):
        from gesturecli.ingest import xsens

        stream = xsens.read_mtmanager(path)
    assert stream.time[1] - stream.time[0] == pytest.approx(0.01)


def test_gaps_are_printed_in_the_summary(tmp_path):
    t = np.r_[np.arange(0, 0.5, 0.01), np.arange(0.6, 1.0, 0.01)]
    H.write_joint_bag(tmp_path / "g.bag", t, {"r_elbow_flexion": t}, ros2=False)
    proc = run_cli("ingest", tmp_path / "g.bag", "-o", tmp_path / "g.csv")
    assert proc.returncode == 0, proc.stderr
    assert "bridged 1 gap(s)" in proc.stderr
    assert "gaps bridged: 1 (longest 0.11 s)" in proc.stderr


def test_summary_prints_the_heading(tmp_path):
    theta = H.gesture_angles(200, seed=3)
    sensors = H.sensor_recording(theta, seed=3, heading=np.radians(75))
    path = H.write_orientation_csv(tmp_path / "r.csv", np.arange(200) / 100.0, sensors)
    proc = run_cli("ingest", path, "-o", tmp_path / "r.h5")
    assert proc.returncode == 0, proc.stderr
    assert "heading: hinge 75.0 deg (flexion axis of left_elbow" in proc.stderr
    meta = storage.read_demonstration(tmp_path / "r.h5").metadata
    assert meta["heading_method"] == "hinge" and meta["heading_deg"] == pytest.approx(75.0, abs=1e-6)


def test_joint_names_in_errors_are_plain_text(tmp_path):
    t = np.arange(0, 1.0, 0.01)
    H.write_joint_bag(tmp_path / "k.bag", t, {"r_elbow_flexion": t, "r_hand": 0 * t}, ros2=False)
    demo = tmp_path / "k.h5"
    assert run_cli("ingest", tmp_path / "k.bag", "-o", demo).returncode == 0
    proc = run_cli("fit", demo, "-o", tmp_path / "m.h5", "--joints", "head_pan,r_hand")
    assert proc.returncode != 0
    assert "np.str_" not in proc.stderr and "did not record head_pan" in proc.stderr
    assert str(demo) in proc.stderr and "k.bag" not in proc.stderr  # the file given, not its origin
