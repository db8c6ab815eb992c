"""APDM Opal CSV exports in the three-row header layout (``Format=7``).

The first row names the sensors: ``Format=7`` then, for each sensor, a block
starting with its id and, three cells on, its label (``5718,,,Lumbar``). The
second row names the quantities of each block (``Accelerometer``,
``Gyroscope``, ``Magnetometer``, ``Barometer``, ``Orientation``), the third
their components (``X Y Z``, ``S X Y Z`` for the orientation quaternion,
scalar first). The first column is ``Time`` in microseconds (APDM's Unix
time stamps). Each sensor with an ``Orientation`` is an orientation stream
named by its label (alias: its id).

The other APDM layout (one header row ``Time,Upper/Orientation/Scalar,...``
after a ``Sample Rate:`` preamble, as in ``imuData01.csv``) is an
orientation CSV (:mod:`.csvfmt`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gesturecli.errors import InputError
from gesturecli.ingest.streams import OrientationStream
from gesturecli.ingest.textio import RowBlocks, count_lines, data_rows, table_end, text_lines

#: APDM Time column unit (microseconds), in seconds.
TIME_UNIT = 1e-6


def column_names(header: list[list[str]]) -> list[str]:
    """``label/quantity/component`` of every column from the three header rows (``Time`` first)."""
    if len(header) < 3:
        return []
    row1, row2, row3 = header
    starts = [k for k, c in enumerate(row1) if k > 0 and c.strip()]
    label_of = {}
    for a, b in zip(starts[::2], starts[1::2]):
        label_of[a] = row1[b].strip()
    out, label, quantity = [], "", ""
    for k, cell in enumerate(row2):
        label = label_of.get(k, label)
        quantity = cell.strip() or quantity
        comp = row3[k].strip() if k < len(row3) else ""
        out.append("/".join(x for x in ((label if k else ""), quantity, comp) if x))
    return out


def _blocks(row1: list[str], row2: list[str], row3: list[str], path: Path) -> dict[str, dict]:
    """Sensor label -> {"id", "orientation": column indices S X Y Z}."""
    starts = [k for k, c in enumerate(row1) if k > 0 and c.strip()]
    sensors: dict[str, dict] = {}
    for a, b in zip(starts[::2], starts[1::2]):  # id cell, then the label cell
        end = next((s for s in starts if s > b), len(row1))
        label, sid = row1[b].strip(), row1[a].strip()
        quantity = ""
        comps: dict[str, int] = {}
        for k in range(a, min(end, len(row2))):
            quantity = row2[k].strip() or quantity
            if quantity.lower() == "orientation" and k < len(row3):
                comps[row3[k].strip().upper()] = k
        if all(c in comps for c in "SXYZ"):
            sensors[label or sid] = {"id": sid, "orientation": [comps[c] for c in "SXYZ"]}
    if not sensors:
        raise InputError(f"{path}: APDM export without Orientation columns (S X Y Z) for any sensor")
    return sensors


def read_apdm(path: str | Path, *, capacity: int | None = None) -> list[OrientationStream]:
    """Read an APDM ``Format=7`` export into one orientation stream per sensor.

    The rows are stored a block at a time as they are read; with
    ``capacity`` each stream is decimated while read, as
    :func:`~.decimation.bound_stream` decimates it read whole.

    Returns
    -------
    list of OrientationStream
        Named by sensor label, alias the sensor id; quaternions ``x y z w``;
        time in seconds of the ``Time`` column (microseconds) since the
        first row, ``time_origin_ns`` that row's time (files line up on it);
        ``info["native"]`` when decimated.

    Raises
    ------
    InputError
        A missing header row, no orientation columns, a bad cell (naming the
        line and column), a short row before the end.
    """
    from gesturecli.ingest.decimation import read_streamed

    path = Path(path)
    return read_streamed(lambda: _read(path, capacity), lambda: _read(path, None))


def _read(path: Path, capacity: int | None) -> list[OrientationStream]:
    """:func:`read_apdm`: the three header rows, then the rows a block at a time."""
    from gesturecli.ingest.decimation import StreamSinks

    header: list[list[str]] = []
    rows = None
    lines = text_lines(path)
    for _, line in lines:
        header.append(line.lstrip("\ufeff").split(","))
        if len(header) == 3:
            if not header[1] or header[1][0].strip().lower() != "time":
                raise InputError(f"{path}, line 2: expected 'Time' first in the APDM quantity row")
            sensors = _blocks(*header, path)
            pick = [0] + [k for s in sensors.values() for k in s["orientation"]]
            table = _Table(len(sensors), StreamSinks(len(sensors), capacity, count_lines(path)))
            rows = RowBlocks(len(pick), table.consume)
            break
    if rows is None:
        raise InputError(f"{path}: APDM export with fewer than three header rows")
    last_bad = data_rows(lines, path, ",", len(header[1]), pick, lambda k: header[1][k] or header[2][k], rows)
    rows.finish()
    table_end(path, len(rows), last_bad, 3)
    return [OrientationStream(
            name=label, time=time, quat=quat, source=str(path), place=place, place_label="line", aliases=(s["id"],),
            info={"reader": "apdm", "time_source": "Time (us)", "sensor_id": s["id"],
                  **({"native": native} if native is not None else {})},
            time_origin_ns=int(table.origin) * 1000)
            for (label, s), (time, quat, place, native) in zip(sensors.items(), table.sinks.results())]


class _Table:
    """The rows of an export, a block at a time: time since the first row, each sensor's ``x y z w``."""

    def __init__(self, count: int, sinks) -> None:
        self.count, self.sinks = count, sinks
        self.origin: float | None = None  # the first row's Time (us)

    def consume(self, block: np.ndarray, lines: np.ndarray) -> None:
        if self.origin is None:
            self.origin = float(block[0, 0])
        time = (block[:, 0] - self.origin) * TIME_UNIT
        self.sinks.extend(time, [block[:, 4 * k + 1:4 * k + 5][:, [1, 2, 3, 0]] for k in range(self.count)], lines)
