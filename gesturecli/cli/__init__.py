"""The ``gesturecli`` command line: parses options, calls the library, prints.

:data:`app` is the typer application and :func:`main` runs it (see :mod:`gesturecli.cli.runtime`).
The commands are declared one module per group: :mod:`~gesturecli.cli.cmd_model` (fit, info,
update, classify, spot), :mod:`~gesturecli.cli.cmd_robot` (reproduce, render, robot),
:mod:`~gesturecli.cli.cmd_evaluate` (evaluate), :mod:`~gesturecli.cli.cmd_ingest` (ingest,
segment, inspect, plot, skeleton) and :mod:`~gesturecli.cli.cmd_sampledata` (sample-data).
:data:`COMMANDS` names each command, its module and its one-line help: a command's module is
imported only when the command runs or shows its help (:class:`~gesturecli.cli.common.LazyGroup`),
and importing this package imports none of them (the attributes ``cmd_model``, ... and
``IngestFormat`` import theirs when first used).
Errors a user can cause end in a one-line ``error: ...`` on stderr and the exit code of
:mod:`gesturecli.errors`; set ``GESTURECLI_DEBUG=1`` to see tracebacks.
"""

from gesturecli.cli.common import COMMANDS, app
from gesturecli.cli.runtime import main

_MODULES = ("cmd_evaluate", "cmd_ingest", "cmd_model", "cmd_robot", "cmd_sampledata")

__all__ = ["COMMANDS", "IngestFormat", "app", *_MODULES, "main"]


def __getattr__(name: str):
    """The command modules and ``IngestFormat``, imported when first asked for (PEP 562)."""
    if name == "IngestFormat":
        from gesturecli.cli.cmd_ingest import IngestFormat

        return IngestFormat
    if name in _MODULES:
        import importlib

        return importlib.import_module(f"gesturecli.cli.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
