"""The ``gesturecli`` program: ``python -m gesturecli`` and the ``gesturecli`` script.

What only the program does, not :func:`gesturecli.cli.main` called in another Python process,
to start and end the short commands fast (docs/cli.md#start-up):

- Python's cyclic garbage collector is paused from the first line: the start-up allocates some
  hundred thousand objects (the modules of typer, numpy and h5py), none of them garbage, and
  the collector's passes over them cost 5-10 ms. :func:`gesturecli.cli.main` resumes it for all
  but the :data:`~gesturecli.cli.SHORT_COMMANDS`.
- A short command ends without Python's finalisation: freeing those objects one by one and
  tearing the modules down takes 20-35 ms after the command's work is done, its outputs
  committed and its files closed. Its standard streams are flushed and the ``atexit`` handlers
  run (logging's and h5py's), then the process exits with the command's code.
"""

import gc
import sys


def run() -> None:
    """Run the command line (:func:`gesturecli.cli.main`) as the program; exit with its code."""
    gc.disable()
    try:
        from gesturecli import cli
    except KeyboardInterrupt:  # Ctrl-C while Python imports the command line
        sys.stderr.write("interrupted: no output was written\n")
        sys.exit(130)
    try:
        cli.main()
    except SystemExit as done:
        if cli.is_short_command(sys.argv[1:]):
            _exit_now(done.code)
        raise


def _exit_now(code: object) -> None:
    """Exit with ``code`` (as :class:`SystemExit` reads it) without Python's finalisation."""
    import atexit
    import os

    if code is not None and not isinstance(code, int):
        sys.stderr.write(f"{code}\n")
        code = 1
    for stream in (sys.stdout, sys.stderr):
        try:
            if stream is not None:  # None: Python started with the descriptor closed
                stream.flush()
        except (OSError, ValueError):  # a closed pipe or stream: main has already said so
            pass
    atexit._run_exitfuncs()
    os._exit(code or 0)


if __name__ == "__main__":  # pragma: no cover - exercised through subprocess tests
    run()
