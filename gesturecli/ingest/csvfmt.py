"""CSV recordings: per-segment orientations, and joint angles of kinesthetic logs.

Orientation CSV (``docs/ingest.md``): a time column, then for each sensor or
segment a group of columns named ``<prefix><sep><component>`` where ``sep``
is ``.``, ``_``, ``/``, ``:``, ``-`` or a space and the components are one of

* ``qw qx qy qz`` (any order) or ``q0 q1 q2 q3`` (scalar first): a quaternion;
* ``r11 r12 ... r33``: the rotation matrix, element of row i, column j;
* ``Orientation/Scalar``, ``Orientation/X``, ``/Y``, ``/Z``: APDM exports.

Joint CSV: a time column then one column per joint (radians; a comment line
``# units: deg`` switches to degrees). Empty or NaN cells are missing values;
a column with none is a joint that was not recorded.

The time column is the first column named ``time``, ``t``, ``time_s``,
``timestamp`` (seconds), ``time_ms`` (milliseconds), ``time_us`` or
``time_ns``. Lines starting with ``#`` are comments; a preamble before the
header (``Sample Rate:,128,Hz``) and a units row after it are skipped.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from gesturecli.errors import InputError
from gesturecli.fileio import read_comment
from gesturecli.ingest.streams import JointStream, OrientationStream
from gesturecli.ingest.textio import (
    RowBlocks,
    count_lines,
    detect_separator,
    split_cells,
    table_end,
    text_lines,
    to_float,
)

TIME_UNITS = {"time": 1.0, "t": 1.0, "time_s": 1.0, "timestamp": 1.0, "time_ms": 1e-3,
              "time_us": 1e-6, "time_ns": 1e-9, "timestamp_ns": 1e-9}
_SEP = r"[._/:\- ]"
_QUAT_RE = re.compile(rf"^(?P<p>.+?){_SEP}(?P<c>q[wxyz0-3])$", re.IGNORECASE)
_MAT_RE = re.compile(rf"^(?P<p>.+?){_SEP}(?P<c>r[1-3][1-3])$", re.IGNORECASE)
_APDM_RE = re.compile(r"^(?P<p>.+?)/orientation/(?P<c>scalar|x|y|z)$", re.IGNORECASE)
#: component -> position in the scalar-last quaternion (x, y, z, w)
_QUAT_POS = {"qx": 0, "qy": 1, "qz": 2, "qw": 3, "q1": 0, "q2": 1, "q3": 2, "q0": 3,
             "x": 0, "y": 1, "z": 2, "scalar": 3}
_MAX_PREAMBLE = 30


def _table(path: Path, start) -> tuple[list[str], dict[str, str]]:
    """Read a table: at its header ``start(header)`` gives the :class:`~.textio.RowBlocks` its rows go to.

    Returns the header cells and the ``# key: value`` comments, once the rows
    are handed on and :func:`~.textio.table_end` has checked the end.
    """
    header: list[str] | None = None
    sep = ","
    comments: dict[str, str] = {}
    rows = None
    header_line = after_header = 0
    preamble = 0
    pending_short: int | None = None
    for lineno, line in text_lines(path):
        stripped = line.strip()
        if not stripped:
            continue
        if read_comment(stripped, comments):
            continue
        if header is None:
            sep = detect_separator(line)
            cells = [c.strip() for c in line.split(sep)]
            if cells and cells[0].lower() in TIME_UNITS:
                header = cells
                while header and header[-1] == "":
                    header.pop()
                header_line = lineno
                after_header = lineno + 1
                rows = start(header)
                continue
            preamble += 1
            if preamble > _MAX_PREAMBLE:
                break
            continue
        if pending_short is not None:
            raise InputError(f"{path}, line {pending_short}: wrong number of cells for the "
                             f"{len(header)} columns of line {header_line}")
        cells = split_cells(line, sep, len(header))
        if cells is None:
            pending_short = lineno
            continue
        if lineno == after_header and not _is_number(cells[0]):  # a units row after the header
            continue
        rows.append([to_float(c, path, lineno, header[k]) for k, c in enumerate(cells)], lineno)
    if header is None:
        raise InputError(f"{path}: no header line starting with a time column "
                         f"({', '.join(sorted(TIME_UNITS))})")
    rows.finish()
    table_end(path, len(rows), pending_short, header_line)
    return header, comments


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return cell.strip().lower() in ("", "nan")
    return True


def orientation_groups(header: list[str]) -> dict[str, dict[str, int]]:
    """Orientation column groups of a header: prefix -> {component: column index}."""
    groups: dict[str, dict[str, int]] = {}
    for i, name in enumerate(header):
        for rx, kind in ((_APDM_RE, "apdm"), (_QUAT_RE, "q"), (_MAT_RE, "r")):
            m = rx.match(name.strip())
            if m:
                comp = m.group("c").lower()
                groups.setdefault(m.group("p"), {})[f"{kind}:{comp}"] = i
                break
    return groups


def peek_header(path: Path) -> list[str] | None:
    """The header cells of a CSV file (the first line starting with a time column), or None."""
    for n, (_, line) in enumerate(text_lines(path)):
        stripped = line.strip()
        if n > _MAX_PREAMBLE:
            break
        if not stripped or stripped.startswith("#"):
            continue
        cells = [c.strip() for c in line.split(detect_separator(line))]
        if cells and cells[0].lower() in TIME_UNITS:
            return cells
    return None


def read_orientation_csv(path: str | Path, *, capacity: int | None = None) -> list[OrientationStream]:
    """Read a per-segment orientation CSV into one orientation stream per column prefix.

    The rows are converted a block at a time as they are read; with
    ``capacity`` each stream is decimated while read, as
    :func:`~.decimation.bound_stream` decimates it read whole.

    Parameters
    ----------
    path : str or Path
    capacity : int, optional
        Samples kept per stream (bounded decimation, ``--steps`` > 0); default all.

    Returns
    -------
    list of OrientationStream
        Named by column prefix; quaternions scalar-last, NaN where cells are
        missing; ``info["native"]`` when decimated.

    Raises
    ------
    InputError
        No time column, no orientation columns, an incomplete group (naming
        the prefix and what is missing), or a cell that is not a number.
    """
    from gesturecli.ingest.decimation import read_streamed

    path = Path(path)
    peek = peek_header(path)
    if peek is not None and not orientation_groups(peek):
        raise InputError(f"{path}: {_NO_ORIENTATION}")
    return read_streamed(lambda: _read_orientations(path, capacity), lambda: _read_orientations(path, None))


_NO_ORIENTATION = ("no orientation columns; expected <prefix>.qw/qx/qy/qz, <prefix>.q0..q3, "
                   "<prefix>.r11..r33 or <prefix>/Orientation/Scalar,X,Y,Z")


def _read_orientations(path: Path, capacity: int | None) -> list[OrientationStream]:
    """:func:`read_orientation_csv`: the groups found at the header, their rows converted block by block."""
    from gesturecli.ingest.decimation import StreamSinks

    state: dict = {}

    def start(header: list[str]) -> RowBlocks:
        scale = TIME_UNITS[header[0].lower()]
        specs, state["error"] = _group_specs(path, orientation_groups(header))
        sinks = state["sinks"] = StreamSinks(len(specs), capacity, count_lines(path))
        state["specs"] = specs

        def consume(rows: np.ndarray, lines: np.ndarray) -> None:
            if state["error"] is None:
                sinks.extend(rows[:, 0] * scale, [_group_quat(rows, kind, cols) for _, kind, cols in specs],
                             lines)
        return RowBlocks(len(header), consume)

    _table(path, start)
    if state["error"] is not None:
        raise InputError(state["error"])
    return [OrientationStream(name=prefix, time=time, quat=quat, source=str(path), place=place,
                              place_label="line", info={"reader": "csv", "orientation": kind,
                                                        **({"native": native} if native else {})})
            for (prefix, kind, _), (time, quat, place, native) in zip(state["specs"], state["sinks"].results())]


def _group_specs(path: Path, groups: dict) -> tuple[list[tuple[str, str, list[int]]], str | None]:
    """(prefix, kind, columns in reading order) of each orientation group, and the first error."""
    if not groups:
        return [], f"{path}: {_NO_ORIENTATION}"
    specs = []
    for prefix, comps in groups.items():
        kinds = {k.split(":")[0] for k in comps}
        if len(kinds) > 1:
            return specs, f"{path}: columns of '{prefix}' mix quaternion and matrix components"
        kind = kinds.pop()
        if kind == "r":
            need = [f"r:r{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)]
        elif kind == "apdm":
            need = ["apdm:scalar", "apdm:x", "apdm:y", "apdm:z"]
        else:
            first = next(iter(comps))[2:]
            need = [f"q:q{c}" for c in ("wxyz" if first[1] in "wxyz" else "0123")]
        missing = [n.split(":")[1] for n in need if n not in comps]
        if missing:
            return specs, f"{path}: orientation columns of '{prefix}' lack {missing} (line of the header)"
        if kind != "r":  # columns in x y z w order
            need = sorted(need, key=lambda n: _QUAT_POS[n.split(":")[1]])
        specs.append((prefix, kind, [comps[n] for n in need]))
    return specs, None


def _group_quat(rows: np.ndarray, kind: str, cols: list[int]) -> np.ndarray:
    """Scalar-last quaternions (k, 4) of one group's columns; invalid matrices are NaN rows."""
    block = rows[:, cols]
    if kind != "r":
        return block
    from scipy.spatial.transform import Rotation

    quat = np.full((block.shape[0], 4), np.nan)
    mats = block.reshape(-1, 3, 3)
    ok = np.all(np.isfinite(block), axis=1)
    det = np.linalg.det(np.where(ok[:, None, None], mats, np.eye(3)))
    ok &= np.abs(det - 1.0) < 0.1
    if ok.any():
        quat[ok] = Rotation.from_matrix(mats[ok]).as_quat()
    return quat


def read_joint_csv(path: str | Path) -> list[JointStream]:
    """Read a joint-angle CSV (kinesthetic log) into one joint stream per column.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    list of JointStream
        Radians (``# units: deg`` converts); columns without any value are
        left out (not recorded).

    Raises
    ------
    InputError
        No time column, no joint column, or a cell that is not a number.
    """
    path = Path(path)
    state: dict = {}

    def start(header: list[str]) -> RowBlocks:
        lines = count_lines(path)
        data = state["data"] = np.empty((len(header), lines))  # one row per column
        places = state["places"] = np.empty(lines, dtype=np.int64)

        def consume(rows: np.ndarray, numbers: np.ndarray) -> None:
            a = state["n"] = state.get("n", 0) + rows.shape[0]
            data[:, a - rows.shape[0]:a] = rows.T
            places[a - rows.shape[0]:a] = numbers
        return RowBlocks(len(header), consume)

    header, comments = _table(path, start)
    n = state.get("n", 0)
    data, places = state["data"][:, :n], state["places"][:n]
    scale = TIME_UNITS[header[0].lower()]
    units = comments.get("units", "rad").lower()
    if units not in ("rad", "radian", "radians", "deg", "degree", "degrees"):
        raise InputError(f"{path}: '# units: {units}' must be rad or deg")
    factor = np.pi / 180.0 if units.startswith("deg") else 1.0
    if len(header) < 2:
        raise InputError(f"{path}: no joint columns after '{header[0]}'")
    dup = sorted({h for h in header[1:] if header[1:].count(h) > 1})
    if dup:
        raise InputError(f"{path}: duplicate column name(s) {dup}")
    time = data[0]  # in place: the arrays returned are the rows of ``data``
    time *= scale
    if factor != 1.0:
        data[1:] *= factor
    return [JointStream(name=name, time=time, position=data[j], source=str(path),
                        place=places, place_label="line")
            for j, name in enumerate(header[1:], start=1) if np.any(np.isfinite(data[j]))]
