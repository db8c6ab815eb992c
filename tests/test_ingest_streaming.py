"""Readers that stream their files: block by block, bounded while read, equal to the whole-file read."""

from __future__ import annotations

import tracemalloc
import warnings

import ingest_helpers as H
import numpy as np
import pytest
from helpers import jittered_recording
from scipy.spatial.transform import Rotation

from gesturecli.errors import InputError
from gesturecli.ingest import csvfmt, mvnx, xsens
from gesturecli.ingest.decimation import StepMedian, StreamSinks, WholeRead, bound_stream, read_streamed
from gesturecli.ingest.pipeline import read_input
from gesturecli.ingest.streams import GrowingArray, OrientationStream
from gesturecli.ingest.textio import CellPicker, RowBlocks, float_block, to_float


def _same_stream(a, b):
    """Every field equal, bit for bit (NaN equal to NaN), the NativeRate too."""
    assert (a.name, a.source, a.place_label, a.aliases) == (b.name, b.source, b.place_label, b.aliases)
    for field in ("time", "quat", "place"):
        x, y = getattr(a, field), getattr(b, field)
        assert x.shape == y.shape and np.array_equal(x, y, equal_nan=True), field
    assert a.info.keys() == b.info.keys()
    for key, value in a.info.items():
        other = b.info[key]
        if key == "native":
            for name in value.__dataclass_fields__:
                u, v = getattr(value, name), getattr(other, name)
                assert np.array_equal(u, v) if isinstance(u, np.ndarray) else u == v, name
        elif key != "poses":
            assert value == other or (value != value and other != other), key  # NaN equal to NaN


def _read(fn):
    """``fn()`` and the text of every warning it gave."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = fn()
    return out, [str(w.message) for w in caught]


def test_growing_array_grows_in_place_and_keeps_what_it_returned():
    rows = GrowingArray(3, capacity=16)
    ref = np.arange(300.0).reshape(100, 3)
    for r in ref[:40]:
        rows.append(r)
    rows.extend(ref[40:])
    first = rows.array()
    np.testing.assert_array_equal(first, ref)
    rows.append([1.0, 2.0, 3.0])  # after array(): a copy grows, the returned rows stay as they were
    np.testing.assert_array_equal(first, ref)
    np.testing.assert_array_equal(rows.array(), np.vstack([ref, [1.0, 2.0, 3.0]]))
    assert len(GrowingArray(2).array()) == 0


def test_row_blocks_hand_on_every_row_in_order():
    got = []
    blocks = RowBlocks(2, lambda rows, lines: got.append((rows.copy(), lines.copy())), size=7)
    for k in range(30):
        blocks.append([k, -k], 10 + k)
    assert len(blocks) == 30 and len(got) == 4
    blocks.finish()
    rows = np.vstack([g[0] for g in got])
    np.testing.assert_array_equal(rows[:, 0], np.arange(30))
    np.testing.assert_array_equal(np.concatenate([g[1] for g in got]), 10 + np.arange(30))
    assert [g[0].shape[0] for g in got] == [7, 7, 7, 7, 2]


def test_row_blocks_hand_on_rows_added_at_once_in_the_same_blocks():
    """append and extend mixed: the rows in order, in blocks of ``size`` as appended one by one."""
    got = []
    blocks = RowBlocks(2, lambda rows, lines: got.append((rows.copy(), lines.copy())), size=7)
    rows = np.column_stack([np.arange(40.0), -np.arange(40.0)])
    blocks.append(list(rows[0]), 10)
    blocks.extend(rows[1:4], 11 + np.arange(3))
    blocks.append(list(rows[4]), 14)
    blocks.extend(rows[5:23], 15 + np.arange(18))
    assert len(blocks) == 23
    for k in range(23, 40):
        blocks.append(list(rows[k]), 10 + k)
    blocks.finish()
    assert [g[0].shape[0] for g in got] == [7, 7, 7, 7, 7, 5]
    assert np.vstack([g[0] for g in got]).tobytes() == rows.tobytes()
    np.testing.assert_array_equal(np.concatenate([g[1] for g in got]), 10 + np.arange(40))


def test_cell_picker_reads_every_cell_as_to_float_does_bit_for_bit(tmp_path):
    """The fast row (one float per cell) and the cell-by-cell fallback give to_float's bits."""
    path = tmp_path / "x.txt"
    rows = [["1", "0.093339", "-2.5e-3", " 7 ", "x"], ["2", "", "nan", "-nan", "x"], ["3", "N/A", "1_0", "inf", "x"],
            ["4", "-nan", "NaN", "\x1c1.5", "x"]]
    pick, names = [2, 0, -1, 3, 1], ["c", "a", "missing", "d", "b"]
    floats = CellPicker(pick, names, 5)
    for k, cells in enumerate(rows):
        got = np.array(floats(cells, "\t".join(cells), path, k + 1))
        want = np.array([to_float(cells[i], path, k + 1, names[j]) if i >= 0 else np.nan for j, i in enumerate(pick)])
        assert got.tobytes() == want.tobytes()
    assert not np.signbit(floats(rows[1], "\t".join(rows[1]), path, 2)[3])  # "-nan": a plain NaN, as to_float
    with pytest.raises(InputError, match=r"x.txt, line 9, column d: 'one' is not a number"):
        floats(["1", "2", "3", "one", "x"], "1\t2\t3\tone\tx", path, 9)


def test_float_block_reads_plain_lines_as_numpy_loadtxt_and_leaves_the_rest(tmp_path):
    """Plain lines: np.loadtxt's floats (an independent parser), the picked columns in order; any
    line the line-by-line reading must see (blank, short, empty cell, -nan, open end, NUL, a space
    separator, latin-1) gives None."""
    rng = np.random.default_rng(3)
    values = rng.normal(size=(50, 4)) * 10.0 ** rng.integers(-8, 8, size=(50, 4))
    lines = ["\t".join(repr(float(v)) for v in row) + ("\r\n" if k % 2 else "\n") for k, row in enumerate(values)]
    raws = [ln.encode() for ln in lines]
    picker = CellPicker([3, 0, -1], ["d", "a", "missing"], 4)
    got = float_block(raws, "\t", 4, picker)
    path = tmp_path / "t.txt"
    path.write_text("".join(ln.replace("\r\n", "\n") for ln in lines))
    want = np.loadtxt(path, delimiter="\t")
    assert got.shape == (50, 3) and got[:, :2].tobytes() == want[:, [3, 0]].tobytes()
    assert np.all(np.isnan(got[:, 2]))
    empty = float_block([b"\t2\t3\t4\n", b"1\t2\t3\t N/A\n"], "\t", 4, picker)
    assert np.isnan(empty[0, 1]) and np.isnan(empty[1, 0]) and empty[1, 1] == 1.0 and empty[0, 0] == 4.0
    for bad in (b"\n", b"1\t2\t3\n", b"1\t2\t3\t-nan\n", b"1\t2\t3\tx\n", b"1\t2\x00\t3\t4\n",
                b"1\t2\t3\t4\t\n", "1\t2\t3\t4\xe9\n".encode("latin-1"), b"1\t2\t3\t4\r\r\n"):
        assert float_block(raws[:5] + [bad] + raws[5:], "\t", 4, picker) is None, bad
    assert float_block(raws[:-1] + [raws[-1].rstrip()], "\t", 4, picker) is None  # the file's open end
    assert float_block([b"1 2 3 4\n"], " ", 4, picker) is None


def _mtmanager_outcome(path):
    """What reading an MT Manager export gives: its stream's bytes and info, or its error, and the warnings."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            s = xsens.read_mtmanager(path)
        except InputError as exc:
            return str(exc), [str(w.message) for w in caught]
    return ((s.time.tobytes(), s.quat.tobytes(), s.place.tobytes(), sorted(s.info.items())),
            [str(w.message) for w in caught])


def test_mtmanager_blocks_read_at_once_equal_the_lines_read_one_by_one(tmp_path, monkeypatch):
    """Every stream, warning and error as with xsens.float_block off (the line-by-line reading)."""
    path = H.write_mtmanager(tmp_path / "a.txt", Rotation.random(700, random_state=2), np.arange(700))
    text = path.read_text().splitlines(keepends=True)
    head = next(k for k, ln in enumerate(text) if ln.startswith("PacketCounter"))
    cases = {"plain": text, "crlf": [ln.replace("\n", "\r\n") for ln in text],
             "blank and -nan": (text[:300] + ["\n"] + text[300:400] + [text[400].replace("\t", "\t-nan\t", 1)]
                                + text[401:]),
             "short end": text[:-1] + [text[-1][:9]],
             "bad cell": text[:head + 500] + [text[head + 500].replace("\t", "\tone\t", 1)] + text[head + 501:],
             "short inside": text[:head + 600] + [text[head + 600][:9] + "\n"] + text[head + 601:]}

    real, taken = xsens.float_block, []
    monkeypatch.setattr(xsens, "float_block", lambda *a: taken.append(real(*a)) or taken[-1])
    for case, lines in cases.items():
        p = tmp_path / f"{case}.txt"
        p.write_bytes("".join(lines).encode())
        fast = _mtmanager_outcome(p)
        with monkeypatch.context() as m:
            m.setattr(xsens, "float_block", lambda *_: None)
            slow = _mtmanager_outcome(p)
        assert fast == slow, case
        if case in ("bad cell", "short inside"):
            assert f"line {head + 501}" in fast[0] or f"line {head + 601}" in fast[0], case
    assert sum(t is not None for t in taken) > 50  # most blocks were read at once


def test_real_mtmanager_exports_read_at_once_equal_the_lines_read_one_by_one(realdata, monkeypatch):
    """Every real MT Manager export of ../shared/realdata (tab, comma, semicolon and space
    separated, NaN cells, Euler angles, matrices): the same streams, warnings and errors with
    xsens.float_block on and off."""
    paths = sorted((realdata / "xsens-mtmanager").glob("*.txt"))
    assert len(paths) >= 10

    real, taken = xsens.float_block, []
    monkeypatch.setattr(xsens, "float_block", lambda *a: taken.append(real(*a)) or taken[-1])
    for path in paths:
        fast = _mtmanager_outcome(path)
        with monkeypatch.context() as m:
            m.setattr(xsens, "float_block", lambda *_: None)
            slow = _mtmanager_outcome(path)
        assert fast == slow, path.name
    assert sum(t is not None for t in taken) > 10  # the block path was taken on real files


@pytest.mark.parametrize("split", [1, 5, 333, 10_000])
def test_step_median_is_numpy_median_of_positive_steps(split):
    rng = np.random.default_rng(split)
    fine = np.cumsum(rng.choice([0, 83, 83, 84, 167], size=2001)) + 2**32 - 50_000
    time = fine * 1e-4
    time[[17, 400]] = np.nan
    steps = np.diff(time[np.isfinite(time)])
    med = StepMedian()
    for a in range(0, time.size, split):
        med.add(time[a:a + split])
    assert med.median() == float(np.median(steps[steps > 0]))
    med.add(time[:1])  # an even count of steps too
    assert StepMedian().median() is None


def _recording(n, seed=0):
    """:func:`helpers.jittered_recording` in seconds (from 1000 s)."""
    ns, quat = jittered_recording(n, seed)
    return 1000.0 + (ns - 10**18) / 1e9, quat


@pytest.mark.parametrize("capacity, block", [(300, 1), (300, 97), (300, 5000), (5000, 700), (64, 50)])
def test_stream_sinks_decimate_as_bound_stream_does(capacity, block):
    """Frame numbers from 0, as MVNX gives: the kept rows, places and native counts of bound_stream."""
    time, quat = _recording(3000, seed=capacity + block)
    place = np.arange(3000) * 3
    whole = bound_stream(OrientationStream(name="s", time=time, quat=quat, place=place), capacity)
    sinks = StreamSinks(2, capacity)
    for a in range(0, 3000, block):
        sinks.extend(time[a:a + block], [quat[a:a + block], quat[a:a + block][:, ::-1]], place[a:a + block])
    (t, q, p, native), (_, q2, _, _) = sinks.results()
    streamed = OrientationStream(name="s", time=t, quat=q, place=p,
                                 info={} if native is None else {"native": native})
    _same_stream(whole, streamed)
    np.testing.assert_array_equal(q2, q[:, ::-1])
    with pytest.raises(WholeRead):
        StreamSinks(1, capacity).extend(np.array([0.0, np.nan]), [np.ones((2, 4))], np.arange(2))


def test_read_streamed_warns_once_when_read_again():
    calls = []

    def streamed():
        calls.append("streamed")
        warnings.warn("cut file", stacklevel=2)
        raise WholeRead

    def whole():
        calls.append("whole")
        warnings.warn("cut file", stacklevel=2)
        return [1]

    out, caught = _read(lambda: read_streamed(streamed, whole))
    assert out == [1] and calls == ["streamed", "whole"] and caught == ["cut file"]

    def failing():
        warnings.warn("before the error", stacklevel=2)
        raise InputError("bad cell")

    with pytest.warns(UserWarning, match="before the error"), pytest.raises(InputError, match="bad cell"):
        read_streamed(failing, whole)


def _mtmanager(path, n, *, fine=None, counter=True, rate=100.0, kind="quat", cut=False, seed=0):
    rot = Rotation.random(n, random_state=seed)
    H.write_mtmanager(path, rot, 65000 + np.arange(n), rate=rate, kind=kind)
    lines = path.read_text().splitlines()
    head = [ln for ln in lines if ln.startswith("//")]
    cols = lines[len(head)].split("\t")
    rows = [ln.split("\t") for ln in lines[len(head) + 1:]]
    for k, row in enumerate(rows):
        if fine is not None:
            row[1] = "" if fine[k] is None else str(int(fine[k]) % 2**32)
        if not counter:
            row[0] = ""
    text = "\n".join(head + ["\t".join(cols)] + ["\t".join(r) for r in rows]) + "\n"
    path.write_text(text[:-12] if cut else text)
    return path


def _mtmanager_cases(tmp_path):
    n = 2500
    fine = 2**32 - 100_000 + np.arange(n) * 100  # wraps
    gap = fine.tolist()
    gap[1800] = None  # one empty SampleTimeFine cell: PacketCounter is the clock
    slow = (np.arange(n) * 110).tolist()  # 91 Hz against the header's 100 Hz
    return {
        "counter": _mtmanager(tmp_path / "a.txt", n),
        "fine wrap": _mtmanager(tmp_path / "b.txt", n, fine=fine),
        "fine gap": _mtmanager(tmp_path / "c.txt", n, fine=gap),
        "rate warning": _mtmanager(tmp_path / "d.txt", n, fine=slow),
        "no rate": _mtmanager(tmp_path / "e.txt", n, rate=None),
        "rows": _mtmanager(tmp_path / "f.txt", n, counter=False),
        "matrix cut": _mtmanager(tmp_path / "g.txt", n, kind="mat", cut=True),
        "euler": _mtmanager(tmp_path / "h.txt", n, kind="euler"),
    }


@pytest.mark.parametrize("capacity", [None, 300])
def test_mtmanager_streamed_equals_the_whole_file_read(tmp_path, capacity):
    """Every clock, wrap, empty cell and warning as the reader that keeps every row (xsens._Whole)."""
    for case, path in _mtmanager_cases(tmp_path).items():
        whole, warned = _read(lambda p=path: bound_stream(xsens._read(p, xsens._Whole(p, None), "auto"), capacity))
        streamed, streamed_warned = _read(lambda p=path: read_input(p, "xsens", capacity=capacity)[0])
        _same_stream(whole, streamed)
        assert streamed_warned == warned, case
        if capacity and case in ("counter", "fine wrap"):
            assert "native" in streamed.info and len(streamed) <= capacity + 1, case
    assert any("states 100 Hz" in w for w in _read(lambda: xsens.read_mtmanager(tmp_path / "d.txt"))[1])


def test_mtmanager_empty_counter_cell_is_still_refused(tmp_path):
    path = _mtmanager(tmp_path / "a.txt", 50, counter=False)
    lines = path.read_text().splitlines()
    k = next(i for i, ln in enumerate(lines) if ln.startswith("PacketCounter"))
    lines[k + 30] = "00123" + lines[k + 30]
    path.write_text("\n".join(lines) + "\n")
    for capacity in (None, 64):
        with pytest.raises(InputError, match="PacketCounter is empty in data row 1"):
            read_input(path, "xsens", capacity=capacity)


@pytest.mark.parametrize("capacity", [None, 200])
def test_orientation_csv_and_mvnx_streamed_equal_bound_stream(tmp_path, capacity):
    theta = H.gesture_angles(1500, still=100, seed=4)
    sensors = H.sensor_recording(theta, seed=4)
    t = np.arange(1500) / 100.0
    t[700] = np.nan  # a row without time: read whole, left to the cleaning
    for path, fmt in ((H.write_orientation_csv(tmp_path / "o.csv", np.arange(1500) / 100.0, sensors), "csv"),
                      (H.write_orientation_csv(tmp_path / "r.csv", np.arange(1500) / 100.0, sensors, "r"), "csv"),
                      (H.write_orientation_csv(tmp_path / "nan.csv", t, sensors), "csv"),
                      (H.write_mvnx_recording(tmp_path / "r.mvnx", theta, rate=100.0), "mvnx")):
        read = csvfmt.read_orientation_csv if fmt == "csv" else mvnx.read_mvnx
        whole = [bound_stream(s, capacity) for s in read(path)]
        streamed = read_input(path, fmt, capacity=capacity)
        assert len(whole) == len(streamed) > 1
        for a, b in zip(whole, streamed):
            _same_stream(a, b)
        assert ("native" in streamed[0].info) == (capacity is not None and "nan" not in path.name)


def test_mvnx_frame_indices_that_go_back_use_the_ms_clock_when_bounded(tmp_path):
    theta = H.gesture_angles(600, still=50, seed=5)
    path = H.write_mvnx_recording(tmp_path / "r.mvnx", theta, rate=100.0)
    text = path.read_text().replace('index="300"', 'index="2"')
    path.write_text(text)
    whole = [bound_stream(s, 100) for s in mvnx.read_mvnx(path)]
    streamed = read_input(path, "mvnx", capacity=100)
    assert whole[0].info["time_source"] == "time attribute (ms)"
    for a, b in zip(whole, streamed):
        _same_stream(a, b)


def _peak(fn) -> int:
    fn()  # imports and one-time caches
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_text_readers_hold_little_more_than_their_output(tmp_path):
    """Peak growth per extra row within 15 % of the output's (the readers held 2 to 3.2 times it)."""
    theta = {n: H.gesture_angles(n, still=50, seed=6) for n in (1000, 8000)}
    for fmt in ("xsens", "csv"):
        peaks, sizes = [], []
        for n, th in theta.items():
            if fmt == "xsens":
                path = H.write_mtmanager(tmp_path / f"{n}.txt", Rotation.from_rotvec(th[:, :3]), np.arange(n))
            else:
                path = H.write_orientation_csv(tmp_path / f"{n}.csv", np.arange(n) / 100.0,
                                               H.sensor_recording(th, 6))
            peaks.append(_peak(lambda p=path, f=fmt: read_input(p, f)))
            out = read_input(path, fmt)
            sizes.append(sum(a.nbytes for a in {id(x): x for s in out for x in (s.time, s.quat, s.place)}.values()))
        growth, output = peaks[1] - peaks[0], sizes[1] - sizes[0]
        assert growth < 1.15 * output, (fmt, growth, output)


def test_bounded_text_reader_memory_is_flat(tmp_path):
    """With a capacity, a recording 4 times longer needs no more memory while read."""
    peaks = []
    for n in (4000, 16000):
        path = H.write_mtmanager(tmp_path / f"{n}.txt", Rotation.random(n, random_state=1), np.arange(n))
        peaks.append(_peak(lambda p=path: read_input(p, "xsens", capacity=500)))
    assert (peaks[1] - peaks[0]) / 12000 < 2, peaks  # read whole: 48 bytes a row


def test_jointstate_bounded_while_read_gives_the_whole_streams_warnings(tmp_path):
    """JointState topics decimated while read: the NaN and repeated-stamp warnings of the whole
    stream, a stream that fits returned as read, and angles close to the undecimated ones."""
    from gesturecli.ingest.pipeline import ingest
    from gesturecli.ingest.streams import clean_joint_stream

    n = 3000
    t = np.arange(n) / 100.0
    t[2000] = t[1999]  # a repeated stamp
    theta = H.gesture_angles(n, still=100, seed=8)
    angles = {f"j{k}": theta[:, k].copy() for k in range(3)}
    angles["j1"][700] = np.nan
    bag = H.write_joint_bag(tmp_path / "js", t, angles)
    whole = read_input(bag, "rosbag")
    assert all(np.array_equal(a.time, b.time) and np.array_equal(a.position, b.position, equal_nan=True)
               and np.array_equal(a.place, b.place) for a, b in zip(whole, read_input(bag, "rosbag", capacity=n)))
    bounded = read_input(bag, "rosbag", capacity=400)
    assert all("native" in s.info and len(s) <= 401 for s in bounded)
    for a, b in zip(whole, bounded):
        ca, wa = _read(lambda s=a: clean_joint_stream(s))
        cb, wb = _read(lambda s=b: clean_joint_stream(s))
        assert wa == wb and len(wa) == (2 if a.name == "j1" else 1)
        np.testing.assert_array_equal(np.interp(cb.time, ca.time, ca.position), cb.position)
    full, _ = _read(lambda: ingest([bag], steps=100, modality="kinesthetic").demonstration)
    small, _ = _read(lambda: ingest([bag], steps=100, modality="kinesthetic", capacity=400).demonstration)
    np.testing.assert_allclose(small.angles, full.angles, atol=0.02)


def _dot(path, n, *, fine=None, counter=None, rate="60Hz", euler=False, cut=False, seed=0):
    """An Xsens DOT app export: PacketCounter, SampleTimeFine (None: empty cells), orientation."""
    rot = Rotation.random(n, random_state=seed)
    values = rot.as_euler("ZYX", degrees=True)[:, ::-1] if euler else rot.as_quat()[:, [3, 0, 1, 2]]
    names = "Euler_X,Euler_Y,Euler_Z" if euler else "Quat_W,Quat_X,Quat_Y,Quat_Z"
    fine = np.arange(n) * 16667 if fine is None else fine
    counter = [None] * n if counter is None else counter
    lines = ["sep=,", "DeviceTag:,left", f"OutputRate:,{rate}", "SyncStatus:,Synced", "",
             f"PacketCounter,SampleTimeFine,{names}"]
    for c, t, v in zip(counter, fine, values):
        cells = ["" if c is None else str(int(c) % 2**32), "" if t is None else str(int(t) % 2**32)]
        lines.append(",".join(cells + [f"{x:.10f}" for x in v]))
    text = "\n".join(lines) + "\n"
    path.write_text(text[:-40] if cut else text)
    return path


def test_xsensdot_streamed_equals_the_whole_file_read(tmp_path):
    """Times made a block at a time (blocks of 1024 rows) as from both clock columns read whole:
    wraps at and inside a block boundary, an empty SampleTimeFine cell mid-file and in the first row
    (PacketCounter is then the clock, read again whole), the 100 us and the wrong-rate warnings."""
    n = 2500
    at_boundary = 2**32 - RowBlocks.SIZE * 16667 + np.arange(n) * 16667  # wraps on row 1024, a block's first
    inside = 2**32 - 1500 * 16667 + np.arange(n) * 16667
    gap = inside.tolist()
    gap[1800] = None
    first = inside.tolist()
    first[0] = None
    counter = 2**32 - 1100 + np.arange(n)  # PacketCounter wraps inside the second block
    cases = {
        "wrap at a block boundary": _dot(tmp_path / "a.csv", n, fine=at_boundary),
        "wrap inside a block, euler": _dot(tmp_path / "b.csv", n, fine=inside, euler=True),
        "empty cell mid-file": _dot(tmp_path / "c.csv", n, fine=gap, counter=counter, rate="120Hz"),
        "empty first cell": _dot(tmp_path / "d.csv", n, fine=first, counter=counter, rate="60Hz"),
        "counter only": _dot(tmp_path / "e.csv", n, fine=[None] * n, counter=counter, rate="120Hz"),
        "100 us": _dot(tmp_path / "f.csv", n, fine=np.arange(n) * 167),
        "50 Hz, cut": _dot(tmp_path / "g.csv", n, fine=np.arange(n) * 20000, cut=True),
    }
    from gesturecli.ingest import xsensdot

    for case, path in cases.items():
        whole, warned = _read(lambda p=path: xsensdot._read(p, whole=True))
        streamed, streamed_warned = _read(lambda p=path: read_input(p, "xsensdot")[0])
        _same_stream(whole, streamed)
        assert streamed_warned == warned, case
    assert _read(lambda: read_input(cases["empty cell mid-file"], "xsensdot"))[0][0].info["time_source"] \
        == "PacketCounter at OutputRate 120 Hz"
    with pytest.raises(WholeRead):
        xsensdot._read(cases["empty cell mid-file"], whole=False)
    with pytest.raises(InputError, match="no OutputRate"):
        read_input(_dot(tmp_path / "h.csv", n, fine=[None] * n, counter=counter, rate=""), "xsensdot")


def test_xsensdot_reader_holds_little_more_than_its_output(tmp_path):
    """Peak growth per extra row within 15 % of the output's (it held 1.6 times it with both clock columns)."""
    peaks, sizes = [], []
    for n in (1000, 8000):
        path = _dot(tmp_path / f"{n}.csv", n)
        peaks.append(_peak(lambda p=path: read_input(p, "xsensdot")))
        s = read_input(path, "xsensdot")[0]
        sizes.append(s.time.nbytes + s.quat.nbytes + s.place.nbytes)
    assert peaks[1] - peaks[0] < 1.15 * (sizes[1] - sizes[0]), (peaks, sizes)


def test_native_rate_ingest_lets_go_of_places_and_shares_equal_clocks(tmp_path, monkeypatch):
    """``ingest --steps 0`` after :func:`orientations._lighten` gives the arrays it gives without it, on
    a recording longer than one window of the joint angles (4096 frames) where one sensor's file
    misses rows (a bridged gap: its own clock) and the others share theirs; the constant-orientation
    check a block at a time gives the largest angle of the whole stream."""
    from gesturecli.ingest import orientations, pipeline

    theta = H.gesture_angles(5000, still=200, seed=7)
    paths = H.write_mtmanager_set(tmp_path / "mt", theta, seed=7)
    lines = paths[3].read_text().splitlines()
    del lines[4500:4502]  # two rows of one sensor: a gap of 3 steps, bridged
    paths[3].write_text("\n".join(lines) + "\n")
    skeleton = H.mapping_toml(tmp_path / "lab.toml")
    shared: list = []
    lighten = orientations._lighten

    def spy(segments):
        lighten(segments)
        shared.append({id(s.time) for s in segments.values()})
        assert all(s.place is None for s in segments.values())

    def run(**kw):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return pipeline.ingest([tmp_path / "mt"], steps=0, skeleton=str(skeleton), **kw).demonstration

    monkeypatch.setattr(orientations, "_lighten", spy)
    a = run(heading="world")
    monkeypatch.setattr(orientations, "_lighten", lambda _segments: None)
    b = run(heading="world")
    assert len(shared[0]) == 2  # one clock for the seven full files, one for the file with the gap
    assert a.time.shape[0] > 4096 and np.array_equal(a.time, b.time) and np.array_equal(a.angles, b.angles)
    assert a.metadata == b.metadata

    stream = read_input(paths[0], "xsens")[0]
    rot = Rotation.from_quat(stream.quat)
    monkeypatch.setattr(orientations, "CONSTANT_BLOCK", 700)
    assert orientations._stream_spread(stream) == float(np.max((rot[0].inv() * rot).magnitude()))


def test_xsensdot_real_log_streamed_equals_the_whole_file_read(realdata):
    """The real DOT log (SampleTimeFine steps of 100 us, 2 incomplete last rows): the times made a
    block at a time are the whole read's, with the same warnings."""
    from gesturecli.ingest import xsensdot

    path = realdata / "xsensdot" / "kashyap_logfile_D4-22-CD-00-8C-B7.csv"
    whole, warned = _read(lambda: xsensdot._read(path, whole=True))
    streamed, streamed_warned = _read(lambda: xsensdot._read(path, whole=False))  # no WholeRead
    _same_stream(whole, streamed)
    assert streamed_warned == warned and len(streamed) == 601


def test_native_rate_ingest_of_the_real_leg_is_the_same_with_lighten(realdata, monkeypatch):
    """``ingest --steps 0`` of the real MT Manager thigh/shank pair (one station: the same clock
    bits, so one time array after :func:`orientations._lighten`) gives the arrays and metadata it
    gives without it."""
    from gesturecli.ingest import orientations, pipeline

    files = [realdata / "xsens-mtmanager" / f for f in
             ("MT_012005D6_031-000_00B421AF.txt", "MT_012005D6_031-000_00B4227B.txt")]
    shared: list = []
    lighten = orientations._lighten

    def spy(segments):
        lighten(segments)
        shared.append({id(s.time) for s in segments.values()})

    def run():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return pipeline.ingest(files, steps=0, skeleton="leg",
                                   mapping={"00B421AF": "shank", "00B4227B": "thigh"}).demonstration

    monkeypatch.setattr(orientations, "_lighten", spy)
    a = run()
    monkeypatch.setattr(orientations, "_lighten", lambda _segments: None)
    b = run()
    assert len(shared) == 1 and len(shared[0]) == 1
    assert np.array_equal(a.time, b.time) and np.array_equal(a.angles, b.angles, equal_nan=True)
    assert a.metadata == b.metadata


def test_lighten_shares_only_clocks_of_the_same_bits():
    from gesturecli.ingest import orientations

    t = np.arange(5) / 100.0
    signed = t.copy()
    signed[0] = -0.0  # equal to 0.0, not the same bits
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (5, 1))
    segments = {k: OrientationStream(name=k, time=time, quat=quat, place=np.arange(5))
                for k, time in (("a", t), ("b", t.copy()), ("c", signed), ("d", t[::-1].copy()))}
    orientations._lighten(segments)
    assert segments["b"].time is segments["a"].time
    assert segments["c"].time is not segments["a"].time and segments["d"].time is not segments["a"].time
    assert all(s.place is None for s in segments.values())
