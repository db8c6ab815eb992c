"""The ``gesturecli`` program: ``python -m gesturecli`` and the ``gesturecli`` script."""

import sys


def run() -> None:
    """Run the command line (:func:`gesturecli.cli.main`) as the program; exit with its code."""
    try:
        from gesturecli import cli
    except KeyboardInterrupt:  # Ctrl-C while Python imports the command line
        sys.stderr.write("interrupted: no output was written\n")
        sys.exit(130)
    cli.main()


if __name__ == "__main__":  # pragma: no cover - exercised through subprocess tests
    run()
