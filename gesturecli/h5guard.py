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

_J, _L, _K, _H = MAX_JOINTS, MAX_LATENT, MAX_COMPONENTS, MAX_HISTORY
_HISTORY = ("timestamp", "method", "source", "sha256", "version", "n_points_added", "n_points",
            "n_demonstrations", "log_likelihood", "log_likelihood_before")
#: Dataset -> the largest size of each of its dimensions (``None``: bounded by memory only).
MODEL_SCHEMA: dict[str, tuple[int | None, ...]] = {
    "joints/names": (_J,),
    "latent/mean": (_J,),
    "latent/projection": (_L, _J),
    "latent/eigenvalues": (_J,),
    "gmm/priors": (_K,),
    "gmm/means": (_K, _L + 1),
    "gmm/covariances": (_K, _L + 1, _L + 1),
    "gmm/cumulated_posteriors": (_K,),
    "bic/k": (_K,),
    "bic/bic": (_K,),
    "bic/log_likelihood": (_K,),
    "recognition/reference_log_likelihoods": (_H,),
    **{f"history/{name}": (_H,) for name in _HISTORY},
}
DEMO_SCHEMA: dict[str, tuple[int | None, ...]] = {
    "time": (None,), "angles": (None, _J), "joint_names": (_J,), "recorded": (_J,),
}
TRAJECTORY_SCHEMA: dict[str, tuple[int | None, ...]] = {
    "time": (None,), "angles": (None, _J), "joint_names": (_J,),
}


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


def declared_size_problem(name: str, shape: tuple[int, ...] | None, limits: tuple[int | None, ...],
                          cost: int, budget: int) -> str | None:
    """What is wrong with the shape a file declares for dataset ``name``, or None.

    Parameters
    ----------
    shape : tuple of int, or None
        As declared (``None`` for an HDF5 null dataspace).
    limits : tuple of (int or None)
        The largest size of each dimension; its length is the number of dimensions expected.
    cost : int
        Bytes per element once read.
    budget : int
        Bytes the command may allocate (:func:`gesturecli.fileio.memory_budget`).
    """
    if shape is None or len(shape) != len(limits):
        dims = "no" if shape is None else len(shape)
        return f"dataset '{name}' has {dims} dimension(s), expected {len(limits)}"
    for axis, (size, limit) in enumerate(zip(shape, limits)):
        if limit is not None and size > limit:
            return f"dataset '{name}' declares {size} rows in dimension {axis + 1}, more than the {limit} allowed"
    need = math.prod(shape) * cost
    if need > budget:
        return (f"dataset '{name}' declares shape {shape}: about {need / 2**30:.1f} GiB once read, more than "
                f"the {budget / 2**30:.1f} GiB allowed (half the RAM, or GESTURECLI_MAX_MEMORY)")
    return None


def check_declared_sizes(f, p: Path, schema: dict[str, tuple[int | None, ...]]) -> None:
    """Refuse, before reading, a dataset of ``schema`` whose declared shape is wrong or too big.

    The datasets together must fit the memory budget too. Missing datasets are left to the reader
    (it names what is missing).

    Raises
    ------
    InputError
        Naming the file, the dataset and its declared shape.
    """
    h5py = _h5py()
    budget = memory_budget()
    total = 0
    for name, limits in schema.items():
        ds = f.get(name)
        if ds is None:
            continue
        if not isinstance(ds, h5py.Dataset):
            raise InputError(f"{p}: '{name}' is a group, not a dataset")
        cost = _element_cost(ds)
        problem = declared_size_problem(name, ds.shape, limits, cost, budget - total)
        if problem is not None:
            raise InputError(f"{p}: {problem}")
        total += math.prod(ds.shape) * cost


@contextlib.contextmanager
def open_checked(p: Path, schema: dict[str, tuple[int | None, ...]] | None = None) -> Iterator:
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
        foreign_storage(f, p)
        if schema is not None:
            check_declared_sizes(f, p, schema)
        yield f


def _h5py():
    import h5py  # heavy: imported on first use only

    return h5py
