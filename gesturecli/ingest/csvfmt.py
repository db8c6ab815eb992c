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
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gesturecli.errors import InputError
from gesturecli.fileio import read_comment
from gesturecli.ingest import textio
from gesturecli.ingest.streams import JointStream, OrientationStream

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


def _table(path: Path, start) -> tuple[list[str], dict[str, str], dict[str, int], list[str] | None]:
    """Read a table: at its header ``start(header, line)`` gives the :class:`~.textio.RowBlocks` its rows go to.

    The one reader of ``time,<column>,...`` tables, for the recordings of this module and the
    demonstration CSV files of :mod:`gesturecli.storage` (through :func:`read_joint_table`).

    Returns
    -------
    header : list of str
        The header's cells (trailing empty ones dropped).
    comments : dict
        The ``# key: value`` comments, anywhere in the file.
    comment_lines : dict
        The line of each comment's key (the last, whose value is kept), for messages.
    units : list of str or None
        The units row just after the header (its first cell no number), None without one.

    Raises
    ------
    InputError
        No header with a time column in the first lines; a row with more cells than the
        header, or a short row followed by more rows (a short last row is dropped with a warning,
        :func:`~.textio.table_end`); a cell that is not a number; no data row. Each names the
        file and the line.
    """
    header: list[str] | None = None
    sep = ","
    comments: dict[str, str] = {}
    comment_lines: dict[str, int] = {}
    rows = units = first = None
    header_line = preamble = 0
    pending_short: tuple[int, int] | None = None  # (line, cells) of a short row
    for lineno, line in textio.text_lines(path):
        stripped = line.strip()
        if not stripped:
            continue
        if read_comment(stripped, comments):
            key = stripped.lstrip("#").partition(":")[0].strip().lower()  # read_comment's key, if any
            if key in comments:
                comment_lines[key] = lineno
            continue
        if header is None:
            first = first or (lineno, stripped)
            sep, header = _header(line)
            if header is not None:
                header_line, rows = lineno, start(header, lineno)
                continue
            preamble += 1
            if preamble > _MAX_PREAMBLE:
                break
            continue
        if pending_short is not None:
            raise InputError(_cells_error(path, *pending_short, len(header), header_line))
        cells = textio.split_cells(line, sep, len(header))
        if cells is None:
            pending_short = (lineno, _cell_count(line, sep))
            if pending_short[1] > len(header):  # longer than the header: never a file cut short
                raise InputError(_cells_error(path, *pending_short, len(header), header_line))
            continue
        if lineno == header_line + 1 and not _is_number(cells[0]):  # a units row after the header
            units = cells
            continue
        rows.append([textio.to_float(c, path, lineno, header[k]) for k, c in enumerate(cells)], lineno)
    if header is None:
        raise InputError(_no_header(path, first))
    rows.finish()
    textio.table_end(path, len(rows), pending_short and pending_short[0], header_line)
    return header, comments, comment_lines, units


def _header(line: str) -> tuple[str, list[str] | None]:
    """The separator of a line and its cells if it is a header (its first cell a time column)."""
    sep = textio.detect_separator(line)
    cells = [c.strip() for c in line.split(sep)]
    if not cells or cells[0].lower() not in TIME_UNITS:
        return sep, None
    while cells and cells[-1] == "":
        cells.pop()
    return sep, cells


def _cell_count(line: str, sep: str) -> int:
    """Cells of a data line (a trailing separator not counted; runs of spaces as one with ``" "``)."""
    cells = line.split() if sep == " " else line.split(sep)
    return len(cells) - (len(cells) > 1 and cells[-1].strip() == "")


def _cells_error(path: Path, lineno: int, count: int, ncols: int, header_line: int) -> str:
    return f"{path}, line {lineno}: {count} cells for {ncols} columns (the header, line {header_line})"


def _no_header(path: Path, first: tuple[int, str] | None) -> str:
    names = ", ".join(sorted(TIME_UNITS))
    where = f"line {first[0]} reads '{first[1][:60]}'" if first else "the file holds no line but comments"
    return (f"{path}: no header line starting with a time column ({names}): the first column must be "
            f"'time' (seconds) or another of those names; {where}")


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
    for n, (_, line) in enumerate(textio.text_lines(path)):
        stripped = line.strip()
        if n > _MAX_PREAMBLE:
            break
        if not stripped or stripped.startswith("#"):
            continue
        cells = [c.strip() for c in line.split(textio.detect_separator(line))]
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

    def start(header: list[str], _line: int) -> textio.RowBlocks:
        scale = TIME_UNITS[header[0].lower()]
        specs, state["error"] = _group_specs(path, orientation_groups(header))
        sinks = state["sinks"] = StreamSinks(len(specs), capacity, textio.count_lines(path))
        state["specs"] = specs

        def consume(rows: np.ndarray, lines: np.ndarray) -> None:
            if state["error"] is None:
                sinks.extend(rows[:, 0] * scale, [_group_quat(rows, kind, cols) for _, kind, cols in specs],
                             lines)
        return textio.RowBlocks(len(header), consume)

    _table(path, start)  # the units row, if any, says nothing of quaternions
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


@dataclass(frozen=True)
class JointTable:
    """A ``time,<joint>,...`` table in seconds and radians (:func:`read_joint_table`).

    Attributes
    ----------
    path : Path
    names : tuple of str, (J,)
        The columns after the time column, unique and named.
    data : ndarray, shape (J + 1, n)
        One row per column: ``data[0]`` the time (seconds), ``data[j]`` column ``names[j - 1]``
        (radians; NaN where a cell is empty).
    lines : ndarray of int64, shape (n,)
        The line of each sample in the file.
    comments : dict
        The ``# key: value`` comments but ``units`` (applied).
    comment_lines : dict
        The line of each comment's key.
    """

    path: Path
    names: tuple[str, ...]
    data: np.ndarray
    lines: np.ndarray
    comments: dict
    comment_lines: dict


#: Units of a joint column (``# units:`` or the units row) -> radians per unit.
ANGLE_UNITS = {"rad": 1.0, "radian": 1.0, "radians": 1.0,
               "deg": np.pi / 180.0, "degree": np.pi / 180.0, "degrees": np.pi / 180.0}
#: Units of the time column in a units row -> seconds per unit.
TIME_CELL_UNITS = {"s": 1.0, "sec": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}


def read_joint_table(path: str | Path) -> JointTable:
    """Read a ``time,<joint>,...`` CSV table: kinesthetic joint logs and gesturecli's demonstration CSVs.

    The one reader of both (:func:`read_joint_csv`, :func:`gesturecli.storage.read_demonstration`):
    the layout of :func:`_table` (comments anywhere, a short preamble, separators), the time
    column's unit from its name and the joints' from ``# units:`` (``rad`` when absent), or from a
    units row under the header, which must agree with both; ``docs/formats.md#csv``.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    JointTable

    Raises
    ------
    InputError
        What :func:`_table` refuses; no joint column, a column without a name, duplicate names;
        a unit that is no angle (or time) or that disagrees with another statement of it;
        each naming the file and the line.
    """
    path = Path(path)
    state: dict = {}

    def start(header: list[str], line: int) -> textio.RowBlocks:
        _check_joint_names(path, header, line)
        state["header_line"] = line
        lines = textio.count_lines(path)
        data = state["data"] = np.empty((len(header), lines))  # one row per column
        places = state["places"] = np.empty(lines, dtype=np.int64)

        def consume(rows: np.ndarray, numbers: np.ndarray) -> None:
            a = state["n"] = state.get("n", 0) + rows.shape[0]
            data[:, a - rows.shape[0]:a] = rows.T
            places[a - rows.shape[0]:a] = numbers
        return textio.RowBlocks(len(header), consume)

    header, comments, comment_lines, units = _table(path, start)
    n = state.get("n", 0)
    data, places = state["data"][:, :n], state["places"][:n]
    scales = _column_scales(path, header, comments.pop("units", None), comment_lines.get("units"), units,
                            state["header_line"])
    for j in np.flatnonzero(scales != 1.0):  # in place: x * 1.0 is x, so radians and seconds stay as read
        data[j] *= scales[j]
    return JointTable(path=path, names=tuple(header[1:]), data=data, lines=places, comments=comments,
                      comment_lines=comment_lines)


def _check_joint_names(path: Path, header: list[str], line: int) -> None:
    """The header of a joint table (line ``line``): joint columns after the time column, each named once."""
    if len(header) < 2:
        raise InputError(f"{path}, line {line}: no joint columns after '{header[0]}'")
    unnamed = [k + 1 for k, name in enumerate(header) if not name]
    if unnamed:
        raise InputError(f"{path}, line {line}: column(s) {unnamed} have no name")
    dup = sorted({h for h in header[1:] if header[1:].count(h) > 1})
    if dup:
        raise InputError(f"{path}, line {line}: duplicate column name(s) {dup}")


def _column_scales(path: Path, header: list[str], comment: str | None, comment_line: int | None,
                   units: list[str] | None, header_line: int) -> np.ndarray:
    """Seconds per unit of the time column, radians per unit of each joint column, shape (J + 1,).

    Never assumed but for the documented default (radians): ``# units:`` and the units row
    (line ``header_line + 1``) must name units gesturecli knows, the time cell agree with the time
    column's name and a joint's cell with ``# units:`` where both are given.
    """
    default = "rad" if comment is None else comment.lower()
    if default not in ANGLE_UNITS:
        raise InputError(f"{path}, line {comment_line}: '# units: {comment}' must be rad or deg")
    scales = np.full(len(header), ANGLE_UNITS[default])
    scales[0] = TIME_UNITS[header[0].lower()]
    where = f"{path}, line {header_line + 1}"
    for k, cell in enumerate(units or []):
        unit = cell.strip().lower()
        if not unit:
            continue
        table = TIME_CELL_UNITS if k == 0 else ANGLE_UNITS
        if unit not in table:
            what = "a time (s, ms, us, ns)" if k == 0 else "an angle (rad or deg)"
            raise InputError(f"{where}, column {header[k]}: unit {cell.strip()!r} is not {what}")
        if table[unit] != scales[k] and (k == 0 or comment is not None):
            said = f"its name '{header[0]}'" if k == 0 else f"'# units: {default}'"
            raise InputError(f"{where}, column {header[k]}: unit {cell.strip()!r} disagrees with {said}")
        scales[k] = table[unit]
    return scales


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
        What :func:`read_joint_table` refuses.
    """
    table = read_joint_table(path)
    time = table.data[0]  # the arrays returned are the rows of ``data``
    return [JointStream(name=name, time=time, position=table.data[j], source=str(table.path),
                        place=table.lines, place_label="line")
            for j, name in enumerate(table.names, start=1) if np.any(np.isfinite(table.data[j]))]
