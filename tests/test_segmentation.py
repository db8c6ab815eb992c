"""Cutting a take into repetitions (gesturecli/segmentation.py, ``gesturecli segment``; issue 27, part 2).

Synthetic takes with known cut points for each method (within 2 frames), the maths against
independent references (numpy's correlation per lag, a plain dynamic programme), the real KUKA
bag against the hand cut of benchmarks/bench_recognition.py, and two real walks against stride
counts taken independently from the knee's flexion peaks (scipy.signal.find_peaks).
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from gesturecli import segmentation as S
from gesturecli import storage
from gesturecli.demonstration import Demonstration
from gesturecli.errors import DataError, UsageError

from conftest import ROOT, assert_clean_error, run_cli

RATE = 100.0


def min_jerk(u: np.ndarray) -> np.ndarray:
    """The minimum-jerk profile 10u^3 - 15u^4 + 6u^5: 0 to 1 with zero speed and acceleration at both ends."""
    return 10 * u**3 - 15 * u**4 + 6 * u**5


def repetition(k: int) -> np.ndarray:
    """One repetition of k frames on 3 joints: out and back, from rest to rest, shape (k, 3)."""
    u = np.linspace(0.0, 1.0, k)
    bump = np.sin(np.pi * min_jerk(u))
    return np.column_stack([0.8 * bump, -0.5 * bump, 0.3 * np.sin(2 * np.pi * min_jerk(u))])


def rest_take(seed: int = 0, noise: float = 1e-5):
    """Five repetitions of 1.2-1.8 s between rests of 0.4-0.9 s, encoder noise; the true (first, last) frames."""
    rng = np.random.default_rng(seed)
    parts, cuts, n = [np.zeros((80, 3))], [], 80
    for _ in range(5):
        k = int(rng.integers(120, 180))
        parts.append(repetition(k))
        cuts.append((n, n + k - 1))
        n += k
        r = int(rng.integers(40, 90))
        parts.append(np.zeros((r, 3)))
        n += r
    x = np.vstack(parts) + rng.normal(0.0, noise, (n, 3))
    return np.arange(n) / RATE, x, cuts


def assert_cuts(found, expected, frames=2):
    assert len(found) == len(expected), (found, expected)
    err = np.abs(np.asarray(found) - np.asarray(expected))
    assert err.max() <= frames, (found, expected)
    return int(err.max())


# ----------------------------------------------------------------------------- the maths


def test_autocorrelation_is_pearson_per_lag():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(300, 2)).cumsum(axis=0)
    r = S.autocorrelation(x, 40)
    y = x - x.mean(axis=0)
    for lag in (0, 1, 7, 40):
        a, b = y[: len(y) - lag].ravel(), y[lag:].ravel()
        assert r[lag] == pytest.approx(a @ b / np.sqrt((a @ a) * (b @ b)), rel=1e-9, abs=1e-12)


def test_dominant_period_of_a_sine_and_its_harmonic():
    t = np.arange(2000) / RATE
    x = np.column_stack([np.sin(2 * np.pi * t / 1.25), 0.4 * np.sin(4 * np.pi * t / 1.25)])
    lag, corr = S.dominant_period(S.autocorrelation(x, 1000), 30)
    assert lag == 125 and corr > 0.99  # not 62 (the harmonic alone) nor 250 (twice the period)


def _dtw_reference(ex: np.ndarray, take: np.ndarray) -> np.ndarray:
    """The same recurrence as subsequence_dtw, cell by cell in plain Python."""
    n_rows, n_frames = len(ex), len(take)
    c = [[float(((ex[n] - take[m]) ** 2).sum()) for m in range(n_frames)] for n in range(n_rows)]
    d = [[np.inf] * n_frames for _ in range(n_rows)]
    d[0] = c[0][:]
    for n in range(1, n_rows):
        for m in range(1, n_frames):
            best = d[n - 1][m - 1] + c[n][m]
            if n >= 2:
                best = min(best, d[n - 2][m - 1] + c[n - 1][m] + c[n][m])
            if m >= 2:
                best = min(best, d[n - 1][m - 2] + c[n][m])
            d[n][m] = best
    return np.array(d[-1]) / n_rows


def test_subsequence_dtw_against_a_plain_dynamic_programme():
    rng = np.random.default_rng(2)
    ex, take = rng.normal(size=(9, 2)), rng.normal(size=(40, 2))
    take[20:29] = ex + 0.01 * rng.normal(size=(9, 2))
    cost, steps = S.subsequence_dtw(ex, take)
    np.testing.assert_allclose(cost, _dtw_reference(ex, take), rtol=1e-9, atol=1e-12)
    assert int(np.argmin(cost)) == 28 and S.dtw_start(steps, 28) == 20


def test_subsequence_dtw_follows_a_slower_and_a_faster_copy():
    ex = repetition(100)
    take = np.vstack([np.zeros((30, 3)), S.resample_rows(ex, 160), np.zeros((30, 3)),
                      S.resample_rows(ex, 60), np.zeros((30, 3))])
    cost, steps = S.subsequence_dtw(ex, take)
    matches = S.dtw_matches(cost, steps, 1e-3)
    # within a frame: the example's first and last rows are still, as the zeros around the copies are
    assert_cuts([(a, b) for a, b, _ in matches], [(30, 189), (220, 279)], frames=1)


# ----------------------------------------------------------------------------- synthetic takes


def test_rest_to_rest_finds_known_cut_points():
    t, x, cuts = rest_take()
    seg = S.rest_to_rest(t, x)
    assert_cuts(seg.cuts, cuts)
    assert seg.confidence > 0.9 and all(r.confidence > 0.9 for r in seg.repetitions)
    assert S.segment(t, x).method == "rest"  # auto takes it


def test_rest_to_rest_threshold_and_rest_time_are_respected():
    t, x, cuts = rest_take(seed=3)
    assert S.rest_to_rest(t, x, rest_speed=1e6).repetitions == ()  # everything is rest
    # rests of at least 1.5 s: none between the repetitions (0.4-0.9 s, and the slow 0.15 s at each
    # end of a repetition), so one motion from the first to the last
    (one,) = S.rest_to_rest(t, x, rest_time=1.5).cuts
    assert abs(one[0] - cuts[0][0]) <= 2 and abs(one[1] - cuts[-1][1]) <= 2


def periodic_take(period_frames, n: int = 1500, offset: int = 37, seed: int = 0):
    """A cycle on 3 joints whose phase is 0 at frame ``offset`` and then once per period (which
    may drift); noise of 0.01 rad. Returns time, angles and the frames nearest phase 0."""
    rng = np.random.default_rng(seed)
    cycles = np.cumsum(1.0 / np.asarray(period_frames(np.arange(n, dtype=float))))
    cycles -= cycles[offset]
    phase = 2 * np.pi * cycles
    x = np.column_stack([-np.cos(phase), 0.5 * np.sin(phase), 0.3 * np.cos(2 * phase)])
    x += rng.normal(0.0, 0.01, x.shape)
    known = [int(np.argmin(np.abs(cycles - k))) for k in range(int(cycles[-1]) + 1)]
    return np.arange(n) / RATE, x, known


@pytest.mark.parametrize("period", [lambda f: np.full_like(f, 110.0), lambda f: 100.0 + 20.0 * f / f[-1]],
                         ids=["steady", "slowing"])
def test_periodic_cuts_at_the_same_phase(period):
    t, x, known = periodic_take(period)
    seg = S.periodic(t, x)
    starts = [a for a, _ in seg.cuts] + [seg.cuts[-1][1]]
    known = [k for k in known if starts[0] - 3 <= k <= starts[-1] + 3]
    assert len(known) >= 11
    assert_cuts(starts, known)
    assert seg.confidence > 0.9
    assert seg.detail["period_s"] == pytest.approx(float(np.mean(period(np.arange(1500.0)))) / RATE, rel=0.1)


def gesture(k: int) -> np.ndarray:
    """A gesture of k frames on 3 joints that moves from its first frame to its last, shape (k, 3)."""
    u = np.linspace(0.0, 1.0, k)
    return np.column_stack([0.8 * np.sin(2 * np.pi * u) + 0.3 * u, 0.5 * np.cos(3 * np.pi * u), u**2])


def test_by_example_finds_slower_and_faster_repetitions_between_other_motions():
    rng = np.random.default_rng(4)
    other = lambda r: 0.3 * np.sin(np.linspace(0, 3, r))[:, None] * [[0, 0, 1]] + [[0, 0.2, -0.5]]  # noqa: E731
    parts, cuts, n = [other(60)], [], 60
    for k in (110, 200, 150, 125):  # 0.73x to 1.33x the example's 150 frames
        parts.append(gesture(k))
        cuts.append((n, n + k - 1))
        n += k
        r = int(rng.integers(40, 70))
        parts.append(other(r))
        n += r
    x = np.vstack(parts) + rng.normal(0.0, 2e-3, (n, 3))
    t = np.arange(n) / RATE
    seg = S.segment(t, x, "example", example=(np.arange(150) / RATE, gesture(150)))
    assert seg.method == "example"
    assert_cuts(seg.cuts, cuts)
    assert seg.confidence > 0.95


def test_no_repetition_is_refused_with_what_each_method_found():
    rng = np.random.default_rng(5)
    t = np.arange(1500) / RATE
    x = np.cumsum(rng.normal(0.0, 0.01, (1500, 3)), axis=0)  # a random walk: never still, never periodic
    with pytest.raises(DataError, match=r"no repetition found: rest to rest found .*; periodic: the best"):
        S.segment(t, x)
    with pytest.raises(DataError, match="by example: no part of the take"):
        S.segment(t, x, example=(np.arange(100) / RATE, repetition(100)))
    with pytest.raises(UsageError, match="--method example needs --example"):
        S.segment(t, x, "example")


# ----------------------------------------------------------------------------- the command


def _take_file(path: Path) -> Path:
    t, x, _ = rest_take()
    storage.write_demonstration(Demonstration(t, x, ("a", "b", "c"), np.ones(3, bool), gesture="reach",
                                              source="synthetic"), path)
    return path


def test_segment_writes_one_demonstration_per_repetition(tmp_path):
    take = _take_file(tmp_path / "take.h5")
    proc = run_cli("segment", take, "-o", tmp_path / "reps", "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["method"] == "rest" and len(out["repetitions"]) == 5
    _, x, cuts = rest_take()
    files = sorted((tmp_path / "reps").iterdir())
    assert [f.name for f in files] == [f"take-0{i}.h5" for i in range(1, 6)]
    for f, r, (a, b) in zip(files, out["repetitions"], cuts):
        d = storage.read_demonstration(f)
        assert abs(r["start_frame"] - a) <= 2 and abs(r["end_frame"] - b) <= 2
        np.testing.assert_array_equal(d.angles, x[r["start_frame"]:r["end_frame"] + 1])
        assert d.time[0] == 0.0 and d.gesture == "reach"
        assert d.metadata["take_span_s"] == f"{r['start_s']:.6g}..{r['end_s']:.6g}"
        assert d.metadata["segment_method"] == "rest"
    assert "wrote 5 demonstration(s)" in proc.stderr


def test_segment_refusal_and_bad_options_leave_nothing(tmp_path):
    rng = np.random.default_rng(6)
    t = np.arange(800) / RATE
    walk = Demonstration(t, np.cumsum(rng.normal(0, 0.01, (800, 2)), axis=0), ("a", "b"), np.ones(2, bool))
    storage.write_demonstration(walk, tmp_path / "walk.h5")
    proc = run_cli("segment", tmp_path / "walk.h5", "-o", tmp_path / "out")
    assert_clean_error(proc, 4)
    assert "no repetition found" in proc.stderr
    assert_clean_error(run_cli("segment", tmp_path / "walk.h5", "-o", tmp_path / "out", "--method", "example"), 2)
    assert_clean_error(run_cli("segment", tmp_path / "walk.h5", "-o", tmp_path / "out", "--rest-time", "-1"), 2)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["walk.h5"]


def test_segment_never_replaces_its_example(tmp_path):
    take = _take_file(tmp_path / "take.h5")
    assert run_cli("segment", take, "-o", tmp_path / "reps").returncode == 0
    example = tmp_path / "reps" / "take-01.h5"
    before = example.read_bytes()
    proc = run_cli("segment", take, "-o", tmp_path / "reps", "--example", example)
    assert_clean_error(proc, 2)
    assert "take-01.h5" in proc.stderr
    assert example.read_bytes() == before and len(list((tmp_path / "reps").iterdir())) == 5


def test_segment_by_example_from_a_model(tmp_path):
    take = _take_file(tmp_path / "take.h5")
    first = tmp_path / "first.h5"
    t, x, cuts = rest_take()
    a, b = cuts[0]
    storage.write_demonstration(Demonstration(t[a:b + 1] - t[a], x[a:b + 1], ("a", "b", "c"), np.ones(3, bool)),
                                first)
    assert run_cli("fit", first, "-o", tmp_path / "m.h5", "--seed", "1").returncode == 0
    for example in (first, tmp_path / "m.h5"):
        proc = run_cli("segment", take, "-o", tmp_path / f"by-{example.stem}", "--example", example, "--json")
        assert proc.returncode == 0, proc.stderr
        out = json.loads(proc.stdout)
        assert out["method"] == "example"
        found = [(r["start_frame"], r["end_frame"]) for r in out["repetitions"]]
        assert_cuts(found, cuts, frames=6)  # the rests around them look like the example's still ends


# ----------------------------------------------------------------------------- real recordings


def _iou(a, b) -> float:
    inter = max(0.0, min(a[1], b[1]) - max(a[0], b[0]))
    return inter / (max(a[1], b[1]) - min(a[0], b[0]))


@pytest.fixture(scope="module")
def kuka():
    from conftest import REALDATA

    bag = REALDATA / "jointstate" / "kuka_honeypot_test.bag"
    if not bag.exists():
        pytest.skip(f"{bag} is absent")
    from gesturecli.ingest import pipeline

    sys.path.insert(0, str(ROOT / "benchmarks"))
    from bench_recognition import kuka_motions  # the hand cut of the recognition benchmark

    take = pipeline.ingest([bag], steps=0).demonstration
    motions, _ = kuka_motions(bag, jitter=0.0)
    spans = [tuple(float(v) for v in re.search(r"\[(.*):(.*)\]", m.source).groups()) for m in motions.values()]
    return take, motions, spans


def test_kuka_rest_to_rest_cuts_where_the_hand_cut_does(kuka):
    """The arm rests still only before and after its 12 motions: at the defaults (a threshold of
    2 % of its moving speed, as it is perfectly still at rest) rest to rest finds one motion
    holding all 12; at --rest-speed 0.2 rad/s it finds 5, and 3 of the 4 slow pauses it cuts at hold
    one of the hand cut's cuts."""
    take, _, spans = kuka
    t, x, _ = S.take_arrays(take)
    (whole,) = S.rest_to_rest(t, x).cuts
    assert abs(t[whole[0]] - spans[0][0]) < 0.25 and abs(t[whole[1]] - spans[-1][1]) < 0.35
    seg = S.rest_to_rest(t, x, rest_speed=0.2)
    assert len(seg.repetitions) == 5 and seg.confidence < S.MIN_CONFIDENCE
    hand = np.array(sorted({v for s in spans for v in s}))
    pauses = [(t[end], t[start]) for (_, end), (start, _) in zip(seg.cuts[:-1], seg.cuts[1:])]
    holding = [np.any((hand >= a - 0.05) & (hand <= b + 0.05)) for a, b in pauses]
    # the second pause, 20.86-21.53 s, is a slowing down inside the hand cut's motion 20.0-22.9 s
    assert holding == [True, False, True, True], (pauses, hand)
    with pytest.warns(UserWarning, match="rest cut has a low confidence, 0.18"):
        assert S.segment(t, x, "rest", rest_speed=0.2).method == "rest"
    with pytest.raises(DataError, match="periodic: the best period"):
        S.segment(t, x, "periodic")


def test_kuka_by_example_finds_each_hand_cut_motion_once(kuka):
    take, motions, spans = kuka
    t, x, joints = S.take_arrays(take)
    found = []
    for m, span in zip(motions.values(), spans):
        *example, columns = S.example_arrays(m, joints)
        assert columns == list(range(7))
        seg = S.segment(t, x, "example", example=example)
        best = max(seg.repetitions, key=lambda r: r.confidence)
        assert _iou((t[best.start], t[best.end]), span) >= 0.9
        found.append(len(seg.repetitions))
    assert found == [1] * 12  # 12 distinct motions: each example finds only itself


def _knee_peaks(angle_deg: np.ndarray, prominence: float) -> np.ndarray:
    from scipy.signal import find_peaks

    peaks, _ = find_peaks(angle_deg, prominence=prominence, distance=30)
    return peaks


def test_mtmanager_thigh_shank_take_is_not_a_walk(realdata):
    """The thigh/shank recording holds a few isolated knee bends, not strides: the knee's flexion
    peaks (independent count) are 2 to 5 depending on the prominence asked, and the periodic
    method refuses it."""
    from gesturecli.ingest import pipeline

    mt = realdata / "xsens-mtmanager"
    demo = pipeline.ingest([mt / "MT_012005D6_031-000_00B4227B.txt", mt / "MT_012005D6_031-000_00B421AF.txt"],
                           skeleton="leg", mapping={"00B4227B": "thigh", "00B421AF": "shank"},
                           steps=0).demonstration
    knee = np.degrees(demo.angles[:, demo.joint_names.index("knee_flexion")])
    counts = [len(_knee_peaks(knee, p)) for p in (5, 10, 20)]
    assert counts == [5, 3, 2]
    t, x, _ = S.take_arrays(demo)
    with pytest.raises(DataError, match=r"periodic: the best period, 12.2 s, .* and 3 cycles needed"):
        S.segment(t, x, "periodic")  # the two large bends 13.6 s apart look like two "cycles"


def _bvh_channel(path: Path, joint: str, channel: str) -> np.ndarray:
    """One channel of a BVH file's MOTION block, read here as plain text (independent of the reader)."""
    lines = path.read_text().splitlines()
    chans, cur = [], None
    for line in lines[: lines.index("MOTION")]:
        words = line.split()
        if words[:1] in (["ROOT"], ["JOINT"]):
            cur = words[1]
        if words[:1] == ["CHANNELS"]:
            chans += [(cur, c) for c in words[2:]]
    start = lines.index("MOTION") + 3
    data = np.array([[float(v) for v in ln.split()] for ln in lines[start:] if ln.strip()])
    return data[:, chans.index((joint, channel))]


def test_bvh_walk_strides_match_the_knee_flexion_peaks(realdata):
    """A real walk (PyMO's BVH, 8.9 s at 120 fps): the periodic method on the robot's upper-body
    angles (the arms' swing) finds as many cycles as the left knee's flexion peaks (read from the
    file's own LeftLeg channel) delimit, with the same period within 5 %."""
    from gesturecli.ingest import pipeline

    path = realdata / "bvh" / "pymo_AV_8Walk_Meredith_HVHA_Rep1.bvh"
    demo = pipeline.ingest([path], skeleton="bvh", steps=0).demonstration
    # the swing phase's flexion peaks (60-80 deg), not the stance phase's smaller ones (20-26 deg)
    peaks = _knee_peaks(_bvh_channel(path, "LeftLeg", "Xrotation"), 40)
    strides = len(peaks) - 1
    stride_s = float(np.mean(np.diff(peaks))) / 120.0
    t, x, _ = S.take_arrays(demo)
    seg = S.segment(t, x)
    assert seg.method == "periodic"
    assert strides == 8 and len(seg.repetitions) == strides
    assert seg.detail["period_s"] == pytest.approx(stride_s, rel=0.05)
    # the same phase in every stride: each cut (the arms' swing) comes 0 to 0.27 s after its
    # knee peak (0.16 +- 0.09 s measured), within a third of a stride
    cuts = np.array([t[a] for a, _ in seg.cuts] + [t[seg.cuts[-1][1]]])
    offsets = cuts - peaks / 120.0
    assert np.all((offsets > -0.05) & (offsets < stride_s / 3)), offsets


def test_example_arrays_use_the_joints_both_have():
    t = np.arange(150) / RATE
    ex = Demonstration(t, gesture(150)[:, :2], ("c", "a"), np.ones(2, bool))
    time, angles, columns = S.example_arrays(ex, ("a", "b", "c"))
    assert columns == [0, 2]  # a and c, in the take's order
    np.testing.assert_array_equal(angles, gesture(150)[:, [1, 0]])
    with pytest.raises(DataError, match="--example has none of the take's joints x, y"):
        S.example_arrays(ex, ("x", "y"))
