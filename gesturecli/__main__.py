"""``python -m gesturecli`` entry point."""

import sys

try:
    from gesturecli.cli import main
except KeyboardInterrupt:  # Ctrl-C while Python imports the command line
    sys.stderr.write("interrupted: no output was written\n")
    sys.exit(130)

if __name__ == "__main__":  # pragma: no cover - exercised through subprocess tests
    main()
