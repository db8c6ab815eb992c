"""The command line imports only the module of the command being run (issue 30, part 3), and its
table of commands (``cli.common.COMMANDS``) agrees with the commands the modules declare."""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import replace

import pytest
import typer
import typer.core
from synthetic import synthetic_demonstration

from gesturecli import storage

from conftest import run_cli

#: Runs ``main`` on its arguments, then prints the command modules imported and the exit code.
_CODE = ("import sys\n"
         "from gesturecli.cli import main\n"
         "try:\n    main(sys.argv[1:])\n"
         "except SystemExit as done:\n    code = done.code\n"
         "print('|' + ','.join(sorted(m.rpartition('.')[2] for m in sys.modules "
         "if m.startswith('gesturecli.cli.cmd_'))) + f'|{code or 0}')\n")


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("lazy")
    demos = []
    for s in range(2):
        demos.append(d / f"wave-{s}.h5")
        storage.write_demonstration(replace(synthetic_demonstration(1, seed=s, n_samples=100), gesture="wave"),
                                    demos[-1])
    model = d / "wave.h5"
    assert run_cli("fit", demos[0], "-o", model, "--components", "2", "-q").returncode == 0
    return {"model": str(model), "demo": str(demos[1]), "out": str(d / "updated.h5")}


def _imported(*args: str) -> tuple[str, str]:
    """The command modules a fresh interpreter imports to run ``gesturecli ARGS``, and the exit code."""
    proc = subprocess.run([sys.executable, "-c", _CODE, *args], capture_output=True, text=True)
    _, modules, code = proc.stdout.rsplit("|", 2)
    return modules, code.strip()


@pytest.mark.parametrize("command", ["info", "update", "classify", "help", "version", "nothing", "unknown",
                                     "evaluate-help", "ingest-help"])
def test_only_the_command_run_has_its_module_imported(files, command):
    model, demo = files["model"], files["demo"]
    args, expected = {
        "info": (["info", model], ("cmd_model", "0")),
        "update": (["update", model, demo, "-q", "-o", files["out"]], ("cmd_model", "0")),
        "classify": (["classify", demo, model], ("cmd_model", "0")),
        "help": (["--help"], ("", "0")),  # every command's one-line help, from the table
        "version": (["--version"], ("", "0")),
        "nothing": ([], ("", "2")),  # the help, with the usage error's code as before
        "unknown": (["updat", model], ("", "2")),  # "Did you mean 'update'?" from the names alone
        "evaluate-help": (["evaluate", "--help"], ("cmd_evaluate", "0")),
        "ingest-help": (["ingest", "--help"], ("cmd_ingest", "0")),
    }[command]
    assert _imported(*args) == expected


def test_completion_imports_only_the_modules_of_the_commands_offered():
    env = {"_GESTURECLI_COMPLETE": "complete_bash", "COMP_WORDS": "gesturecli re", "COMP_CWORD": "1"}
    proc = subprocess.run([sys.executable, "-c", _CODE], capture_output=True, text=True, env=os.environ | env)
    offered, imported, code = proc.stdout.rsplit("|", 2)
    assert offered.split() == ["reproduce", "render"]
    assert (imported, code.strip()) == ("cmd_robot", "0")


def _declared() -> dict[str, tuple[str, object]]:
    """Every command the command modules declare on ``app``: name -> (its module, the click command),
    built by typer as it builds a group of all of them."""
    import importlib

    from gesturecli.cli.common import app

    for module in ("cmd_model", "cmd_robot", "cmd_ingest", "cmd_sampledata", "cmd_evaluate"):
        importlib.import_module(f"gesturecli.cli.{module}")
    built = {}
    for info in app.registered_commands:
        command = typer.main.get_command_from_info(info, pretty_exceptions_short=True, rich_markup_mode=None)
        built[command.name] = (info.callback.__module__, command)
    for info in app.registered_groups:
        modules = {c.callback.__module__ for c in info.typer_instance.registered_commands}
        assert len(modules) == 1, modules
        command = typer.main.get_group_from_info(info, pretty_exceptions_short=True, rich_markup_mode=None,
                                                 suggest_commands=True)
        built[command.name] = (modules.pop(), command)
    return built


def test_the_table_of_commands_agrees_with_their_declarations():
    """``COMMANDS`` names every declared command once, with the module that declares it and the
    one-line help the command shows; none is hidden (the help lists the table whole)."""
    from gesturecli.cli.common import COMMANDS

    declared = _declared()
    assert set(COMMANDS) == set(declared)
    for name, listed in COMMANDS.items():
        module, command = declared[name]
        assert module == f"gesturecli.cli.{listed.module}", name
        assert command.get_short_help_str(limit=10) == listed.summary, name  # never cut: short_help is set
        assert not command.hidden, name
    assert list(COMMANDS)[:6] == ["fit", "reproduce", "info", "update", "classify", "spot"]


@pytest.mark.parametrize("width", [50, 80, 200])
def test_the_help_lists_the_commands_as_typer_does_once_all_are_built(width):
    """The root's list of commands, from the table, is the one typer writes from the commands themselves."""
    from gesturecli.cli.common import COMMANDS, LazyGroup
    from gesturecli.cli.runtime import _command

    lazy = _command()
    assert isinstance(lazy, LazyGroup)
    ctx = typer.Context(lazy, info_name="gesturecli", terminal_width=width, max_content_width=width)
    ours = ctx.make_formatter()
    lazy.format_commands(ctx, ours)
    declared = _declared()
    eager = typer.core.TyperGroup(name="gesturecli", commands={name: declared[name][1] for name in COMMANDS})
    theirs = ctx.make_formatter()
    typer.core.TyperGroup.format_commands(eager, ctx, theirs)
    assert ours.getvalue() == theirs.getvalue()
    assert ours.getvalue().count("\n") >= len(COMMANDS) + 1


def test_the_group_builds_a_command_when_it_is_looked_up():
    """Its commands' names need no import; looking one up builds it once, its options bounded."""
    from gesturecli.cli.common import COMMANDS
    from gesturecli.cli.runtime import _command
    from gesturecli.errors import UsageError

    root = _command()
    ctx = typer.Context(root, info_name="gesturecli")
    assert root.list_commands(ctx) == list(COMMANDS) == list(root.commands.keys())
    assert "update" in root.commands and "updat" not in root.commands and root.get_command(ctx, "updat") is None
    update = root.get_command(ctx, "update")
    assert root.get_command(ctx, "update") is update and update.name == "update"
    seed = next(p for p in update.params if p.name == "seed")
    with pytest.raises(UsageError, match="--seed -1: must be between 0 and"):
        seed.callback(ctx, seed, -1)
    scored = root.get_command(ctx, "evaluate").commands["model"]  # a group's commands are bounded too
    floor = next(p for p in scored.params if p.name == "min_loglik")
    with pytest.raises(UsageError, match="--min-loglik nan: must be a finite number"):
        floor.callback(ctx, floor, float("nan"))
