"""OptiTrack Motive CSV exports (format 1.2x): one orientation stream per rigid body.

The layout Motive writes (format versions 1.2 to 1.24):

* line 1: ``Format Version,1.23,Take Name,...,Export Frame Rate,120.000000,...,Rotation
  Type,Quaternion,Length Units,Meters,Coordinate Space,Global``: key, value pairs;
* a blank line, then a ``Type`` row (``Rigid Body``, ``Rigid Body Marker``, ``Marker``, ``Bone``,
  ...), a ``Name`` row and an ``ID`` row (their label in the first or second cell), a quantity row
  (``Rotation``, ``Position``, ``Mean Marker Error``, ...) and the axis row
  (``Frame,Time (Seconds),X,Y,Z,W,X,Y,Z,...``);
* one row per frame; a body lost in a frame has empty cells there (a gap).

Each rigid body (and each skeleton bone in a ``Global`` export) with ``Rotation`` columns is an
orientation stream named by its ``Name`` (alias its ``ID``): the quaternion ``X Y Z W`` (scalar
last, the body in Motive's global frame), or, with ``Rotation Type`` an axis order (``XYZ``,
``ZXY``, ...), Euler angles in degrees turned about the body's moving axes in that order (the
columns are always ``X Y Z``). Time is the ``Time (Seconds)`` column. Positions are not used.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from gesturecli.errors import InputError
from gesturecli.ingest.sniff import looks_like_motive
from gesturecli.ingest.streams import GrowingArray, OrientationStream
from gesturecli.ingest.textio import RowBlocks, count_lines, data_rows, table_end, text_lines

#: Format versions read (Motive 1.10 to 3.x write 1.2 to 1.24).
VERSIONS = ("1.2", "1.21", "1.22", "1.23", "1.24")
#: Asset types whose ``Rotation`` columns are orientations.
BODY_TYPES = ("Rigid Body", "Bone")
EULER_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")
TIME_COLUMN = "Time (Seconds)"
#: Relative difference between the header's frame rate and the time column's that is warned about.
RATE_TOLERANCE = 0.02
_LABELS = ("Type", "Name", "ID")
_MAX_HEADER = 12


def header_fields(line: str) -> dict[str, str]:
    """The first line's ``key,value`` pairs (``Format Version`` -> ``1.23``, ...)."""
    cells = [c.strip() for c in line.lstrip("\ufeff").split(",")]
    return {k: v for k, v in zip(cells[::2], cells[1::2]) if k}


def read_motive(path: str | Path) -> list[OrientationStream]:
    """Read a Motive CSV export into one orientation stream per rigid body.

    Returns
    -------
    list of OrientationStream
        Named by the body's ``Name`` (alias its ``ID``); quaternions ``x y z w``, NaN in frames
        where the body was lost; time in seconds of the ``Time (Seconds)`` column; ``info``
        holds the header fields, the rotation type and the body's type.

    Raises
    ------
    InputError
        Another format version, a markers-only export (rigid bodies are needed), a missing
        ``Type``/``Name``/``quantity``/axis row, bones in a ``Local`` export, a bad cell (naming
        the line and column), a short row before the end.
    """
    path = Path(path)
    lines = text_lines(path)
    fields, rows = _header(path, lines)
    rotation = fields.get("Rotation Type", "Quaternion")
    bodies = _bodies(path, rows, rotation, fields.get("Coordinate Space", "Global"))
    axis_row, axis_line = rows["axis"]
    ncols = len(axis_row)
    pick = [1] + [k for b in bodies.values() for k in b["columns"]]
    most = count_lines(path)
    table, places = GrowingArray(len(pick), most), GrowingArray(1, most, dtype=np.int64)
    blocks = RowBlocks(len(pick), lambda r, n: (table.extend(r), places.extend(n[:, None])))
    short = data_rows(lines, path, ",", ncols, pick, lambda k: _column_name(rows, k), blocks)
    blocks.finish()
    table_end(path, len(blocks), short, axis_line)
    data, place = table.array(), places.array()[:, 0]
    _check_rate(path, data[:, 0], fields)
    out, at = [], 1
    for name, body in bodies.items():
        width = len(body["columns"])
        quat = _quaternions(data[:, at:at + width], rotation)
        at += width
        info = {"reader": "motive", "time_source": TIME_COLUMN, "fields": fields, "rotation": rotation,
                "body_type": body["type"], "body_id": body["id"]}
        out.append(OrientationStream(name=name, time=data[:, 0].copy(), quat=quat, source=str(path), place=place,
                                     place_label="line", aliases=(body["id"],) if body["id"] else (), info=info))
    return out


def _header(path: Path, lines) -> tuple[dict[str, str], dict]:
    """The first line's fields (version checked) and the labelled rows up to the axis row."""
    first = next(lines, None)
    if first is None or not looks_like_motive(first[1]):
        raise InputError(f"{path}, line 1: not an OptiTrack Motive CSV export (no 'Format Version,' line)")
    fields = header_fields(first[1])
    version = fields.get("Format Version", "")
    if version not in VERSIONS:
        raise InputError(f"{path}, line 1: Motive CSV format version {version or '(none)'}; the reader knows "
                         f"{', '.join(VERSIONS)} (export from Motive 2 or 3)")
    rows: dict = {}
    previous: tuple[list[str], int] | None = None
    for lineno, line in lines:
        cells = [c.strip() for c in line.split(",")]
        label = next((c for c in cells[:2] if c in _LABELS), None)
        if label:
            rows[label] = cells
        elif cells and cells[0] == "Frame":
            rows["axis"] = (cells, lineno)
            rows["quantity"] = previous[0] if previous else []
            return fields, rows
        elif any(cells):
            previous = (cells, lineno)
        if lineno > _MAX_HEADER:
            break
    raise InputError(f"{path}: no 'Frame,Time (Seconds),...' row in the first {_MAX_HEADER} lines "
                     "(export with the header rows on)")


def _bodies(path: Path, rows: dict, rotation: str, space: str) -> dict[str, dict]:
    """Body name -> ``type``, ``id`` and the indices of its rotation columns (``X Y Z W`` or ``X Y Z``)."""
    types, names, ids = (rows.get(k, []) for k in _LABELS)
    quantity, axes = rows["quantity"], rows["axis"][0]
    if not types or not names:
        raise InputError(f"{path}: no Type or Name row above the columns (export with the header rows on)")
    if TIME_COLUMN not in axes[:2]:
        raise InputError(f"{path}, line {rows['axis'][1]}: no '{TIME_COLUMN}' column")
    if rotation != "Quaternion" and rotation not in EULER_ORDERS:
        raise InputError(f"{path}, line 1: Rotation Type {rotation!r}; expected Quaternion or one of "
                         f"{', '.join(EULER_ORDERS)}")
    wanted = "XYZW" if rotation == "Quaternion" else "XYZ"
    found: dict[str, dict] = {}
    for k in range(2, min(len(types), len(names), len(quantity), len(axes))):
        if types[k] in BODY_TYPES and quantity[k] == "Rotation":
            body = found.setdefault(names[k], {"type": types[k], "id": ids[k] if k < len(ids) else "", "axes": {}})
            body["axes"][axes[k].upper()] = k
    if not found:
        _refuse_without_bodies(path, types, names)
    if space.lower() == "local" and any(b["type"] == "Bone" for b in found.values()):
        raise InputError(f"{path}, line 1: Coordinate Space Local: the bones' orientations are in their parent "
                         "bone's frame, not the global one; export with Coordinate Space Global")
    for name, body in found.items():
        missing = [a for a in wanted if a not in body["axes"]]
        if missing:
            raise InputError(f"{path}: {body['type']} {name}: no Rotation {', '.join(missing)} column for "
                             f"Rotation Type {rotation}")
        body["columns"] = [body["axes"][a] for a in wanted]
    return found


def _refuse_without_bodies(path: Path, types: list[str], names: list[str]) -> None:
    """The error of an export without rigid bodies: what it holds instead."""
    held = {}
    for t, n in zip(types[2:], names[2:]):
        if t:
            held.setdefault(t, []).append(n)
    what = "; ".join(f"{len(dict.fromkeys(v))} {t} ({', '.join(list(dict.fromkeys(v))[:4])})" for t, v in held.items())
    raise InputError(f"{path}: a Motive export without rigid bodies ({what or 'no assets'}): marker positions "
                     "give no orientations; ingest needs rigid bodies (one per body segment): export the take "
                     "with Rigid Bodies on (or Bones, with Coordinate Space Global)")


def column_names(path: str | Path) -> list[str]:
    """``Name Quantity Axis`` of every column of an export's header rows (for ``inspect``)."""
    _, rows = _header(Path(path), text_lines(Path(path)))
    return [_column_name(rows, k) for k in range(len(rows["axis"][0]))]


def _column_name(rows: dict, k: int) -> str:
    """``Name Quantity Axis`` of column ``k`` (for error messages)."""
    names, quantity, axes = rows.get("Name", []), rows["quantity"], rows["axis"][0]
    parts = [r[k] for r in ((names, quantity, axes) if k >= 2 else (axes,)) if k < len(r) and r[k]]
    return " ".join(parts) or str(k + 1)


def _quaternions(values: np.ndarray, rotation: str) -> np.ndarray:
    """Scalar-last quaternions (T, 4) of ``X Y Z W`` columns or degrees about the moving axes; NaN rows stay NaN."""
    from scipy.spatial.transform import Rotation

    if rotation == "Quaternion":
        return values.copy()
    quat = np.full((values.shape[0], 4), np.nan)
    ok = np.all(np.isfinite(values), axis=1)
    if ok.any():
        ordered = values[ok][:, ["XYZ".index(a) for a in rotation]]
        quat[ok] = Rotation.from_euler(rotation, ordered, degrees=True).as_quat()
    return quat


def _check_rate(path: Path, time: np.ndarray, fields: dict[str, str]) -> None:
    """Warn when the time column's rate and the header's ``Export Frame Rate`` differ."""
    from gesturecli.ingest.joint_angles import nominal_step

    try:
        stated = float(fields.get("Export Frame Rate", "nan"))
    except ValueError:
        return
    if time.size < 3 or not np.isfinite(stated) or stated <= 0:
        return
    step = nominal_step(time)
    measured = 1.0 / step if step > 0 else float("inf")
    if abs(measured / stated - 1.0) > RATE_TOLERANCE:
        warnings.warn(f"{path}: the Time (Seconds) column gives {measured:.5g} Hz but the header says Export Frame "
                      f"Rate {stated:g}; the time column is used", stacklevel=3)
