"""Result tables as text: terminal (rich), CSV, Markdown and JSON.

A :class:`Table` is a title, column names and rows of plain cells (str,
int, float, bool or None). This module only formats; the results modules
build the tables and the command line writes the text. Floats keep full
precision in CSV and JSON (they parse back to the same value) and three
decimals for people (terminal and Markdown).
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field
from typing import Any

#: Output formats of the evaluation commands.
FORMATS = ("table", "csv", "json", "markdown")

Cell = Any  # str | int | float | bool | None


@dataclass
class Table:
    """A titled table of plain cells.

    Attributes
    ----------
    title : str
    columns : list of str
    rows : list of list
        Each row has ``len(columns)`` cells.
    note : str
        A line printed under the table (units, conventions), may be empty.
    """

    title: str
    columns: list[str]
    rows: list[list[Cell]] = field(default_factory=list)
    note: str = ""

    def __post_init__(self) -> None:
        for i, row in enumerate(self.rows):
            if len(row) != len(self.columns):
                raise ValueError(f"row {i} of table {self.title!r} has {len(row)} cells "
                                 f"for {len(self.columns)} columns")


def human_cell(value: Cell, decimals: int = 3) -> str:
    """A cell as people read it: floats to ``decimals`` places, booleans yes/no, None as '-'."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else f"{value:.{decimals}f}"
    return str(value)


def machine_cell(value: Cell) -> str:
    """A cell for CSV: floats in full precision (``repr``), booleans true/false, None empty."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def to_csv(table: Table) -> str:
    """One table as CSV text: a header line then one line per row (no title)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(table.columns)
    for row in table.rows:
        writer.writerow([machine_cell(v) for v in row])
    return buf.getvalue()


def _md_escape(text: str) -> str:
    return text.replace("|", "\\|")


def to_markdown(tables: list[Table], decimals: int = 3) -> str:
    """Tables as GitHub-flavoured Markdown, each under a ``###`` heading."""
    out = []
    for t in tables:
        out.append(f"### {t.title}\n")
        out.append("| " + " | ".join(_md_escape(c) for c in t.columns) + " |")
        out.append("|" + "|".join("---" if i == 0 else "---:" for i in range(len(t.columns))) + "|")
        for row in t.rows:
            out.append("| " + " | ".join(_md_escape(human_cell(v, decimals)) for v in row) + " |")
        if t.note:
            out.append(f"\n{t.note}")
        out.append("")
    return "\n".join(out)


def to_text(tables: list[Table], decimals: int = 3) -> str:
    """Tables drawn with rich for a terminal, as plain text (no colour codes)."""
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table as RichTable

    buf = io.StringIO()
    con = Console(file=buf, width=1000, no_color=True, highlight=False, soft_wrap=False,
                  color_system=None)
    for t in tables:
        con.print(escape(t.title))  # above the table, not wrapped to its width
        rt = RichTable()
        for i, c in enumerate(t.columns):
            rt.add_column(escape(c), justify="left" if i == 0 else "right")
        for row in t.rows:
            rt.add_row(*(escape(human_cell(v, decimals)) for v in row))
        con.print(rt)
        if t.note:
            con.print(escape(t.note))
        con.print()
    return "\n".join(line.rstrip() for line in buf.getvalue().splitlines()) + "\n"


def to_json(data: Any) -> str:
    """JSON text of plain data (dicts, lists, numbers, strings), indented, no NaN."""
    from gesturecli.fileio import json_text

    return json_text(data)


def render(tables: list[Table], fmt: str, *, data: Any = None, csv_table: Table | None = None) -> str:
    """Text of the results in one of :data:`FORMATS`.

    Parameters
    ----------
    tables : list of Table
        What ``table`` and ``markdown`` show.
    fmt : {"table", "csv", "json", "markdown"}
    data : any
        The JSON document (plain types), for ``json``.
    csv_table : Table, optional
        The one table ``csv`` writes; default the first of ``tables``.
    """
    if fmt == "table":
        return to_text(tables)
    if fmt == "markdown":
        return to_markdown(tables)
    if fmt == "csv":
        return to_csv(csv_table if csv_table is not None else tables[0])
    if fmt == "json":
        return to_json(data)
    raise ValueError(f"unknown format {fmt!r}, expected one of {', '.join(FORMATS)}")
