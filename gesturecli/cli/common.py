"""What the command modules share: the typer :data:`app`, its root options, the table of its
commands (:data:`COMMANDS`), and the helpers that print notes, check outputs before any work and
write text output.

No numerical code lives in the command line. Heavy modules (numpy, h5py and the rest) are
imported inside the commands, so ``gesturecli --help`` starts fast. The command modules are
imported only for the command being run (:class:`LazyGroup`): ``update`` imports ``cmd_model``
and none of the others.
"""

from __future__ import annotations

import functools
import importlib
import inspect
from collections.abc import Callable, Iterator, MutableMapping
from enum import Enum
from pathlib import Path
from typing import Annotated, Any, NamedTuple, Optional

import typer
import typer.main
from typer.core import TyperGroup

from gesturecli import __version__
from gesturecli.cli.limits import bound_options


class Listed(NamedTuple):
    """A command as ``gesturecli`` knows it before its module is imported."""

    module: str  #: the module of :mod:`gesturecli.cli` that declares it
    summary: str  #: its one-line help (its ``short_help``), as ``gesturecli --help`` lists it


#: The commands in the order ``gesturecli --help`` lists them, each with the module that declares
#: it and its one-line help, which its declaration takes from here (:func:`summary`).
COMMANDS: dict[str, Listed] = {
    "fit": Listed("cmd_model", "Fit a gesture model (PCA + GMM, K by BIC) on demonstrations."),
    "reproduce": Listed("cmd_robot", "Reproduce the gesture by GMR: joint angles and their spread."),
    "info": Listed("cmd_model", "Summarise a model: joints, latent space, K, BIC, history."),
    "update": Listed("cmd_model", "Refine a model with one new demonstration (paper 2.5)."),
    "classify": Listed("cmd_model", "Score a demonstration under each model (eq. 3), best first."),
    "spot": Listed("cmd_model", "Find where known gestures happen in a long recording."),
    "render": Listed("cmd_robot", "Play a gesture on a robot, headless, as an animation."),
    "robot": Listed("cmd_robot", "Show a robot's joints, their limits and the joint mapping."),
    "ingest": Listed("cmd_ingest", "Turn sensor or robot joint recordings into a demonstration."),
    "segment": Listed("cmd_ingest", "Cut a take into one demonstration per repetition."),
    "inspect": Listed("cmd_ingest", "Show what recordings hold: topics, streams, rates, calibration."),
    "plot": Listed("cmd_ingest", "Draw demonstrations' joint angles over time (PNG, SVG), a model's GMR over them."),
    "skeleton": Listed("cmd_ingest", "Show a skeleton: segments, sensors, joint-angle mapping."),
    "sample-data": Listed("cmd_sampledata", "Simulate ten referee signals (motion sensors, kinesthetic)."),
    "evaluate": Listed("cmd_evaluate", "Log-likelihood tables and figures of the paper (3.3)."),
}


def summary(name: str) -> str:
    """The one-line help of the command ``name`` (:data:`COMMANDS`), for its declaration."""
    return COMMANDS[name].summary


class LazyGroup(TyperGroup):
    """The ``gesturecli`` group: its commands are imported and built when first looked up.

    Its ``commands`` (:class:`_LazyCommands`) name every command of :data:`COMMANDS` without
    importing any; running one imports its module alone, and the help lists them all from the
    table. Everything else (parsing, errors, "Did you mean", shell completion) is typer's.
    """

    def __init__(self, **attrs: Any) -> None:
        super().__init__(**attrs)
        self.commands = _LazyCommands(self.commands)

    def list_commands(self, ctx) -> list[str]:  # noqa: ARG002 - click's signature
        """The names, in :data:`COMMANDS` order, without building a command."""
        return list(self.commands)

    def format_commands(self, ctx, formatter) -> None:  # noqa: ARG002 - click's signature
        """The help's list of commands, from :data:`COMMANDS` (no command module imported)."""
        with formatter.section("Commands"):
            formatter.write_dl([(name, listed.summary) for name, listed in COMMANDS.items()])


class _LazyCommands(MutableMapping):
    """The commands of :class:`LazyGroup` by name: every name of :data:`COMMANDS`, each command
    built (its module imported) and its numeric options bounded (:func:`~gesturecli.cli.limits.bound_options`)
    when it is first looked up."""

    def __init__(self, built: dict) -> None:
        self._built = dict(built)  # what typer built already: the commands of imported modules
        self._bounded: set[str] = set()

    def __getitem__(self, name: str):
        if name not in self._built:
            if name not in COMMANDS:
                raise KeyError(name)
            self._built[name] = _build(name)
        command = self._built[name]
        if name not in self._bounded:
            bound_options(command, name)
            self._bounded.add(name)
        return command

    def __contains__(self, name: object) -> bool:
        return name in COMMANDS or name in self._built

    def __iter__(self) -> Iterator[str]:
        yield from COMMANDS
        yield from (name for name in self._built if name not in COMMANDS)

    def __len__(self) -> int:
        return len(COMMANDS) + sum(name not in COMMANDS for name in self._built)

    def __setitem__(self, name: str, command) -> None:
        self._built[name] = command
        self._bounded.discard(name)

    def __delitem__(self, name: str) -> None:
        del self._built[name]


def _build(name: str):
    """The click command ``name`` of :data:`app`, its module (:data:`COMMANDS`) imported first.

    Built by the functions with which ``typer.main.get_command`` builds a group's commands, with
    :data:`app`'s settings, so that it is the command typer would have put in the whole tree.
    """
    importlib.import_module(f"gesturecli.cli.{COMMANDS[name].module}")
    for info in app.registered_commands:
        if (info.name or typer.main.get_command_name(info.callback.__name__)) == name:
            return typer.main.get_command_from_info(
                info, pretty_exceptions_short=app.pretty_exceptions_short, rich_markup_mode=app.rich_markup_mode)
    for info in app.registered_groups:
        if info.name == name:
            return typer.main.get_group_from_info(
                info, pretty_exceptions_short=app.pretty_exceptions_short, rich_markup_mode=app.rich_markup_mode,
                suggest_commands=app.suggest_commands)
    raise LookupError(f"gesturecli.cli.{COMMANDS[name].module} declares no command {name!r} (COMMANDS)")


app = typer.Typer(
    name="gesturecli",
    help=(
        "Teach a humanoid robot gestures from demonstrations and keep learning from new ones "
        "without keeping the old data (Calinon & Billard, HRI 2007).\n\n"
        "Typical session: gesturecli fit demo1.h5 -o wave.h5; "
        "gesturecli update wave.h5 demo2.h5 --method direct; "
        "gesturecli reproduce wave.h5 -o wave.csv"
    ),
    cls=LazyGroup,
    no_args_is_help=True,
    add_completion=True,
    rich_markup_mode=None,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _version_callback(value: bool) -> None:
    if value:
        typer.echo(f"gesturecli {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option("--version", callback=_version_callback, is_eager=True,
                     help="Print the version and exit."),
    ] = False,
) -> None:
    """Root options."""


def option_group(placeholder: str, options: dict[str, tuple[Any, Any]]) -> Callable:
    """A decorator: options declared once, shared by several commands.

    The command declares one parameter named ``placeholder`` where the options go; typer sees
    the options in its place (it reads a command's options from ``inspect.signature``, which
    gives the ``__signature__`` set here), and the command receives them as one dict.

    Parameters
    ----------
    placeholder : str
        The command's parameter that stands for the group.
    options : dict
        Parameter name -> (its ``Annotated[type, typer.Option(...)]`` declaration, its default),
        in the order of ``--help``.
    """
    group = [inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, annotation=declared, default=default)
             for name, (declared, default) in options.items()]

    def decorate(command: Callable) -> Callable:
        signature = inspect.signature(command, eval_str=True)
        params = []
        for param in signature.parameters.values():
            if param.name != placeholder:
                params.append(param.replace(kind=inspect.Parameter.KEYWORD_ONLY))
            else:
                params.extend(group)

        @functools.wraps(command)
        def run(**kwargs):
            kwargs[placeholder] = {name: kwargs.pop(name) for name in options}
            return command(**kwargs)

        run.__signature__ = signature.replace(parameters=params)
        run.__annotations__ = {p.name: p.annotation for p in params} | {"return": signature.return_annotation}
        return run

    return decorate


def note(msg: str, quiet: bool = False) -> None:
    """Print a note on stderr; "wrote ..." and "updated ..." wait until the outputs are committed.

    Control characters (from a file or joint name) are escaped (:func:`one_line`)."""
    if quiet:
        return
    msg = "\n".join(one_line(line) for line in msg.split("\n"))
    if msg.startswith(("wrote ", "updated ")):
        from gesturecli import fileio

        if fileio.after_commit(lambda: typer.echo(msg, err=True)):
            return
    typer.echo(msg, err=True)


def check_output(path: Path, *inputs: Optional[Path], text: bool = False, folder: bool = False,
                 option: str = "-o") -> None:
    """Refuse early, before any work, an output that could not or must not be written.

    ``inputs`` are the command's inputs: an output that is one of them is refused. ``text``
    accepts ``-`` (standard output); ``folder`` an output folder; ``option`` names the output in
    the messages (see :func:`gesturecli.fileio.check_output`).
    """
    from gesturecli import fileio

    fileio.check_output(path, [p for p in inputs if p is not None], text=text, folder=folder, option=option)


def check_input(path: Path, what: str, folder_ok: bool = False) -> None:
    """Refuse early an input that is missing, unreadable or not a regular file (or folder, with
    ``folder_ok``): exit 3."""
    from gesturecli import fileio

    fileio.check_input(path, what, folder_ok=folder_ok)


def given_options(**options) -> dict:
    """The options the user gave (not None), so the library's defaults apply to the others."""
    return {k: v for k, v in options.items() if v is not None}


def parse_components(text: str) -> Optional[int]:
    """``--components``: None for 'auto' (BIC), else the integer K."""
    from gesturecli.errors import UsageError

    if text == "auto":
        return None
    try:
        return int(text)  # its range: FitSettings (n_components)
    except ValueError:
        raise UsageError(f"--components must be 'auto' or an integer, got {text!r}") from None


class CovarianceKind(str, Enum):
    paper = "paper"
    exact = "exact"


class Ros2Storage(str, Enum):
    mcap = "mcap"
    sqlite3 = "sqlite3"


class Method(str, Enum):
    direct = "direct"
    generative = "generative"


class Alignment(str, Enum):
    none = "none"
    dtw = "dtw"


ALIGN_HELP = ("Time alignment of a demonstration to the model: 'dtw' (dynamic time warping to its "
               "reproduction) or 'none' (linear resampling only)")


def emit(text: str, output: Optional[Path] = None, quiet: bool = False) -> None:
    """Write command output to a file (atomically, with the command's other outputs) or to stdout (None, ``-``)."""
    from gesturecli import fileio

    fileio.write_text(fileio.STDOUT if output is None else output, text)
    if output is not None and not fileio.is_stdout(output):
        note(f"wrote {output}", quiet)


def one_line(message: object) -> str:
    """A message as one printable line: control characters (from a file's bytes) escaped.

    An error or warning may quote text read from a damaged file; a raw control character would
    break the one-line ``error: ...`` rule (``\\x1e`` is a line break to ``str.splitlines``) or
    drive the user's terminal.
    """
    text = str(message)
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)

