"""``python -m gesturecli`` entry point."""

from gesturecli.cli import main

if __name__ == "__main__":  # pragma: no cover - exercised through subprocess tests
    main()
