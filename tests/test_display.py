"""The output layer: plain tables for pipes and files, rich ones at a terminal (gesturecli.display)."""

from __future__ import annotations

import io
import sys

import pytest

from gesturecli import display
from gesturecli.display import Table


def _table() -> Table:
    return Table("scores", ["model", "L", "note"], align="lrl",
                 rows=[["a-very-long-model-name-that-a-terminal-would-cut.h5", "-3.562", "best"],
                       ["b.h5", "-12.104", ""]])


def test_plain_table_aligns_columns_and_cuts_nothing():
    text = display.to_plain([_table()])
    lines = text.splitlines()
    assert lines[0] == "scores"
    assert lines[1:] == [
        "model                                                      L  note",
        "a-very-long-model-name-that-a-terminal-would-cut.h5   -3.562  best",
        "b.h5                                                 -12.104",
    ]
    assert text.endswith("\n")


def test_plain_table_default_alignment_and_cells():
    """The default alignment is the first column left, the others right; cells as people read them."""
    t = Table("", ["k", "x", "ok"], rows=[["one", 1.23456, True], ["two", None, False]])
    assert t.alignment() == "lrr"
    assert display.to_plain([t]).splitlines() == ["k        x   ok", "one  1.235  yes", "two      -   no"]


def test_plain_text_shows_control_characters_harmlessly():
    """A joint name or path from a file cannot move the cursor or split a row."""
    t = Table("t\x1b[2J", ["name"], rows=[["a\nb\tc\x07"]])
    assert display.to_plain([t]).splitlines() == ["t?[2J", "name", "a b c?"]


@pytest.mark.parametrize("align", ["lr", "lrx", "LRR"])
def test_table_alignment_is_checked(align):
    with pytest.raises(ValueError, match="align"):
        Table("t", ["a", "b", "c"], rows=[], align=align)


def test_markdown_follows_the_alignment():
    md = display.to_markdown([_table()])
    assert "|---|---:|---|" in md


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


@pytest.mark.parametrize("tty", [False, True])
def test_print_blocks_plain_in_pipes_and_rich_at_a_terminal(monkeypatch, tty):
    out = _Terminal() if tty else io.StringIO()
    monkeypatch.setattr(sys, "stdout", out)
    monkeypatch.setenv("COLUMNS", "200")
    display.print_blocks(["first line [bold]not markup[/bold]", _table()])
    text = out.getvalue()
    assert "first line [bold]not markup[/bold]" in text  # neither parsed as markup nor dropped
    assert ("┃" in text) is tty  # boxes only at a terminal
    assert "-12.104" in text and "a-very-long-model-name-that-a-terminal-would-cut.h5" in text
    if not tty:
        assert text == "first line [bold]not markup[/bold]\n" + display.to_plain([_table()])
