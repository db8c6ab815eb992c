"""Every command's --help is readable at 80 columns (issue 12, part 5), and shell completion exists."""

from __future__ import annotations

import pytest
import typer

from gesturecli.cli import app

from conftest import run_cli


def _commands(group, path: tuple[str, ...] = ()):
    yield path, group
    if hasattr(group, "commands"):
        for name, cmd in group.commands.items():
            yield from _commands(cmd, (*path, name))


COMMANDS = list(_commands(typer.main.get_command(app)))


def test_every_command_is_listed():
    names = {" ".join(p) for p, _ in COMMANDS}
    assert {"", "fit", "update", "reproduce", "render", "robot", "ingest", "evaluate protocol"} <= names


@pytest.mark.parametrize("path,cmd", COMMANDS, ids=[" ".join(p) or "gesturecli" for p, _ in COMMANDS])
def test_help_fits_80_columns_without_cut_words(path, cmd):
    proc = run_cli(*path, "--help", env={"COLUMNS": "80", "TERM": "dumb"})
    assert proc.returncode == 0, proc.stderr
    text = proc.stdout
    lines = text.splitlines()
    assert max(len(ln) for ln in lines) <= 80, [ln for ln in lines if len(ln) > 80]
    assert "…" not in text
    tokens = set(text.split())
    stripped = {t.strip(".,;:()[]'\"") for t in tokens}
    for param in cmd.params:
        for opt in getattr(param, "opts", []) + getattr(param, "secondary_opts", []):
            if opt.startswith("-"):
                assert opt in stripped or f"{opt}," in tokens, (opt, text)
        for word in (getattr(param, "help", None) or "").split():
            assert word in tokens, (word, param.name)
    # the command's own help paragraph too (its words whole, wherever the lines break)
    for word in (cmd.help or "").split():
        assert word in tokens, word
    # a group lists its commands with whole summaries, not cut with "..."
    for sub in getattr(cmd, "commands", {}).values():
        summary = sub.get_short_help_str(limit=200)
        assert not summary.endswith("..."), (sub.name, summary)
        assert " ".join(summary.split()) in " ".join(text.split()), (sub.name, summary)


def test_completion_options_are_offered():
    proc = run_cli("--help")
    assert "--install-completion" in proc.stdout and "--show-completion" in proc.stdout
    # what the installed bash script asks the program: the commands starting with "re"
    proc = run_cli(env={"_GESTURECLI_COMPLETE": "complete_bash", "COMP_WORDS": "gesturecli re",
                        "COMP_CWORD": "1"})
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["reproduce", "render"]
    proc = run_cli(env={"_GESTURECLI_COMPLETE": "complete_bash",
                        "COMP_WORDS": "gesturecli reproduce m.h5 --ros2", "COMP_CWORD": "3"})
    assert proc.stdout.split() == ["--ros2-storage"]


def test_the_options_of_a_reproduction_are_declared_once_for_reproduce_and_render():
    """``cmd_robot._READY_OPTIONS`` (cli.common.option_group): both commands offer every option of
    the group, in the group's order and just before --quiet, and a command receives the values given."""
    from gesturecli.cli import cmd_robot
    from gesturecli.cli.common import option_group

    commands = dict((p[0], c) for p, c in COMMANDS if len(p) == 1)
    for name in ("reproduce", "render"):
        names = [p.name for p in commands[name].params]
        group = list(cmd_robot._READY_OPTIONS)
        at = names.index("start")
        assert names[at:at + len(group)] == group and names[at + len(group)] == "quiet", names
        assert "ready_given" not in names

    seen = {}
    group = option_group("given", {"tolerance": (cmd_robot._ToleranceOption, "0"), "via": (cmd_robot._ViaOption, None)})
    demo = typer.Typer()

    @demo.command()
    @group
    def cmd(x: int = 1, given: dict = None):
        seen.update(x=x, given=given)

    from typer.testing import CliRunner

    result = CliRunner().invoke(demo, ["--x", "3", "--via", "1s:a=1", "--via", "50%:b=2"])
    assert result.exit_code == 0, result.output
    assert seen == {"x": 3, "given": {"tolerance": "0", "via": ["1s:a=1", "50%:b=2"]}}
