"""The ``gesturecli`` command line: parses options, calls the library, prints.

:data:`app` is the typer application and :func:`main` runs it (see :mod:`gesturecli.cli.runtime`).
The commands are declared one module per group: :mod:`~gesturecli.cli.cmd_model` (fit, info,
update, classify, spot), :mod:`~gesturecli.cli.cmd_robot` (reproduce, render, robot),
:mod:`~gesturecli.cli.cmd_evaluate` (evaluate), :mod:`~gesturecli.cli.cmd_ingest` (ingest,
segment, inspect, plot, skeleton) and :mod:`~gesturecli.cli.cmd_sampledata` (sample-data).
Errors a user can cause end in a one-line ``error: ...`` on stderr and the exit code of
:mod:`gesturecli.errors`; set ``GESTURECLI_DEBUG=1`` to see tracebacks.
"""

import typer

from gesturecli.cli import cmd_evaluate, cmd_ingest, cmd_model, cmd_robot, cmd_sampledata
from gesturecli.cli.cmd_ingest import IngestFormat
from gesturecli.cli.common import app
from gesturecli.cli.runtime import main

#: The commands in the order ``gesturecli --help`` lists them.
COMMANDS = ("fit", "reproduce", "info", "update", "classify", "spot", "render", "robot", "ingest", "segment",
            "inspect", "plot", "skeleton", "sample-data")
__all__ = ["COMMANDS", "IngestFormat", "app", "cmd_evaluate", "cmd_ingest", "cmd_model", "cmd_robot",
           "cmd_sampledata", "main"]

app.registered_commands.sort(key=lambda c: COMMANDS.index(c.name or typer.main.get_command_name(c.callback.__name__)))
