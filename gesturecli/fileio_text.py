"""Small text helpers of gesturecli's files: TOML loading, ``# key: value`` CSV comments, safe file names.

Re-exported by :mod:`gesturecli.fileio`.
"""

from __future__ import annotations

import re
from pathlib import Path

from gesturecli.errors import InputError


def load_toml(path: str | Path, what: str) -> dict:
    """A TOML file's tables (:mod:`tomllib`), any failure an :class:`InputError` naming the file.

    Parameters
    ----------
    path : str or Path
    what : str
        The kind of file, for the messages (``"skeleton"``, ``"joint map"``, ``"sensor map"``).

    Raises
    ------
    InputError
        Not valid TOML (with tomllib's line and column), not UTF-8, nested too deeply, or unreadable.
    """
    import tomllib

    p = Path(path)
    try:
        return tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{what} {p} is not valid TOML: {exc}") from exc
    except UnicodeDecodeError:
        raise InputError(f"{what} {p} is not a UTF-8 text file") from None
    except RecursionError:  # tomllib parses nested arrays and tables recursively
        raise InputError(f"{what} {p} nests arrays or tables too deeply to be read") from None
    except OSError as exc:
        raise InputError(f"cannot read {what} {p}: {exc.strerror or exc}") from exc


def safe_name(text: str) -> str:
    """A file-name-safe version of a name (a gesture's): runs of other characters than letters,
    digits, ``.`` and ``-`` become ``_``, no leading or trailing ``.``/``_``; ``unnamed`` if empty."""
    cleaned = re.sub(r"[^\w.-]+", "_", text).strip("._")
    return cleaned or "unnamed"


def read_comment(line: str, into: dict[str, str]) -> bool:
    """Whether a stripped CSV line is a ``#`` comment; a ``# key: value`` one goes into ``into``.

    The key is lower-cased, key and value stripped: the one parser of the ``# key: value``
    headers of demonstration CSV files (:mod:`gesturecli.storage`) and of CSV recordings
    (:mod:`gesturecli.ingest.csvfmt`), documented in ``docs/formats.md``.
    """
    if not line.startswith("#"):
        return False
    key, found, value = line.lstrip("#").partition(":")
    if found:
        into[key.strip().lower()] = value.strip()
    return True
