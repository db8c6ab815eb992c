"""What the command modules share: the typer :data:`app`, its root options, and the helpers
that print notes, check outputs before any work and write text output.

No numerical code lives in the command line. Heavy modules (numpy, h5py and the rest) are
imported inside the commands, so ``gesturecli --help`` starts fast.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable
from enum import Enum
from pathlib import Path
from typing import Annotated, Any, Optional

import typer

from gesturecli import __version__

app = typer.Typer(
    name="gesturecli",
    help=(
        "Teach a humanoid robot gestures from demonstrations and keep learning from new ones "
        "without keeping the old data (Calinon & Billard, HRI 2007).\n\n"
        "Typical session: gesturecli fit demo1.h5 -o wave.h5; "
        "gesturecli update wave.h5 demo2.h5 --method direct; "
        "gesturecli reproduce wave.h5 -o wave.csv"
    ),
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


def check_output(path: Path, *inputs: Optional[Path], text: bool = False, folder: bool = False) -> None:
    """Refuse early, before any work, an output that could not or must not be written.

    ``inputs`` are the command's inputs: an output that is one of them is refused. ``text``
    accepts ``-`` (standard output); ``folder`` an output folder (see :func:`gesturecli.fileio.check_output`).
    """
    from gesturecli import fileio

    fileio.check_output(path, [p for p in inputs if p is not None], text=text, folder=folder)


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

