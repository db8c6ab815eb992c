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
    check_input(path, what="")
    try:
        with open(path, "rb") as fh:
            for lineno, raw in enumerate(fh, start=1):
                if b"\x00" in raw:
                    raise InputError(f"{path}, line {lineno}: binary data (NUL byte); not a text export")
                try:
                    line = raw.decode("utf-8")
                except UnicodeDecodeError:
                    line = raw.decode("latin-1")
                if warn_open_end and not raw.endswith(b"\n") and line.strip():
                    warnings.warn(f"{path}, line {lineno}: the file ends without a line end (truncated "
                                  "file?); its last row may be cut short", stacklevel=2)
                yield lineno, line.rstrip("\r\n")
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc.strerror or exc}") from exc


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

    Readers parse one line at a time and convert, store or decimate the
    rows a block at a time, so memory holds one block of Python rows.
    """

    #: Rows of one block.
    SIZE = 1024

    def __init__(self, width: int, consume, size: int = SIZE) -> None:
        self.width, self.consume, self.size = width, consume, size
        self._rows: list = []
        self._lines: list[int] = []
        self.n = 0  # rows handed on

    def __len__(self) -> int:
        return self.n + len(self._rows)

    def append(self, row, lineno: int) -> None:
        """Add one row (``width`` floats) read on line ``lineno``."""
        self._rows.append(row)
        self._lines.append(lineno)
        if len(self._rows) >= self.size:
            self.flush()

    def finish(self) -> None:
        """Hand on the rows held, then let go of ``consume`` (often a method of the reader's table)."""
        self.flush()
        self.consume = None

    def flush(self) -> None:
        """Hand on the rows held."""
        if self._rows:
            rows = np.array(self._rows, dtype=float).reshape(-1, self.width)
            lines = np.array(self._lines, dtype=np.int64)
            self._rows, self._lines = [], []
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
