"""``ingest --start/--end``: one span of a take, cut before resampling (issue 27, part 1)."""

from __future__ import annotations

import numpy as np
import pytest

from gesturecli import storage
from gesturecli.demonstration import span_frames
from gesturecli.errors import UsageError

from conftest import assert_clean_error, run_cli


def write_joint_csv(path, n=1001, rate=100.0):
    """A joint log of ``n`` samples at ``rate`` Hz whose elbow angle in degrees is its time in seconds x 10."""
    t = np.arange(n) / rate
    rows = "\n".join(f"{1000 * ti:.3f},{10 * ti:.6f}" for ti in t)
    path.write_text("# units: deg\ntime_ms,l_elbow_flexion\n" + rows + "\n")
    return path


def test_span_frames_from_start_and_from_end():
    t = 5.0 + np.arange(101) * 0.1  # 10 s on a clock starting at 5 s
    assert span_frames(t, 2.0, 4.0) == (20, 41)  # both ends kept
    assert span_frames(t, -3.0, None) == (70, 101)
    assert span_frames(t, None, -9.0) == (0, 11)
    assert span_frames(t, 2.05, 2.3) == (21, 24)  # samples at or inside the span: 2.1, 2.2, 2.3
    assert span_frames(t, None, None) == (0, 101)


@pytest.mark.parametrize("start, end, words", [
    (4.0, 2.0, "ends before it starts"), (-2.0, -3.0, "ends before it starts"), (6.0, -5.0, "ends before"),
    (11.0, None, "not within"), (None, 12.0, "not within"), (-20.0, None, "not within"),
    (2.01, 2.05, "holds 0 sample"),
])
def test_span_frames_refuses_empty_inverted_and_outside_spans(start, end, words):
    t = np.arange(101) * 0.1
    with pytest.raises(UsageError, match=words) as info:
        span_frames(t, start, end)
    assert "lasts 10 s" in str(info.value)


def test_ingest_crop_before_resampling_recorded_in_metadata(tmp_path):
    src = write_joint_csv(tmp_path / "take.csv")  # 10 s, elbow = 10 deg per second
    out = tmp_path / "part.h5"
    proc = run_cli("ingest", src, "-o", out, "--start", "2", "--end", "-3", "--steps", "51")
    assert proc.returncode == 0, proc.stderr
    assert "kept 2..7 of 10 s" in proc.stderr
    demo = storage.read_demonstration(out)
    assert demo.metadata["cropped_s"] == "2..7 of 10"
    assert demo.n_samples == 51 and demo.duration == pytest.approx(5.0)
    # resampled after the crop: 51 points from 2 s to 7 s, so the angle (a ramp) is 20 .. 70 deg
    elbow = demo.angles[:, demo.joint_names.index("l_elbow_flexion")]
    np.testing.assert_allclose(np.degrees(elbow), np.linspace(20.0, 70.0, 51), atol=1e-9)
    assert demo.metadata["start_time_s"] == pytest.approx(2.0)
    whole = tmp_path / "whole.h5"
    assert run_cli("ingest", src, "-o", whole, "--steps", "0").returncode == 0
    assert storage.read_demonstration(whole).metadata["cropped_s"] == "none"


@pytest.mark.parametrize("args, words", [
    (("--start", "5", "--end", "4"), "ends before it starts"),
    (("--start", "20"), "not within the recording, which lasts 10 s"),
    (("--start", "4", "--end", "4.005"), "holds 1 sample"),
])
def test_ingest_refuses_a_bad_span_leaving_no_output(tmp_path, args, words):
    src = write_joint_csv(tmp_path / "take.csv")
    out = tmp_path / "part.h5"
    proc = run_cli("ingest", src, "-o", out, *args)
    assert_clean_error(proc, 2)
    assert words in proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["take.csv"]


def test_crop_of_sensor_recordings_keeps_the_calibration_of_the_whole_take(tmp_path):
    """MT Manager exports: the cropped demonstration is the whole one's frames 60..179, to the bit
    of the CSV's digits: the neutral pose is still taken from the recording's first frames."""
    import ingest_helpers as H

    theta = H.gesture_angles(250)
    files = H.write_mtmanager_set(tmp_path / "mt", theta, fmt="%.6f")
    skel = H.mapping_toml(tmp_path / "lab.toml")
    whole, part = tmp_path / "whole.h5", tmp_path / "part.h5"
    assert run_cli("ingest", *files, "-o", whole, "--skeleton", skel, "--steps", "0", "-q").returncode == 0
    proc = run_cli("ingest", *files, "-o", part, "--skeleton", skel, "--steps", "0", "--start", "0.6",
                   "--end", "-0.7")
    assert proc.returncode == 0, proc.stderr
    w, p = storage.read_demonstration(whole), storage.read_demonstration(part)
    assert p.metadata["cropped_s"] == "0.6..1.79 of 2.49"
    np.testing.assert_array_equal(p.angles, w.angles[60:180])
    np.testing.assert_allclose(p.time, w.time[60:180] - w.time[60], atol=1e-12)
    assert p.metadata["calibration"] == w.metadata["calibration"] == "first 10 frames (0.1 s)"
