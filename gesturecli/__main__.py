"""The ``gesturecli`` program: ``python -m gesturecli`` and the ``gesturecli`` script."""

import signal
import sys


def run() -> None:
    """Run the command line (:func:`gesturecli.cli.main`) as the program; exit with its code.

    Once the command has finished, its outputs are committed (or discarded) and its exit code is
    decided: a Ctrl-C or SIGTERM that lands while Python shuts down can change neither, so both are
    then ignored. Otherwise Python, which restores the default actions before it exits, would let
    such a late signal kill the process, and a command that had written all its outputs would seem
    to have died of it (exit status -2 instead of its own code).
    """
    try:
        from gesturecli import cli
    except KeyboardInterrupt:  # Ctrl-C while Python imports the command line
        sys.stderr.write("interrupted: no output was written\n")
        sys.exit(130)
    try:
        cli.main()
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)


if __name__ == "__main__":  # pragma: no cover - exercised through subprocess tests
    run()
