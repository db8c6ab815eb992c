"""Xsens MT Manager ASCII exports: one file per sensor, into an orientation stream.

An export starts with ``//`` header lines (device id, update rate,
coordinate system), then a column header and one row per sample, separated
by tabs, commas, semicolons or spaces (one space per empty cell). The
orientation is read from, in this order of preference:

* ``Quat_q0 Quat_q1 Quat_q2 Quat_q3``: unit quaternion, scalar first
  (w x y z), sensor to global;
* ``Mat[i][j]``: the rotation matrix element of row i, column j (MT Manager
  writes the columns one after the other: ``Mat[1][1] Mat[2][1] Mat[3][1]
  Mat[1][2] ...``);
* ``Roll Pitch Yaw``: degrees, ``R = Rz(yaw) Ry(pitch) Rx(roll)``.

Time comes from ``SampleTimeFine`` (units of 100 us, 32-bit counter) when
every row has it, else from ``PacketCounter`` (16-bit counter, wraps at
65536) divided by the update rate, so dropped packets become gaps on the
clock. Empty and ``NaN`` cells are missing values. Files whose header says
``Coordinate system: NED`` are turned to a z-up frame.
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np

from gesturecli.errors import InputError
from gesturecli.ingest.streams import GrowingArray, OrientationStream
from gesturecli.ingest.textio import (
    CellPicker,
    RowBlocks,
    count_lines,
    decoded_lines,
    detect_separator,
    float_block,
    raw_blocks,
    split_cells,
    table_end,
)

#: Update rate assumed when the header gives none (the paper's sensors ran at 100 Hz).
DEFAULT_RATE = 100.0
QUAT_COLUMNS = ("Quat_q0", "Quat_q1", "Quat_q2", "Quat_q3")
MAT_COLUMNS = tuple(f"Mat[{i}][{j}]" for j in (1, 2, 3) for i in (1, 2, 3))  # file order
EULER_COLUMNS = ("Roll", "Pitch", "Yaw")
TIME_COLUMNS = ("PacketCounter", "SampleTimeFine")
_DEVICE_RE = re.compile(r"DeviceId:\s*([0-9A-Fa-f]{8})")
_RATE_RE = re.compile(r"(?:Update|Output|Sample)\s*Rate:\s*([0-9.]+)\s*Hz", re.IGNORECASE)
_ID_IN_NAME = re.compile(r"(?:^|[_-])([0-9A-Fa-f]{8})$")
#: NED -> ENU coordinates (x_E = y_N, y_E = x_N, z_E = -z_D); a proper rotation.
_NED_TO_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def sensor_id(path: Path, header_lines: list[str]) -> str:
    """The device id: from the ``DeviceId:`` header line, else the file name's 8-hex-digit end."""
    for line in header_lines:
        m = _DEVICE_RE.search(line)
        if m:
            return m.group(1).upper()
    m = _ID_IN_NAME.search(path.stem)
    return m.group(1).upper() if m else path.stem


def read_mtmanager(path: str | Path, *, rate: float | None = None, orientation: str = "auto",
                   capacity: int | None = None) -> OrientationStream:
    """Read one MT Manager ASCII export into an orientation stream.

    The rows are converted a block at a time as they are read
    (:class:`~.textio.RowBlocks`): without ``capacity`` memory is the
    stream's, with it the stream is decimated while read, as
    :func:`~.decimation.bound_stream` decimates it read whole.

    Parameters
    ----------
    path : str or Path
    rate : float, optional
        Update rate (Hz) used with ``PacketCounter`` when the header gives
        none; default 100 Hz, with a warning.
    orientation : {"auto", "quat", "mat", "euler"}
        Which orientation columns to read; ``"auto"`` takes the first present
        of quaternion, matrix, Euler angles.
    capacity : int, optional
        Samples kept (bounded decimation, ``--steps`` > 0); default all.

    Returns
    -------
    OrientationStream
        Named by the device id; ``aliases`` holds the file name; ``place``
        the line numbers; ``quat`` scalar-last, NaN where a row has no
        orientation; ``info["native"]`` when decimated.

    Raises
    ------
    InputError
        No column header, no orientation columns, a row with the wrong number
        of cells or a cell that is not a number (naming the line and column).
    """
    from gesturecli.ingest.decimation import read_streamed

    path = Path(path)
    return read_streamed(lambda: _read(path, _Streamed(path, rate, capacity), orientation),
                         lambda: _read(path, _Whole(path, rate), orientation))


def _read(path: Path, table, orientation: str) -> OrientationStream:
    """The lines of an export: the ``//`` header, the column header, the rows into ``table``.

    The data lines are taken a block at a time when they are plain (:func:`~.textio.float_block`),
    else one at a time (:meth:`_Lines.line`), with the same floats.
    """
    lines = _Lines(path, table, orientation)
    lines.read()
    if lines.columns is None:
        raise InputError(f"{path}: no column header line (expected MT Manager columns such as "
                         "PacketCounter, Quat_q0..Quat_q3 or Mat[1][1]..Mat[3][3])")
    table.rows.finish()
    table_end(path, len(table.rows), lines.last_bad[0] if lines.last_bad else None, lines.header_line)
    return table.stream()


class _Lines:
    """The state of reading an export's lines: the header read so far, the columns, a short row."""

    def __init__(self, path: Path, table, orientation: str) -> None:
        self.path, self.table, self.orientation = path, table, orientation
        self.header_lines: list[str] = []
        self.columns: list[str] | None = None
        self.sep, self.header_line = "\t", 0
        self.floats: CellPicker | None = None  # the row reader, once the column header is read
        self.last_bad: tuple[int, int] | None = None

    def read(self) -> None:
        """Every line of the file (its last block let go of on return)."""
        for first, raws in raw_blocks(self.path):
            self.block(first, raws)

    def block(self, first: int, raws: list[bytes]) -> None:
        """A block of :func:`~.textio.raw_blocks`: header lines one at a time, then the data lines at
        once when they are plain, else one at a time."""
        done = self.header_of(first, raws)
        first, raws = first + done, raws[done:]
        rows = self.plain_block(raws)
        if rows is not None:
            self.table.rows.extend(rows, np.arange(first, first + len(raws), dtype=np.int64))
            return
        for lineno, line in decoded_lines(self.path, first, raws):
            self.line(lineno, line)

    def header_of(self, first: int, raws: list[bytes]) -> int:
        """Read the header lines at the start of a block (line ``first`` on): how many there were."""
        if self.columns is not None:
            return 0
        for k, (lineno, line) in enumerate(decoded_lines(self.path, first, raws)):
            self._header(lineno, line)
            if self.columns is not None:
                return k + 1
        return len(raws)

    def plain_block(self, raws: list[bytes]) -> np.ndarray | None:
        """The rows of a block of data lines read at once, or None (header lines, a short row before)."""
        if self.columns is None or self.last_bad is not None:
            return None
        return float_block(raws, self.sep, len(self.columns), self.floats)

    def line(self, lineno: int, line: str) -> None:
        """One line after the column header: a row into the table."""
        if not line.strip():
            return
        columns = self.columns
        if self.last_bad is not None:  # a short row followed by more data: not a truncated end
            raise InputError(f"{self.path}, line {self.last_bad[0]}: {self.last_bad[1]} cells for {len(columns)} "
                             f"columns ({columns[0]}, ...)")
        cells = split_cells(line, self.sep, len(columns))
        if cells is None:
            self.last_bad = (lineno, len(line.split(self.sep)))
            return
        self.table.rows.append(self.floats(cells, line, self.path, lineno), lineno)

    def _header(self, lineno: int, line: str) -> None:
        """A line before the rows: a ``//`` header line, a blank one, or the column header."""
        if line.startswith("//"):
            self.header_lines.append(line[2:].strip())
            return
        if not line.strip():
            return
        self.sep = sep = detect_separator(line)
        self.header_line = lineno
        columns = [c.strip() for c in (line.split() if sep == " " else line.split(sep))]
        while columns and columns[-1] == "":
            columns.pop()
        idx, kind = _orientation_columns(columns, self.path, lineno, self.orientation)
        time_idx = [columns.index(c) if c in columns else -1 for c in TIME_COLUMNS]
        names = [columns[i] for i in idx] + [c for c in TIME_COLUMNS]
        self.floats = CellPicker(idx + time_idx, names, len(columns))
        self.columns = columns
        self.table.start(self.header_lines, columns, kind, len(idx))


class _Export:
    """What the header of an export says, shared by :class:`_Whole` and :class:`_Streamed`."""

    def __init__(self, path: Path, rate: float | None) -> None:
        self.path, self.rate = path, rate

    def start(self, header_lines: list[str], columns: list[str], kind: str, n_orient: int) -> None:
        """The header is read: the orientation kind, the coordinate system, the rate."""
        self.header_lines, self.columns, self.kind, self.n_orient = header_lines, columns, kind, n_orient
        self.coord = next((ln.split(":", 1)[1].strip() for ln in header_lines
                           if ln.lower().startswith("coordinate system:")), "")
        self.header_rate = _header_rate(header_lines)
        self.rows = RowBlocks(n_orient + 2, self.consume)

    def quaternions(self, values: np.ndarray) -> np.ndarray:
        """Scalar-last quaternions of orientation columns, z up."""
        quat = _to_quaternions(values, self.kind)
        return _ned_to_enu(quat) if self.coord.upper() == "NED" else quat

    def make(self, time, quat, place, time_source: str, native=None) -> OrientationStream:
        """The stream."""
        info = {"reader": "xsens", "orientation": self.kind, "time_source": time_source,
                "coordinate_system": self.coord or "unknown"}
        if self.header_rate:
            info["rate_hz"] = self.header_rate
        if native is not None:
            info["native"] = native
        return OrientationStream(name=sensor_id(self.path, self.header_lines), time=time, quat=quat,
                                 source=str(self.path), place=place, place_label="line",
                                 aliases=(self.path.stem,), info=info)


class _Whole(_Export):
    """Every row kept, the clock chosen once all are read (the reference of :class:`_Streamed`)."""

    def start(self, *args) -> None:
        super().start(*args)
        self.data = GrowingArray(self.n_orient + 2)
        self.places = GrowingArray(1, dtype=np.int64)

    def consume(self, rows: np.ndarray, lines: np.ndarray) -> None:
        self.data.extend(rows)
        self.places.extend(lines)

    def stream(self) -> OrientationStream:
        data, n = self.data.array(), self.n_orient
        quat = self.quaternions(data[:, :n])
        time, time_source = _time(data[:, n], data[:, n + 1], self.header_rate or self.rate, self.path)
        _check_stated_rate(self.path, time, self.header_rate, time_source)
        return self.make(time, quat, self.places.array()[:, 0], time_source)


class _Streamed(_Export):
    """Rows converted a block at a time, into :class:`~.decimation.StreamSinks`.

    The clock is the one the first row gives (``SampleTimeFine``, else
    ``PacketCounter``, else the row number); a later row that does not fit it
    raises :class:`~.decimation.WholeRead`, for :class:`_Whole` to decide.
    """

    def __init__(self, path: Path, rate: float | None, capacity: int | None) -> None:
        super().__init__(path, rate)
        self.capacity = capacity

    def start(self, *args) -> None:
        from gesturecli.ingest.decimation import StreamSinks

        super().start(*args)
        self.clock = _Clock(self.header_rate or self.rate)
        self.sinks = StreamSinks(1, self.capacity, count_lines(self.path))

    def consume(self, rows: np.ndarray, lines: np.ndarray) -> None:
        n = self.n_orient
        time = self.clock.times(rows[:, n], rows[:, n + 1])
        self.sinks.extend(time, [self.quaternions(rows[:, :n])], lines)

    def stream(self) -> OrientationStream:
        clock = self.clock
        time_source = clock.finish(self.path)
        if self.header_rate and clock.source == "SampleTimeFine" and len(self.sinks) >= 3:
            _check_median_rate(self.path, clock.steps.median(), self.header_rate)
        [(time, quat, place, native)] = self.sinks.results()
        return self.make(time, quat, place, time_source, native)


class _Clock:
    """The times of an export's rows block by block, as :func:`_time` gives them of all rows.

    Parameters
    ----------
    rate : float or None
        The header's or the user's update rate.
    """

    def __init__(self, rate: float | None) -> None:
        from gesturecli.ingest.decimation import StepMedian

        self.source, self.rate = "", rate
        self.rows, self.prev, self.wraps = 0, None, 0.0
        self.steps = StepMedian()

    def times(self, counter: np.ndarray, fine: np.ndarray) -> np.ndarray:
        """Seconds of one block of rows; raises WholeRead on an empty time cell."""
        from gesturecli.ingest.decimation import WholeRead

        k = counter.shape[0]
        if not self.source:  # the clock of the first row: SampleTimeFine, PacketCounter, row number
            self.source = ("SampleTimeFine" if np.isfinite(fine[0]) else "PacketCounter"
                           if np.isfinite(counter[0]) else "row number")
        if self.source == "row number":
            if np.any(np.isfinite(counter)):
                raise WholeRead
            time = np.arange(self.rows, self.rows + k) / (self.rate or DEFAULT_RATE)
        else:
            fine_clock = self.source == "SampleTimeFine"
            values = fine if fine_clock else counter
            if not np.all(np.isfinite(values)):
                raise WholeRead
            modulus = 2.0 ** 32 if fine_clock else 65536.0
            time, self.prev, self.wraps = unwrap_block(values, modulus, self.prev, self.wraps)
            time = time * 1e-4 if fine_clock else time / (self.rate or DEFAULT_RATE)
            if fine_clock:
                self.steps.add(time)
        self.rows += k
        return time

    def finish(self, path: Path) -> str:
        """The time source named as :func:`_time` names it, with its warnings."""
        if self.source == "SampleTimeFine":
            return self.source
        _warn_assumed_rate(path, self.source, self.rate, stacklevel=4)
        if self.source == "row number":
            return self.source
        return f"PacketCounter at {self.rate or DEFAULT_RATE:g} Hz"


def _warn_assumed_rate(path: Path, source: str, rate: float | None, stacklevel: int) -> None:
    """The warning of a clock whose rate is assumed: rows without a clock, or a PacketCounter without a rate.

    ``source`` is ``"row number"`` or ``"PacketCounter"``; ``rate`` the header's or the user's.
    """
    if source == "row number":
        warnings.warn(f"{path}: no PacketCounter or SampleTimeFine column; assuming consecutive rows "
                      f"at {rate or DEFAULT_RATE:g} Hz", stacklevel=stacklevel + 1)
    elif rate is None:
        warnings.warn(f"{path}: no update rate in the header; assuming {DEFAULT_RATE:g} Hz "
                      "for PacketCounter (use --rate)", stacklevel=stacklevel + 1)


_KINDS = {"quat": (QUAT_COLUMNS, "Quat_q0..q3"), "mat": (MAT_COLUMNS, "Mat[i][j]"),
          "euler": (EULER_COLUMNS, "Roll/Pitch/Yaw")}


def _orientation_columns(columns: list[str], path: Path, lineno: int,
                         which: str = "auto") -> tuple[list[int], str]:
    if which != "auto" and which not in _KINDS:
        raise InputError(f"orientation must be auto, quat, mat or euler, got {which!r}")
    for key, (names, kind) in _KINDS.items():
        if which not in ("auto", key):
            continue
        if all(c in columns for c in names):
            return [columns.index(c) for c in names], kind
    some = ", ".join(columns[:8]) + (", ..." if len(columns) > 8 else "")
    raise InputError(
        f"{path}, line {lineno}: no orientation columns (Quat_q0..Quat_q3, Mat[1][1]..Mat[3][3] or "
        f"Roll/Pitch/Yaw); the export has {some}. Export the orientation in MT Manager"
    )


def _to_quaternions(values: np.ndarray, kind: str) -> np.ndarray:
    """Scalar-last quaternions (T, 4) from the orientation columns; NaN rows stay NaN."""
    from scipy.spatial.transform import Rotation

    quat = np.full((values.shape[0], 4), np.nan)
    ok = np.all(np.isfinite(values), axis=1)
    if kind == "Quat_q0..q3":
        return values[:, [1, 2, 3, 0]].copy()
    if kind == "Mat[i][j]":
        mats = values.reshape(-1, 3, 3).transpose(0, 2, 1)  # columns written one after the other
        det = np.linalg.det(np.where(ok[:, None, None], mats, np.eye(3)))
        ok &= np.abs(det - 1.0) < 0.1  # zero or improper matrices are missing orientations
        if ok.any():
            quat[ok] = Rotation.from_matrix(mats[ok]).as_quat()
        return quat
    if ok.any():
        quat[ok] = Rotation.from_euler("ZYX", values[ok][:, ::-1], degrees=True).as_quat()
    return quat


def _ned_to_enu(quat: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    ok = np.all(np.isfinite(quat), axis=1) & (np.linalg.norm(quat, axis=1) > 1e-6)
    out = quat.copy()
    if ok.any():
        out[ok] = (Rotation.from_matrix(_NED_TO_ENU) * Rotation.from_quat(quat[ok])).as_quat()
    return out


def _header_rate(header_lines: list[str]) -> float | None:
    for line in header_lines:
        m = _RATE_RE.search(line)
        if m:
            try:
                value = float(m.group(1))
            except ValueError:
                continue
            if value > 0:
                return value
    return None


def _check_stated_rate(path: Path, time: np.ndarray, stated: float | None, source: str) -> None:
    """Warn when the timestamps' rate differs from the rate the header states (:func:`_check_median_rate`)."""
    if not stated or source != "SampleTimeFine" or time.size < 3:
        return
    steps = np.diff(time[np.isfinite(time)])
    steps = steps[steps > 0]
    _check_median_rate(path, float(np.median(steps)) if steps.size else None, stated)


def _check_median_rate(path: Path, median: float | None, stated: float, tolerance: float = 0.02) -> None:
    """Warn when ``1 / median`` step differs from the stated rate by more than ``tolerance``."""
    if median is None:
        return
    measured = 1.0 / median
    if abs(measured - stated) > tolerance * stated:
        warnings.warn(f"{path}: the header states {stated:g} Hz but SampleTimeFine gives {measured:.4g} Hz "
                      "(median step); the timestamps are used", stacklevel=4)


def unwrap_counter(counter: np.ndarray, modulus: float, block: int = 65536) -> np.ndarray:
    """Undo the wrap-around of a counter: add ``modulus`` after each drop of more than half of it.

    Done a block at a time (:func:`unwrap_block`): memory is the result's.
    """
    counter = np.asarray(counter, dtype=float)
    out = np.empty(counter.shape[0])
    prev, wraps = None, 0.0
    for a in range(0, counter.shape[0], block):
        out[a:a + block], prev, wraps = unwrap_block(counter[a:a + block], modulus, prev, wraps)
    return out


def unwrap_block(counter: np.ndarray, modulus: float, prev: float | None,
                 wraps: float) -> tuple[np.ndarray, float, float]:
    """One block of :func:`unwrap_counter`: after the value ``prev`` (None first) and ``wraps`` added so far.

    Returns the block unwrapped, its last raw value and the wraps added by its end. The
    wraps are whole multiples of ``modulus``, summed exactly, so blocks give the
    same values as the whole counter.
    """
    steps = np.diff(counter, prepend=counter[0] if prev is None else prev)
    added = np.cumsum(np.where(steps < -modulus / 2, modulus, 0.0)) + wraps
    return counter + added, float(counter[-1]), float(added[-1])


def _time(counter: np.ndarray, fine: np.ndarray, rate: float | None, path: Path) -> tuple[np.ndarray, str]:
    if np.all(np.isfinite(fine)):
        return unwrap_counter(fine, 2.0 ** 32) * 1e-4, "SampleTimeFine"
    if not np.all(np.isfinite(counter)):
        if np.any(np.isfinite(counter)):
            bad = int(np.flatnonzero(~np.isfinite(counter))[0])
            raise InputError(f"{path}: PacketCounter is empty in data row {bad + 1}")
        _warn_assumed_rate(path, "row number", rate, stacklevel=3)
        return np.arange(counter.shape[0]) / (rate or DEFAULT_RATE), "row number"
    _warn_assumed_rate(path, "PacketCounter", rate, stacklevel=3)
    rate = rate or DEFAULT_RATE
    return unwrap_counter(counter, 65536.0) / rate, f"PacketCounter at {rate:g} Hz"
