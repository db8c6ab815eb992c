"""Xsens (Movella) DOT CSV exports: one file per sensor, quaternion or Euler orientation.

Two layouts are read:

* the **PC SDK log**: one header line of comma-separated ``Key: value``
  pairs (``DeviceTag: Xsens DOT,...,OutputRate: 60,...``), then the column
  header (``SampleTimeFine,Quat_W,Quat_X,Quat_Y,Quat_Z,...``);
* the **mobile app export**: a ``sep=,`` line, then one ``Key:,value`` field
  per line (``OutputRate:,60Hz``, ``SyncStatus:,Synced``), a copyright line,
  a blank line, then the column header
  (``PacketCounter,SampleTimeFine,Euler_X,Euler_Y,Euler_Z,...``).

Orientation: ``Quat_W Quat_X Quat_Y Quat_Z`` (scalar first, sensor to
global), else ``Euler_X Euler_Y Euler_Z`` in degrees (roll, pitch, yaw:
``R = Rz(yaw) Ry(pitch) Rx(roll)``, as MT Manager's). Time:
``SampleTimeFine``, a 32-bit counter of microseconds (wrap-around undone),
else ``PacketCounter`` (32 bits, wrap-around undone) over the header's ``OutputRate``. The rate
the clock gives is checked against ``OutputRate`` (:func:`check_rate`).

Several sensors: their ``SampleTimeFine`` are on one clock once synchronised
(``SyncStatus: Synced``), so the streams keep the absolute counter values
and :func:`synchronise` undoes a wrap-around between files.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

from gesturecli.errors import InputError
from gesturecli.ingest.streams import GrowingArray, OrientationStream
from gesturecli.ingest.textio import (
    RowBlocks,
    count_lines,
    cut_short,
    ends_open,
    split_cells,
    table_end,
    text_lines,
    to_float,
)
from gesturecli.ingest.xsens import unwrap_block, unwrap_counter

QUAT_COLUMNS = ("Quat_W", "Quat_X", "Quat_Y", "Quat_Z")
EULER_COLUMNS = ("Euler_X", "Euler_Y", "Euler_Z")
TIME_COLUMNS = ("SampleTimeFine", "PacketCounter")
#: Relative difference between the clock's rate and OutputRate above which ingest warns.
RATE_TOLERANCE = 0.05
_MAC_RE = re.compile(r"([0-9A-Fa-f]{2}(?:[-:_][0-9A-Fa-f]{2}){5})")
#: A MAC address written without separators (``D422CD008CB7``), alone between non-alphanumerics.
_BARE_MAC_RE = re.compile(r"(?<![0-9A-Za-z])([0-9A-Fa-f]{12})(?![0-9A-Za-z])")
#: The app's ``StartTime`` (``2025-07-11_20:06:00_086 WEST``): date, time, milliseconds, zone name.
_START_TIME = re.compile(r"^\s*(\d{4})-(\d{2})-(\d{2})[_ T](\d{2}):(\d{2}):(\d{2})(?:[_.](\d{1,6}))?\s*(.*)$")
_MAX_HEADER = 40
_APP_FIELD = re.compile(r"^\s*([^,:]+):\s*,(.*)$")
#: PacketCounter wraps at 2**32 (Xsens DOT user manual, section 4.2.5).
PACKET_COUNTER_MODULUS = 2.0 ** 32
#: SampleTimeFine (microseconds) is a 32-bit counter too: it wraps after about 71.6 minutes.
SAMPLE_TIME_FINE_MODULUS = 2.0 ** 32


def _fields(lines: list[str]) -> dict[str, str]:
    """``Key: value`` fields of the header lines.

    The app writes one per line as ``Key:,value`` (``OutputRate:,60Hz``), the
    SDK log several on one line as ``Key: value`` pairs separated by commas.
    """
    out: dict[str, str] = {}
    for line in lines:
        m = _APP_FIELD.match(line)
        parts = [f"{m.group(1)}:{m.group(2)}"] if m else line.split(",")
        for part in parts:
            key, found, value = part.partition(":")
            if found and key.strip():  # the app pads its fields with commas to the table's width
                out[key.strip()] = value.strip().rstrip(",").strip()
    return out


def header_rate(fields: dict[str, str]) -> float | None:
    """``OutputRate`` in Hz (``60`` or ``60Hz``), or None (also for a value that is not a number, ``....``)."""
    text = fields.get("OutputRate") or fields.get("Output Rate") or ""
    m = re.match(r"\s*([0-9]+(?:\.[0-9]*)?|\.[0-9]+)", text)
    return float(m.group(1)) if m and float(m.group(1)) > 0 else None


def sensor_name(path: Path, fields: dict[str, str]) -> str:
    """The sensor's name: the MAC address in the file name, else a non-generic DeviceTag, else the stem.

    The address is written ``D4-22-CD-00-8C-B7`` whether the file name has it with dashes, colons,
    underscores or no separator (``D422CD008CB7``, twelve hex digits with at least one letter, so
    that a date and time such as ``202506231240`` is not taken for one).
    """
    m = _MAC_RE.search(path.stem)
    if m:
        return m.group(1).upper().replace(":", "-").replace("_", "-")
    bare = next((b for b in _BARE_MAC_RE.findall(path.stem) if not b.isdigit()), None)
    if bare:
        return "-".join(bare[k:k + 2] for k in range(0, 12, 2)).upper()
    tag = fields.get("DeviceTag", "")
    return tag if tag and tag.lower() not in ("xsens dot", "movella dot") else path.stem


def read_xsensdot(path: str | Path) -> OrientationStream:
    """Read one Xsens DOT export into an orientation stream.

    The rows are converted a block at a time as they are read, their times
    with them (:class:`_Rows`): memory is the stream's. A file whose clock
    changes after the first row (an empty ``SampleTimeFine`` cell further on)
    is read again whole (:class:`~.decimation.WholeRead`), where the clock is
    chosen from all rows.

    Returns
    -------
    OrientationStream
        Named by :func:`sensor_name` (aliases: DeviceTag, file stem); time in
        seconds of ``SampleTimeFine`` (absolute, wrap-around undone) or
        ``PacketCounter / OutputRate``; ``info`` holds the header fields, the
        rate and the raw first ``SampleTimeFine``.

    Raises
    ------
    InputError
        No column header, no orientation or time column, a bad cell (naming
        the line and column), a short row before the end.
    """
    from gesturecli.ingest.decimation import read_streamed

    path = Path(path)
    return read_streamed(lambda: _read(path, whole=False), lambda: _read(path, whole=True))


def _read(path: Path, whole: bool) -> OrientationStream:
    """The lines of an export: the header fields, the column header, the rows into :class:`_Rows`."""
    head: list[str] = []
    columns: list[str] | None = None
    rows = None
    short: list[tuple[int, int]] = []  # short rows at the end (a file cut while written)
    header_line = 0
    last: tuple[int, list[str], list[str]] = (0, [], [])  # the last data row and the one before it
    for lineno, line in text_lines(path, warn_open_end=False):
        line = line.lstrip("\ufeff")
        if columns is None:
            cells = [c.strip() for c in line.split(",")]
            if any(c in TIME_COLUMNS for c in cells):
                while cells and cells[-1] == "":
                    cells.pop()
                columns, header_line = cells, lineno
                pick, names, kind = _pick(columns, path, lineno)
                rows = _Rows(path, len(pick), kind, header_rate(_fields(head)), whole)
            elif line.strip().lower() != "sep=,":
                head.append(line)
                if len(head) > _MAX_HEADER:
                    break
            continue
        if not line.strip():
            continue
        cells = split_cells(line, ",", len(columns))
        if cells is None:
            short.append((lineno, len(line.split(","))))
            continue
        if short:  # a short row followed by full ones: not a cut-off end
            raise InputError(f"{path}, line {short[0][0]}: {short[0][1]} cells for {len(columns)} columns")
        rows.blocks.append([to_float(cells[i], path, lineno, names[k]) if i >= 0 else np.nan
                            for k, i in enumerate(pick)], lineno)
        last = (lineno, cells, last[1])
    if columns is None:
        raise InputError(f"{path}: no column header with SampleTimeFine or PacketCounter (not an Xsens DOT export)")
    rows.blocks.finish()
    _check_end(path, short, last)
    table_end(path, len(rows.blocks), None, header_line)
    fields = _fields(head)
    time, source, first = rows.times()
    info = {"reader": "xsensdot", "orientation": rows.kind, "time_source": source, "fields": fields,
            "rate_hz": rows.rate, "sample_time_fine_first": first}
    name = sensor_name(path, fields)
    aliases = tuple(dict.fromkeys(a for a in (fields.get("DeviceTag", ""), path.stem) if a and a != name))
    stream = OrientationStream(name=name, time=time, quat=rows.quat.array(), source=str(path),
                               place=rows.places.array()[:, 0], place_label="line", aliases=aliases, info=info)
    return check_rate(stream)


def _check_end(path: Path, short: list[tuple[int, int]], last: tuple[int, list[str], list[str]]) -> None:
    """Warn about a cut-off end: incomplete last rows (dropped), or a last row without a line end
    that has fewer decimals than the row before (the DOT app writes no line end after a whole file)."""
    if short:
        lines = f"line {short[0][0]}" + (f"-{short[-1][0]}" if len(short) > 1 else "")
        warnings.warn(f"{path}, {lines}: {len(short)} incomplete last row(s) dropped (truncated file?)",
                      stacklevel=3)
    elif last[2] and ends_open(path) and cut_short(last[1], last[2]):
        warnings.warn(f"{path}, line {last[0]}: the file ends without a line end and its last row has fewer "
                      "decimals than the row before (truncated file?); its last row may be cut short",
                      stacklevel=3)


class _Rows:
    """The rows of an export, a block at a time: quaternions, times, line numbers.

    Streamed (``whole`` False), the clock is the one the first row gives
    (``SampleTimeFine``, else ``PacketCounter``) and each block's times are made
    as it comes (:func:`~.xsens.unwrap_block`), the same values :func:`_time`
    gives of all rows; a later row without that clock raises
    :class:`~.decimation.WholeRead`. Whole, both clock columns are kept and
    :func:`_time` chooses once all rows are read.
    """

    def __init__(self, path: Path, width: int, kind: str, rate: float | None, whole: bool) -> None:
        lines = count_lines(path)
        self.path, self.kind, self.rate, self.whole = path, kind, rate, whole
        self.blocks = RowBlocks(width, self.consume)
        self.quat, self.places = GrowingArray(4, lines), GrowingArray(1, lines, dtype=np.int64)
        self.clock = GrowingArray(2 if whole else 1, lines)
        self.fine: bool | None = None  # streamed: the clock is SampleTimeFine (True) or PacketCounter
        self.first, self.prev, self.wraps = float("nan"), None, 0.0

    def consume(self, rows: np.ndarray, lines: np.ndarray) -> None:
        self.clock.extend(rows[:, -2:] if self.whole else self._block_times(rows[:, -2], rows[:, -1]))
        self.quat.extend(_quaternions(rows[:, :-2], self.kind))
        self.places.extend(lines)

    def _block_times(self, fine: np.ndarray, counter: np.ndarray) -> np.ndarray:
        """Seconds of one block on the first row's clock; WholeRead when a row has not that clock."""
        from gesturecli.ingest.decimation import WholeRead

        if self.fine is None:
            self.fine = bool(np.isfinite(fine[0]))
            self.first = float(fine[0]) if self.fine else self.first
        values = fine if self.fine else counter
        if not np.all(np.isfinite(values)) or not (self.fine or self.rate):
            raise WholeRead
        modulus = SAMPLE_TIME_FINE_MODULUS if self.fine else PACKET_COUNTER_MODULUS
        time, self.prev, self.wraps = unwrap_block(values, modulus, self.prev, self.wraps)
        if self.fine:
            time *= 1e-6
            return time
        return time / self.rate

    def times(self) -> tuple[np.ndarray, str, float]:
        """(time s, what it is, raw first SampleTimeFine or NaN), as :func:`_time` gives them."""
        if self.whole:
            clock = self.clock.array()
            self.clock = None  # the clock columns are freed once the times are made
            return _time(clock[:, 0], clock[:, 1], self.rate, self.path)
        source = "SampleTimeFine (us)" if self.fine else f"PacketCounter at OutputRate {self.rate:g} Hz"
        return self.clock.array()[:, 0], source, self.first


def _pick(columns: list[str], path: Path, lineno: int) -> tuple[list[int], list[str], str]:
    for names, kind in ((QUAT_COLUMNS, "quaternion"), (EULER_COLUMNS, "euler")):
        if all(c in columns for c in names):
            wanted = list(names) + list(TIME_COLUMNS)
            return [columns.index(c) if c in columns else -1 for c in wanted], wanted, kind
    raise InputError(f"{path}, line {lineno}: no orientation columns (Quat_W..Quat_Z or Euler_X..Euler_Z); "
                     f"the export has {', '.join(columns[:8])}. Export the orientation (quaternion or Euler)")


def _quaternions(values: np.ndarray, kind: str) -> np.ndarray:
    """Scalar-last quaternions (T, 4); NaN rows stay NaN."""
    from scipy.spatial.transform import Rotation

    if kind == "quaternion":
        return values[:, [1, 2, 3, 0]].copy()
    quat = np.full((values.shape[0], 4), np.nan)
    ok = np.all(np.isfinite(values), axis=1)
    if ok.any():
        quat[ok] = Rotation.from_euler("ZYX", values[ok][:, ::-1], degrees=True).as_quat()
    return quat


def _time(fine: np.ndarray, counter: np.ndarray, rate: float | None, path: Path) -> tuple[np.ndarray, str, float]:
    """(time s, what it is, raw first SampleTimeFine or NaN)."""
    if np.all(np.isfinite(fine)):
        time = unwrap_counter(fine, SAMPLE_TIME_FINE_MODULUS)
        time *= 1e-6
        return time, "SampleTimeFine (us)", float(fine[0])
    if np.all(np.isfinite(counter)):
        if rate is None:
            raise InputError(f"{path}: PacketCounter without SampleTimeFine and no OutputRate in the header: "
                             "the clock is unknown")
        return (unwrap_counter(counter, PACKET_COUNTER_MODULUS) / rate, f"PacketCounter at OutputRate {rate:g} Hz",
                float("nan"))
    raise InputError(f"{path}: SampleTimeFine and PacketCounter are empty in some rows")


def check_rate(stream: OrientationStream) -> OrientationStream:
    """Check the clock's rate against the header's ``OutputRate``; warn with both when they differ.

    When the clock's rate is 100 times the header's (within
    :data:`RATE_TOLERANCE`), ``SampleTimeFine`` counts 100 us here (as MT
    Manager's does) and the times are scaled by 100, with the warning saying so.

    Returns
    -------
    OrientationStream
        The stream, its time rescaled in the 100 us case.
    """
    rate = stream.info.get("rate_hz")
    if rate is None or len(stream) < 3 or not stream.info["time_source"].startswith("SampleTimeFine"):
        return stream
    from gesturecli.ingest.joint_angles import nominal_step

    step = nominal_step(stream.time)
    measured = 1.0 / step if step > 0 else float("inf")
    if abs(measured / rate - 1.0) <= RATE_TOLERANCE:
        return stream
    if abs(measured / (100.0 * rate) - 1.0) <= RATE_TOLERANCE:
        warnings.warn(f"{stream.label}: SampleTimeFine steps of {step * 1e6:.4g} us give {measured:.5g} Hz but "
                      f"the header says OutputRate {rate:g} Hz; SampleTimeFine counts 100 us in this file "
                      f"(as MT Manager's), times scaled to {measured / 100:.4g} Hz", stacklevel=3)
        info = {**stream.info, "time_source": "SampleTimeFine (100 us, from OutputRate)"}
        return replace(stream, time=stream.time * 100.0, info=info)
    warnings.warn(f"{stream.label}: SampleTimeFine gives {measured:.5g} Hz but the header says OutputRate "
                  f"{rate:g} Hz; the SampleTimeFine clock is used", stacklevel=3)
    return stream


def start_time(fields: dict[str, str]) -> tuple[float, str] | None:
    """The header's ``StartTime`` as (seconds since 1970 on the phone's clock, zone name), or None.

    The DOT app writes ``2025-07-11_20:06:00_086 WEST``: date, time, milliseconds and the zone's
    abbreviation (kept, not interpreted: sensors of one take share it).
    """
    from datetime import UTC, datetime

    m = _START_TIME.match(fields.get("StartTime", ""))
    if m is None:
        return None
    y, mo, d, h, mi, sec, frac, zone = m.groups()
    try:
        stamp = datetime(int(y), int(mo), int(d), int(h), int(mi), int(sec), tzinfo=UTC).timestamp()
    except ValueError:
        return None
    return stamp + (float(f"0.{frac}") if frac else 0.0), zone.strip()


def synchronise(streams: list[OrientationStream]) -> list[OrientationStream]:
    """Put several DOT sensors on one clock.

    Synchronised sensors (``SyncStatus: Synced``) share the ``SampleTimeFine``
    clock, but a file that starts after the 32-bit counter wrapped has small
    values: when the first samples of two files are more than half the
    counter's period apart, the period is added to the later-starting
    (smaller) ones. When a sensor is not synchronised, every sensor's clock is
    started at its header's ``StartTime`` instead (:func:`align_on_start_time`),
    with a warning; without a ``StartTime`` in every header the warning says
    the clocks may not agree.
    """
    dots = [s for s in streams if s.info.get("reader") == "xsensdot"]
    if len(dots) < 2:
        return streams
    unsynced = [s.name for s in dots
                if s.info["fields"].get("SyncStatus", "").split("(")[0].strip().lower() != "synced"]
    if unsynced:
        return align_on_start_time(streams, unsynced)
    first = {id(s): float(s.time[0]) for s in dots}
    period = SAMPLE_TIME_FINE_MODULUS * 1e-6
    top = max(first.values())
    out = []
    for s in streams:
        if s.info.get("reader") == "xsensdot" and top - first[id(s)] > period / 2 \
                and s.info["time_source"] == "SampleTimeFine (us)":
            s = replace(s, time=s.time + period)
        out.append(s)
    return out


def align_on_start_time(streams: list[OrientationStream], unsynced: list[str]) -> list[OrientationStream]:
    """DOT sensors that were not synchronised, each clock started at its header's ``StartTime``.

    Each sensor's first sample is put at its ``StartTime`` (the phone's clock, in milliseconds)
    relative to the earliest one; the sensors' own clocks keep their steps. Warns with the
    offsets found, or, when a header has no ``StartTime`` (or their zones differ), that the
    clocks may not agree and are left as they are.
    """
    dots = [s for s in streams if s.info.get("reader") == "xsensdot"]
    starts = {id(s): start_time(s.info["fields"]) for s in dots}
    names = ", ".join(unsynced)
    missing = [s.name for s in dots if starts[id(s)] is None]
    zones = {z for _, z in filter(None, starts.values())}
    if missing or len(zones) > 1:
        why = (f"no StartTime in the header of {', '.join(missing)}" if missing
               else f"their StartTime zones differ ({', '.join(sorted(zones))})")
        warnings.warn(f"Xsens DOT sensor(s) {names}: SyncStatus is not 'Synced'; their SampleTimeFine "
                      f"clocks may not agree, and {why} to align them on; synchronise the sensors in the "
                      "DOT app before recording", stacklevel=4)
        return streams
    origin = min(t for t, _ in starts.values())
    offsets = {id(s): starts[id(s)][0] - origin for s in dots}
    warnings.warn(f"Xsens DOT sensor(s) {names}: SyncStatus is not 'Synced'; the sensors' clocks are "
                  "aligned on their headers' StartTime (" + ", ".join(
                      f"{s.name} +{offsets[id(s)]:.3f} s" for s in dots) + "), the phone's clock to about "
                  "a millisecond at best; synchronise the sensors in the DOT app for an exact alignment",
                  stacklevel=4)
    out = []
    for s in streams:
        if id(s) in offsets:
            info = {**s.info, "time_source": s.info["time_source"] + ", started at the header's StartTime"}
            s = replace(s, time=s.time - s.time[0] + offsets[id(s)], info=info)
        out.append(s)
    return out
