"""Model sets (``evaluate protocol --save-models``): where each model goes, the check before any
work, and the writer (each model through :func:`gesturecli.storage.write_model`).

A set is a folder with one sub-folder per gesture (its name made file-name safe,
:func:`gesturecli.fileio.safe_name`) holding ``METHOD-K.h5`` for model K of each method.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path

from gesturecli.errors import UsageError
from gesturecli.fileio import check_output, make_output_folder, safe_name
from gesturecli.model import GestureModel
from gesturecli.storage import write_model


def model_set_folder(folder: str | Path, gesture: str) -> Path:
    """The folder of ``gesture``'s models in a set (``--save-models``): its name made file-name safe."""
    return Path(folder) / safe_name(gesture)


def model_set_path(folder: str | Path, gesture: str, method: str, k: int) -> Path:
    """Where :func:`write_model_sets` writes model ``k`` (1-based) of ``method`` for ``gesture``:
    ``FOLDER/GESTURE/METHOD-K.h5``."""
    return model_set_folder(folder, gesture) / f"{method}-{k}.h5"


def write_model_sets(folder: str | Path, models: dict[str, dict[str, Sequence[GestureModel]]]) -> int:
    """Write every model of every gesture and method (``evaluate protocol --save-models``).

    Parameters
    ----------
    folder : str or Path
        Created if missing (with the command's other outputs, :func:`gesturecli.fileio.make_output_folder`).
    models : dict of gesture to dict of method to models 1..n

    Returns
    -------
    int
        The number of model files written, at :func:`model_set_path`.
    """
    make_output_folder(folder)
    count = 0
    for gesture, by_method in models.items():
        make_output_folder(model_set_folder(folder, gesture))
        for method, chain in by_method.items():
            for k, model in enumerate(chain, start=1):
                write_model(model, model_set_path(folder, gesture, method, k))
                count += 1
    return count


def check_file_names(gestures: Iterable[str]) -> None:
    """Refuse two gestures whose files (figures, model sets) would have the same name
    (:func:`gesturecli.fileio.safe_name`).

    Raises
    ------
    UsageError
        Naming both gestures and the file name they share.
    """
    seen: dict[str, str] = {}
    for g in gestures:
        other = seen.setdefault(safe_name(g), g)
        if other != g:
            raise UsageError(f"gestures {other!r} and {g!r} would write the same files ({safe_name(g)}); "
                             "rename one with --gesture NAME=FILE,...")


def check_model_sets(folder: Path, gestures: Sequence[str], methods: Sequence[str]) -> None:
    """Refuse, before any work, a set :func:`write_model_sets` must not write in ``folder``.

    Raises
    ------
    UsageError
        A gesture's folder exists and is not a folder, or a model file there must not be replaced
        (:func:`gesturecli.fileio.check_output`). Gestures of the same file name:
        :func:`check_file_names`.
    """
    for g in gestures:
        sub = model_set_folder(folder, g)
        if sub.exists() and not sub.is_dir():
            raise UsageError(f"--save-models {folder}: {sub} exists and is not a folder")
        for m in methods if sub.is_dir() else ():
            check_output(model_set_path(folder, g, m, 1))
