"""Issue 24 (real recordings, second round): the readers' smaller defects found on real files.

Movella DOT app exports padded with commas, MAC addresses without dashes, unsynchronised DOT
sensors aligned on their headers' StartTime, nav_msgs/Odometry orientations, OptiTrack Motive
rigid-body exports, and what inspect says of an MVNX file's calibration.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gesturecli.ingest import xsensdot
from gesturecli.ingest.pipeline import detect_format, read_inputs

from conftest import run_cli

#: Columns of a DOT app export in quaternion mode (the padding of its header fields).
DOT_COLUMNS = ["PacketCounter", "SampleTimeFine", "Quat_W", "Quat_X", "Quat_Y", "Quat_Z",
               "FreeAcc_X", "FreeAcc_Y", "FreeAcc_Z", "Status"]


def padded_dot_export(path, rot: Rotation, *, tag="RF-2", sync="Synced", start="2025-07-11_20:06:00_086 WEST",
                      stf0=1_000_000, rate=60, newline_at_end=False, status=True):
    """A DOT app export as the app writes it: every header field padded with commas to the
    table's width, values with 6 decimals, no line end after the last row."""
    columns = DOT_COLUMNS if status else DOT_COLUMNS[:-1]
    pad = "," * (len(columns) - 2)
    fields = [("DeviceTag", tag), ("FirmwareVersion", "2.0.2"), ("AppVersion", "2022.0.0"),
              ("SyncStatus", sync), ("OutputRate", f"{rate}Hz"), ("FilterProfile", "General"),
              ("Measurement Mode", "Sensor fusion Mode - Extended(Quaternion)")]
    if start is not None:
        fields.append(("StartTime", start))
    lines = ["sep=,"] + [f"{k}:,{v}{pad}" for k, v in fields]
    lines += ["\u00a9 Xsens Technologies B. V. 2005-2022" + pad, "," * (len(columns) - 1), ",".join(columns)]
    q = rot.as_quat()[:, [3, 0, 1, 2]]
    for k, row in enumerate(q):
        stf = stf0 + round(k * 1e6 / rate)
        acc = ",0.012000,-0.004000,0.031000" + (",0" if status else "")
        lines.append(f"{k + 1},{stf}," + ",".join(f"{v:.6f}" for v in row) + acc)
    path.write_text("\n".join(lines) + ("\n" if newline_at_end else ""), encoding="utf-8")
    return path


def _no_warnings(fn, *args, **kw):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = fn(*args, **kw)
    return out, [str(w.message) for w in caught]


# ----------------------------------------------------------------------------- Movella DOT


def test_padded_dot_export_reads_its_fields_and_no_false_truncation(tmp_path):
    rot = Rotation.from_euler("zyx", np.c_[np.linspace(0, 1.5, 120), np.linspace(0, -0.4, 120), np.zeros(120)])
    path = padded_dot_export(tmp_path / "take.csv", rot)
    assert detect_format(path) == "xsensdot"
    s, caught = _no_warnings(xsensdot.read_xsensdot, path)
    assert caught == []  # whole, ended without a line end as the app writes it: no "truncated?" warning
    assert s.name == "RF-2" and s.info["fields"]["DeviceTag"] == "RF-2"
    assert s.info["fields"]["StartTime"] == "2025-07-11_20:06:00_086 WEST" and s.info["rate_hz"] == 60.0
    assert (Rotation.from_quat(s.quat) * rot.inv()).magnitude().max() < 2e-6  # 6 decimals
    np.testing.assert_allclose(np.diff(s.time), 1 / 60, atol=1e-6)


def test_padded_dot_export_cut_inside_its_last_number_still_warns(tmp_path):
    rot = Rotation.from_euler("z", np.linspace(0, 1, 50)[:, None])
    path = padded_dot_export(tmp_path / "take.csv", rot, status=False)
    data = path.read_bytes()
    path.write_bytes(data[:-3])  # ...,-0.004000,0.031000 -> ...,-0.004000,0.031
    with pytest.warns(UserWarning, match=r"line 62: the file ends without a line end and its last row has fewer"):
        s = xsensdot.read_xsensdot(path)
    assert len(s) == 50


def test_dot_map_by_padded_tag_through_the_cli(tmp_path):
    """`--map RF-2=seg` works on a padded export (the stream was named 'RF-2,,,,,,,,' before)."""
    skel = tmp_path / "one.toml"
    skel.write_text('name = "one"\n[calibration]\nheading = "world"\n[segments.torso]\n[[joints]]\n'
                    'name = "waist"\nproximal = "world"\ndistal = "torso"\n'
                    'dofs = [{ angle = "z", robot_joint = "yaw" }]\n')
    n = 180
    yaw = np.where(np.arange(n) < 20, 0.0, 0.6 * np.sin((np.arange(n) - 20) / 25.0))
    path = padded_dot_export(tmp_path / "take.csv", Rotation.from_euler("z", yaw[:, None]))
    out = tmp_path / "d.h5"
    proc = run_cli("ingest", path, "-o", out, "--skeleton", skel, "--map", "RF-2=torso", "--steps", "0")
    assert proc.returncode == 0, proc.stderr
    assert "truncated" not in proc.stderr and "warning" not in proc.stderr, proc.stderr
    from gesturecli import storage

    demo = storage.read_demonstration(out)
    np.testing.assert_allclose(demo.angles[:, 0], yaw, atol=2e-5)


@pytest.mark.parametrize("stem, name", [
    ("D422CD008CB7_20220623_124052", "D4-22-CD-00-8C-B7"),
    ("Xsens DOT_d422cd008cb7", "D4-22-CD-00-8C-B7"),
    ("logfile_D4-22-CD-00-8C-B7", "D4-22-CD-00-8C-B7"),
    ("logfile_D4:22:CD:00:8C:B8", "D4-22-CD-00-8C-B8"),
    ("take_202506231240", "RF-2"),  # twelve digits: a date and time, not an address
    ("D422CD008CB7X", "RF-2"),  # thirteen characters: not an address
])
def test_dot_mac_address_in_the_file_name(tmp_path, stem, name):
    path = padded_dot_export(tmp_path / f"{stem}.csv", Rotation.identity(5))
    assert xsensdot.read_xsensdot(path).name == name


def test_unsynced_dot_sensors_are_aligned_on_start_time(tmp_path):
    """Two sensors not synchronised: their SampleTimeFine clocks count from unrelated origins; the
    headers' StartTime (2.250 s apart) puts them on one clock."""
    n = 300
    rot = Rotation.from_euler("z", np.linspace(0, 1, n)[:, None])
    a = padded_dot_export(tmp_path / "a.csv", rot, tag="A", sync="Unsynced", stf0=4_000_000_000,
                          start="2025-07-11_20:06:00_086 WEST", newline_at_end=True)
    b = padded_dot_export(tmp_path / "b.csv", rot, tag="B", sync="Unsynced", stf0=17_000,
                          start="2025-07-11_20:06:02_336 WEST")
    with pytest.warns(UserWarning, match=r"A, B: SyncStatus is not 'Synced'; the sensors' clocks are aligned on "
                                         r"their headers' StartTime \(A \+0.000 s, B \+2.250 s\)"):
        streams = {s.name: s for s in read_inputs([(a, "xsensdot"), (b, "xsensdot")])}
    assert streams["A"].time[0] == pytest.approx(0.0, abs=1e-9)
    assert streams["B"].time[0] == pytest.approx(2.25, abs=1e-9)
    np.testing.assert_allclose(np.diff(streams["B"].time), 1 / 60, atol=1e-6)  # the sensor's own steps kept
    assert streams["B"].info["time_source"].endswith("started at the header's StartTime")
    # without a StartTime in one header: the clocks are left alone and the warning says why
    c = padded_dot_export(tmp_path / "c.csv", rot, tag="C", sync="Unsynced", start=None)
    with pytest.warns(UserWarning, match="no StartTime in the header of C to align them on"):
        streams = {s.name: s for s in read_inputs([(a, "xsensdot"), (c, "xsensdot")])}
    assert streams["C"].time[0] == pytest.approx(1.0)


def test_start_time_parsing():
    assert xsensdot.start_time({"StartTime": "2025-07-11_20:06:00_086 WEST"}) == (
        pytest.approx(1752264360.086), "WEST")
    assert xsensdot.start_time({"StartTime": "2025-13-11_20:06:00_086"}) is None  # month 13
    assert xsensdot.start_time({"StartTime": "yesterday"}) is None and xsensdot.start_time({}) is None


def test_real_dot_sdk_log_still_warns_of_its_cut_last_rows(realdata):
    """The real PC SDK log ends with short rows: one warning for them, none for the line end."""
    path = realdata / "xsensdot" / "kashyap_logfile_D4-22-CD-00-8C-B7.csv"
    s, caught = _no_warnings(xsensdot.read_xsensdot, path)
    assert any("incomplete last row(s) dropped" in w for w in caught), caught
    assert not any("without a line end" in w for w in caught), caught
    assert s.name == "D4-22-CD-00-8C-B7" and len(s) == 601
