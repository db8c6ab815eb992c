"""HDF5 files from someone else, checked before any dataset is read (issue 29).

Models and demonstrations are files people exchange. HDF5 lets a file read other files: a
dataset's *external storage* (its bytes in any file, say ``/etc/passwd``), a *virtual dataset*
(mapped from other files), an *external link* (an object of another file). A soft link can point
nowhere or loop. And a file of a few kilobytes can declare a dataset of 10^9 rows (its chunks
never written: HDF5 returns the fill value), which reading would try to allocate.

:func:`open_checked` is the one door of :mod:`gesturecli.storage`'s reads: it opens the file
read-only, walks every link once (:func:`foreign_storage`) and refuses the file before anything
is read if one of those is there; then it checks each dataset the reader will read against its
schema (:data:`MODEL_SCHEMA`, ...: the number of dimensions, the largest size of each, the memory
it would take, :func:`declared_size_problem`). Every refusal is an :class:`InputError` (exit 3)
that names the file and the dataset, never what the dataset holds.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator
from pathlib import Path

from gesturecli.errors import InputError
from gesturecli.fileio import memory_budget

#: Links (datasets, groups, soft links) a gesturecli file may hold; a model holds about 30.
MAX_LINKS = 10_000
#: The largest sizes a gesturecli file may declare: joints (the robot has 16, a BVH skeleton a
#: few hundred), latent dimensions and GMM dimensions (``--latent-dims`` <= 1000, D = L + 1),
#: GMM components (``--kmax`` <= 100, BIC widening a few more), history rows and reference
#: log-likelihoods (one per demonstration learned).
MAX_JOINTS = 10_000
MAX_LATENT = 1_000
MAX_COMPONENTS = 1_000
MAX_HISTORY = 100_000
#: Bytes one element of a variable-length string takes once read (a Python ``str`` and its slot).
STRING_COST = 100

#: The largest value of each dimension's symbol: joints J, latent dimensions L, GMM components K
#: and dimensions D = L + 1, BIC candidates B, reference log-likelihoods R, history rows H, samples
#: T (``None``: bounded by memory only). ``H:name`` is a symbol of its own with H's bound.
LIMITS: dict[str, int | None] = {"J": MAX_JOINTS, "L": MAX_LATENT, "K": MAX_COMPONENTS, "D": MAX_LATENT + 1,
                                 "E": MAX_JOINTS, "B": MAX_COMPONENTS, "R": MAX_HISTORY, "H": MAX_HISTORY,
                                 "T": None}
_HISTORY = ("timestamp", "method", "source", "sha256", "version", "n_points_added", "n_points",
            "n_demonstrations", "log_likelihood", "log_likelihood_before")
#: Dataset -> the symbol of each of its dimensions: a symbol has one value in the whole file (the
#: history's columns each have their own: columns of different lengths are a data error, exit 4).
MODEL_SCHEMA: dict[str, tuple[str, ...]] = {
    "joints/names": ("J",),
    "latent/mean": ("J",),
    "latent/projection": ("L", "J"),
    "latent/eigenvalues": ("E",),
    "gmm/priors": ("K",),
    "gmm/means": ("K", "D"),
    "gmm/covariances": ("K", "D", "D"),
    "gmm/cumulated_posteriors": ("K",),
    "bic/k": ("B",),
    "bic/bic": ("B",),
    "bic/log_likelihood": ("B",),
    "recognition/reference_log_likelihoods": ("R",),
    **{f"history/{name}": (f"H:{name}",) for name in _HISTORY},
}
DEMO_SCHEMA: dict[str, tuple[str, ...]] = {"time": ("T",), "angles": ("T", "J"), "joint_names": ("J",),
                                           "recorded": ("J",)}
TRAJECTORY_SCHEMA: dict[str, tuple[str, ...]] = {"time": ("T",), "angles": ("T", "J"), "joint_names": ("J",)}


def _link_problem(f, name: str, link) -> str | None:
    """Why one link of the file lets a read leave it, or None (hard links to plain datasets)."""
    h5py = _h5py()
    if isinstance(link, h5py.ExternalLink):
        return f"'{name}' is an external link to another file"
    if isinstance(link, h5py.SoftLink):
        try:
            target = f.get(name)
        except (KeyError, RuntimeError, OSError, ValueError):
            target = None
        return None if target is not None else f"'{name}' is a soft link that loops or points outside the file"
    if not isinstance(link, h5py.HardLink):
        return f"'{name}' is a link of a kind gesturecli does not follow"
    obj = f.get(name)
    if isinstance(obj, h5py.Dataset):
        if obj.is_virtual:
            return f"dataset '{name}' is a virtual dataset (mapped from other files)"
        if obj.id.get_create_plist().get_external_count() > 0:
            return f"dataset '{name}' keeps its values in an external file (HDF5 external storage)"
    return None


def foreign_storage(f, p: Path) -> None:
    """Refuse a file whose reads could leave it: external storage, virtual datasets, external links,
    soft links that loop or resolve outside the file; and more than :data:`MAX_LINKS` links.

    Every link is listed first (``visititems_links`` follows hard links only, each group once),
    so the soft links are resolved only once no external link is left to lead them out.

    Raises
    ------
    InputError
        Naming the file and the first offending dataset or link, never its content.
    """
    links: list[tuple[str, object]] = []

    def collect(name: str, link) -> bool | None:
        links.append((name, link))
        return True if len(links) > MAX_LINKS else None

    f.visititems_links(collect)
    if len(links) > MAX_LINKS:
        raise InputError(f"{p} holds more than {MAX_LINKS} datasets and groups: not a gesturecli file")
    h5py = _h5py()
    ordered = sorted(links, key=lambda nl: isinstance(nl[1], h5py.SoftLink))  # soft links last
    for name, link in ordered:
        problem = _link_problem(f, name, link)
        if problem is not None:
            raise InputError(f"{p}: {problem}; refused (a file must hold its own data)")


def _element_cost(dataset) -> int:
    """Bytes one element takes once read: its size, or :data:`STRING_COST` for variable-length strings."""
    dtype = dataset.dtype
    return STRING_COST if dtype.kind == "O" or _h5py().check_string_dtype(dtype) else max(dtype.itemsize, 1)


def declared_size_problem(name: str, shape: tuple[int, ...] | None, symbols: tuple[str, ...],
                          sizes: dict[str, int]) -> str | None:
    """What is wrong with the shape a file declares for dataset ``name``, or None.

    Parameters
    ----------
    shape : tuple of int, or None
        As declared (``None`` for an HDF5 null dataspace).
    symbols : tuple of str
        The symbol of each dimension expected (:data:`LIMITS`).
    sizes : dict
        Symbol -> size, of the datasets checked before; updated with this one's.
    """
    if shape is None or len(shape) != len(symbols):
        dims = "no" if shape is None else len(shape)
        return f"dataset '{name}' has {dims} dimension(s), expected {len(symbols)}"
    for axis, (size, symbol) in enumerate(zip(shape, symbols)):
        limit = LIMITS[symbol.partition(":")[0]]
        if limit is not None and size > limit:
            return f"dataset '{name}' declares {size} rows in dimension {axis + 1}, more than the {limit} allowed"
        known = sizes.setdefault(symbol, size)
        if known != size:
            return (f"dataset '{name}' declares {size} in dimension {axis + 1}, where the file's other "
                    f"datasets have {known}")
    return None


def check_declared_sizes(f, p: Path, schema: dict[str, tuple[str, ...]]) -> None:
    """Refuse, before reading, a dataset of ``schema`` whose declared shape is wrong, inconsistent
    with the others' or too big, or datasets that together would not fit the memory budget
    (:func:`gesturecli.fileio.memory_budget`). Missing datasets are left to the reader (it names
    what is missing).

    Raises
    ------
    InputError
        Naming the file, the dataset and its declared shape.
    """
    h5py = _h5py()
    budget = memory_budget()
    sizes: dict[str, int] = {}
    total = 0
    for name, symbols in schema.items():
        ds = f.get(name)
        if ds is None:
            continue
        if not isinstance(ds, h5py.Dataset):
            raise InputError(f"{p}: '{name}' is a group, not a dataset")
        problem = declared_size_problem(name, ds.shape, symbols, sizes)
        if problem is not None:
            raise InputError(f"{p}: {problem}")
        need = math.prod(ds.shape) * _element_cost(ds)
        total += need
        if total > budget:
            raise InputError(f"{p}: dataset '{name}' declares shape {ds.shape}: about {need / 2**30:.1f} GiB "
                             f"once read, more than the {budget / 2**30:.1f} GiB allowed with the datasets "
                             f"before it (half the RAM, or GESTURECLI_MAX_MEMORY)")


_REQUIRED = object()


def scalar_attr(attrs, key: str, kind: type, where: str, default=_REQUIRED):
    """Attribute ``key`` as one number of ``kind`` (``int`` or ``float``), ``default`` if missing.

    Raises
    ------
    KeyError
        A required attribute is missing (the reader says the file is incomplete).
    InputError
        An array, a text or a number of the wrong kind, naming ``where`` and the attribute (not
        numpy's "only 0-dimensional arrays can be converted").
    """
    if key not in attrs:
        if default is _REQUIRED:
            raise KeyError(key)
        return default
    value = attrs[key]
    shape = getattr(value, "shape", ())
    if shape not in ((), (1,)) or isinstance(value, (str, bytes)) or getattr(value, "dtype", None) is not None \
            and value.dtype.kind not in "iuf" + ("" if kind is int else "b"):
        what = f"an array of shape {shape}" if shape not in ((), (1,)) else f"{type(value).__name__} {value!r:.40}"
        raise InputError(f"{where}: attribute '{key}' is {what}, not one number")
    number = value.reshape(()).item() if shape else value
    if kind is int and float(number) != int(number):
        raise InputError(f"{where}: attribute '{key}' is {number!r}, not a whole number")
    return kind(number)


@contextlib.contextmanager
def open_checked(p: Path, schema: dict[str, tuple[str, ...]] | None = None) -> Iterator:
    """Open HDF5 file ``p`` read-only, refusing it before any read (:func:`foreign_storage`,
    :func:`check_declared_sizes` with ``schema`` if given).

    Yields
    ------
    h5py.File

    Raises
    ------
    InputError
        The file cannot be opened as HDF5 (truncated, corrupt), or is refused.
    """
    try:
        handle = _h5py().File(p, "r")
    except OSError as exc:
        raise InputError(f"cannot read {p} (truncated or corrupt HDF5?): {exc}") from None
    with handle as f:
        try:
            foreign_storage(f, p)
            if schema is not None:
                check_declared_sizes(f, p, schema)
        except (RuntimeError, OSError, ValueError, KeyError) as exc:  # a damaged link table or header
            raise InputError(f"cannot read {p} (truncated or corrupt HDF5?): {exc}") from None
        yield f


def _h5py():
    import h5py  # heavy: imported on first use only

    return h5py
