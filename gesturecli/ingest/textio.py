"""Shared pieces of the text-table readers (MT Manager exports, CSV): lines, separators, cells.

Every failure is an :class:`~gesturecli.errors.InputError` naming the file,
the line and, for a cell, the column.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from gesturecli.errors import InputError
from gesturecli.fileio import check_input

#: Cells read as "no value".
EMPTY_CELLS = frozenset({"", "nan", "NaN", "NAN", "-nan", "N/A", "n/a", "NA"})
SEPARATORS = ("\t", ";", ",", " ")
#: Lines read at a time (:func:`raw_blocks`): a block's bytes, text, cells and floats (about 0.8 KiB a
#: line of an MT Manager export) stay small beside what a reader keeps.
BLOCK_LINES = 64


def text_lines(path: Path, warn_open_end: bool = True) -> Iterator[tuple[int, str]]:
    """Yield ``(line_number, line)`` of a text file, 1-based, without line ends.

    A last line without a line end gets a warning once it is read: a file cut while written
    ends that way, and its last value may be cut short (``0.60`` for ``0.600199``). A reader
    whose format ends without a line end when whole (the Movella DOT app's exports) passes
    ``warn_open_end=False`` and checks the last row itself (:func:`cut_short`).

    Raises
    ------
    InputError
        On a missing file, a binary file (NUL byte or bytes that are not
        UTF-8 or Latin-1 text), naming the line.
    """
    for first, raws in raw_blocks(path):
        yield from decoded_lines(path, first, raws, warn_open_end, stacklevel=3)


def raw_blocks(path: Path, size: int = BLOCK_LINES) -> Iterator[tuple[int, list[bytes]]]:
    """Yield ``(first_line_number, lines)``: the file's lines as bytes with their line ends, ``size`` at a time.

    :func:`decoded_lines` turns a block into :func:`text_lines`'s lines; a reader may first try
    the block whole (:func:`float_block`).

    Raises
    ------
    InputError
        On a missing or unreadable file.
    """
    from itertools import islice

    check_input(path, what="")
    try:
        with open(path, "rb") as fh:
            first = 1
            while raws := list(islice(fh, size)):
                yield first, raws
                first += len(raws)
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc.strerror or exc}") from exc


def decoded_lines(path: Path, first: int, raws: list[bytes], warn_open_end: bool = True,
                  stacklevel: int = 2) -> Iterator[tuple[int, str]]:
    """The ``(line_number, line)`` of a block of :func:`raw_blocks`, as :func:`text_lines` yields them.

    Raises
    ------
    InputError
        On a NUL byte, naming the line.
    """
    for lineno, raw in enumerate(raws, start=first):
        if b"\x00" in raw:
            raise InputError(f"{path}, line {lineno}: binary data (NUL byte); not a text export")
        try:
            line = raw.decode("utf-8")
        except UnicodeDecodeError:
            line = raw.decode("latin-1")
        if warn_open_end and not raw.endswith(b"\n") and line.strip():
            warnings.warn(f"{path}, line {lineno}: the file ends without a line end (truncated "
                          "file?); its last row may be cut short", stacklevel=stacklevel)
        yield lineno, line.rstrip("\r\n")


def float_block(raws: list[bytes], sep: str, ncols: int, picker: CellPicker) -> np.ndarray | None:
    """A block of data lines read at once: shape (len(raws), width), or None to read it line by line.

    Taken at once only when every line is plain: UTF-8 without NUL bytes, ending in a line end
    (``\\n`` or ``\\r\\n``), ``ncols`` cells split by ``sep`` (not a space: its runs are cells),
    and each cell ``picker`` reads empty or one ``float`` reads, none the text ``-nan``. Those lines give
    the floats :func:`split_cells` and ``picker`` give them one at a time, bit for bit; any other
    block (a blank line, a short row, a bad cell, the file's open end) is None, for the
    line-by-line reading with its warnings and errors naming the line.

    Parameters
    ----------
    raws : list of bytes
        Lines with their line ends (:func:`raw_blocks`).
    sep : str
    ncols : int
    picker : CellPicker

    Returns
    -------
    ndarray, shape (n, len(picker.pick)), or None
    """
    data = b"".join(raws)
    if sep == " " or not data.endswith(b"\n") or b"\x00" in data:
        return None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        return None
    text = text.replace("\r\n", "\n") if "\r" in text else text
    if "\r" in text or "-nan" in text:
        return None
    lines = text.split("\n")
    lines.pop()  # after the last line end
    if len(lines) != len(raws) or sum(1 for line in lines if line.count(sep) != ncols - 1):
        return None
    cells = sep.join(lines).split(sep)
    n = len(lines)
    try:
        columns = [_float_column(cells[i::ncols]) if i >= 0 else np.full(n, np.nan) for i in picker.pick]
    except ValueError:
        return None
    return np.column_stack(columns) if columns else np.empty((n, 0))


def _float_column(cells: list[str]) -> np.ndarray:
    """One column's cells as :func:`to_float` reads them (empty cells NaN); ValueError on a bad cell."""
    try:
        return np.fromiter(map(float, cells), dtype=float, count=len(cells))
    except ValueError:  # empty cells (MT Manager leaves a column without values empty)
        return np.fromiter((math.nan if c.strip() in EMPTY_CELLS else float(c) for c in cells), dtype=float,
                           count=len(cells))


def ends_open(path: Path) -> bool:
    """Whether a file's last byte is not a line end (its last line may have been cut)."""
    try:
        with open(path, "rb") as fh:
            fh.seek(0, 2)
            if fh.tell() == 0:
                return False
            fh.seek(-1, 2)
            return fh.read(1) != b"\n"
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc.strerror or exc}") from None


def decimals(cells: list[str]) -> tuple[int, ...]:
    """Digits after the decimal point of each cell (-1 without a point): a row's printed shape."""
    return tuple(len(c.strip()) - c.strip().index(".") - 1 if "." in c else -1 for c in cells)


def cut_short(last: list[str], before: list[str]) -> bool:
    """Whether a file's last row, read without a line end, looks cut inside a number.

    Exporters that print every value with a fixed number of decimals (the DOT app: 6) print
    the last row as the one before it; a row cut while written has fewer digits in its last
    cells. A cut inside an integer cell, or at a cell's end, cannot be told from a whole row.
    """
    return decimals(last) != decimals(before)


def detect_separator(header: str) -> str:
    """The cell separator of a header line: tab, then semicolon, comma, space."""
    for sep in SEPARATORS:
        if sep in header:
            return sep
    return ","


def split_cells(line: str, sep: str, ncols: int) -> list[str] | None:
    """Cells of a data line, or None if their number does not match ``ncols``.

    A trailing separator (one extra empty cell) is accepted. With a space
    separator, runs of spaces are read as empty cells first (MT Manager writes
    one space per empty cell) and as a single separator if that does not fit.
    """
    cells = line.split(sep)
    if len(cells) == ncols + 1 and cells[-1].strip() == "":
        cells = cells[:-1]
    if len(cells) == ncols:
        return cells
    if sep == " ":
        cells = line.split()
        if len(cells) == ncols:
            return cells
    return None


def to_float(cell: str, path: Path, lineno: int, column: str) -> float:
    """A cell as a float; empty and NaN cells are NaN.

    Raises
    ------
    InputError
        ``FILE, line N, column C: 'x' is not a number``.
    """
    cell = cell.strip()
    if cell in EMPTY_CELLS:
        return math.nan
    try:
        return float(cell)
    except ValueError:
        raise InputError(f"{path}, line {lineno}, column {column}: {cell[:40]!r} is not a number") from None


class CellPicker:
    """The cells ``pick`` of a row as floats, as :func:`to_float` reads them; index -1 is a missing cell (NaN).

    A row is read by one ``float`` per cell through :func:`operator.itemgetter`, with no Python
    call per cell. A row with a cell ``float`` cannot read (an empty cell, ``N/A``, a word) or
    holding the text ``-nan`` (``float`` gives it a sign bit, :func:`to_float` a plain NaN) is read
    again cell by cell by :func:`to_float`, which reads the empty cells as NaN and names the line and
    the column of a bad one: the same floats, bit for bit, and the same errors.

    Parameters
    ----------
    pick : sequence of int
        The cells read, in order; -1 for a column the table does not have.
    names : sequence of str
        The column name of each cell read, for error messages.
    ncols : int
        Cells of a row.
    """

    def __init__(self, pick, names, ncols: int) -> None:
        from operator import itemgetter

        self.pick, self.names = list(pick), list(names)
        self.missing = any(i < 0 for i in self.pick)
        fast = [i if i >= 0 else ncols for i in self.pick]  # a missing column reads a "nan" put after the row
        self.get = itemgetter(*fast) if len(fast) > 1 else (lambda cells: (cells[fast[0]],))

    def __call__(self, cells: list[str], line: str, path: Path, lineno: int) -> list[float]:
        """The floats of one row's ``cells`` (split from ``line``, read on line ``lineno`` of ``path``)."""
        if "-nan" not in line:
            try:
                return list(map(float, self.get(cells + ["nan"] if self.missing else cells)))
            except ValueError:
                pass
        return [to_float(cells[i], path, lineno, self.names[k]) if i >= 0 else math.nan
                for k, i in enumerate(self.pick)]


def count_lines(path: Path) -> int:
    """Lines of a text file (its line ends, plus one), read in blocks: the most rows it may hold."""
    n = 1
    try:
        with open(path, "rb") as fh:
            while block := fh.read(1 << 16):
                n += block.count(b"\n")
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc.strerror or exc}") from exc
    return n


def data_rows(lines: Iterator[tuple[int, str]], path: Path, sep: str, ncols: int, pick: list[int],
              column, blocks: RowBlocks) -> int | None:
    """Read the data rows of a table into ``blocks``: the cells ``pick`` of each row, as floats.

    Blank lines are skipped. A row of the wrong number of cells is taken for a cut-off end: it is
    kept out, and an error if more rows follow it.

    Parameters
    ----------
    lines : iterator of (int, str)
        The rest of :func:`text_lines` after the header.
    sep : str
    ncols : int
        Cells of a row.
    pick : list of int
        The cells read, in the order ``blocks`` takes them.
    column : callable
        ``column(k)``: the name of cell ``k`` for error messages.
    blocks : RowBlocks

    Returns
    -------
    int or None
        The line number of a short last row (for :func:`table_end`), or None.

    Raises
    ------
    InputError
        A short row followed by more rows, or a cell that is not a number (naming line and column).
    """
    short: int | None = None
    for lineno, line in lines:
        if not line.strip():
            continue
        if short is not None:
            raise InputError(f"{path}, line {short}: wrong number of cells for the {ncols} columns")
        cells = split_cells(line, sep, ncols)
        if cells is None:
            short = lineno
            continue
        blocks.append([to_float(cells[k], path, lineno, column(k)) for k in pick], lineno)
    return short


class RowBlocks:
    """Rows of a text table handed on in blocks: ``consume(rows (k, width), lines (k,))``.

    Readers parse one line at a time (:meth:`append`) or a block of lines at once
    (:meth:`extend`, :func:`float_block`) and convert, store or decimate the rows a block
    at a time, so memory holds one block of rows.
    """

    #: Rows of one block.
    SIZE = 1024

    def __init__(self, width: int, consume, size: int = SIZE) -> None:
        self.width, self.consume, self.size = width, consume, size
        self._rows: list = []
        self._lines: list[int] = []
        self._parts: list[tuple[np.ndarray, np.ndarray]] = []  # rows held as arrays, and their lines
        self._held = 0  # rows in _parts
        self.n = 0  # rows handed on

    def __len__(self) -> int:
        return self.n + self._held + len(self._rows)

    def append(self, row, lineno: int) -> None:
        """Add one row (``width`` floats) read on line ``lineno``."""
        self._rows.append(row)
        self._lines.append(lineno)
        if self._pending() >= self.size:
            self.flush()

    def extend(self, rows: np.ndarray, lines: np.ndarray) -> None:
        """Add rows read at once, shape (k, width), and their line numbers (k,): handed on in the
        blocks :meth:`append` would hand them on in."""
        while rows.shape[0]:
            take = self.size - self._pending()
            self._seal()
            self._parts.append((rows[:take], lines[:take]))
            self._held += rows[:take].shape[0]
            rows, lines = rows[take:], lines[take:]
            if self._pending() >= self.size:
                self.flush()

    def _pending(self) -> int:
        """Rows held, not handed on yet."""
        return self._held + len(self._rows)

    def _seal(self) -> None:
        """The rows appended one at a time, as one array part."""
        if self._rows:
            self._parts.append((np.array(self._rows, dtype=float).reshape(-1, self.width),
                                np.array(self._lines, dtype=np.int64)))
            self._held += len(self._rows)
            self._rows, self._lines = [], []

    def finish(self) -> None:
        """Hand on the rows held, then let go of ``consume`` (often a method of the reader's table)."""
        self.flush()
        self.consume = None

    def flush(self) -> None:
        """Hand on the rows held."""
        self._seal()
        if self._parts:
            parts, self._parts, self._held = self._parts, [], 0
            rows = parts[0][0] if len(parts) == 1 else np.concatenate([p[0] for p in parts])
            lines = parts[0][1] if len(parts) == 1 else np.concatenate([p[1] for p in parts])
            del parts  # the pieces, let go of before ``consume`` grows its arrays
            self.n += rows.shape[0]
            self.consume(rows, lines)


def table_end(path: Path, count: int, incomplete_line: int | None, header_line: int) -> None:
    """The checks that end every table reader, on ``count`` rows read.

    A short row at the very end (a file cut while written) is dropped with a
    warning; no row at all is an error.
    """
    if incomplete_line is not None:
        warnings.warn(f"{path}, line {incomplete_line}: incomplete last row dropped (truncated file?)",
                      stacklevel=4)
    if count == 0:
        raise InputError(f"{path}: column header on line {header_line} but no data rows")


def table_rows(path: Path, rows, incomplete_line: int | None, header_line: int) -> np.ndarray:
    """The rows read from a text table, after :func:`table_end`'s checks.

    Parameters
    ----------
    path : Path
    rows : GrowingArray
        The rows read.
    incomplete_line : int or None
        Line number of a short last row, if any.
    header_line : int
        Line number of the column header.

    Returns
    -------
    ndarray, shape (n, ncols)
    """
    table_end(path, len(rows), incomplete_line, header_line)
    return rows.array()
