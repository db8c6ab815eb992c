"""Reading and writing gesturecli's own files: demonstrations, models, trajectories.

The only module that touches HDF5 (through h5py, imported on first use). The
schemas are documented field by field in ``docs/formats.md``.

* Demonstrations: HDF5 (``.h5``/``.hdf5``) or CSV (``time,<joint>,...``).
* Models: HDF5, written atomically (temporary file in the same folder,
  flushed and fsynced, then renamed over the target), so a crash or Ctrl-C
  mid-write leaves the previous file whole. :func:`locked` serialises
  read-modify-write cycles of concurrent processes on one model.
* Trajectories (``reproduce`` output): CSV or HDF5.
"""

from __future__ import annotations

import contextlib
import io
import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from gesturecli import __version__, h5guard
from gesturecli.defaults import (
    DEFAULT_MAX_ITER,
    DEFAULT_REG_COVAR,
    DEFAULT_SEED,
    DEFAULT_TOL,
    LEGACY_N_INIT,
    RECOGNITION_CALIBRATION,
)
from gesturecli.demonstration import Demonstration
from gesturecli.errors import DataError, GestureError, InputError
from gesturecli.fileio import (  # noqa: F401 - atomic_path, locked: used by other writers
    atomic_path,
    check_input,
    check_output,
    check_room,
    is_stdout,
    locked,
    write_stdout,
)
from gesturecli.gmm import GMM, reg_diagonal
from gesturecli.latent import LatentSpace
from gesturecli.model import LEGACY_ALIGNMENT, BICTable, GestureModel, HistoryEntry, Trajectory

DEMO_FORMAT = "gesturecli-demonstration"
DEMO_FORMAT_VERSION = 1
MODEL_FORMAT = "gesturecli-model"
#: 2: per-dimension ``reg_covar`` with ``reg_fraction``, ``n_init``, history ``log_likelihood_before``.
#: 3: latent ``residual_variance``, ``alignment`` (model, history); 1 and 2 still read (1: scalar reg_covar).
MODEL_FORMAT_VERSION = 3
TRAJECTORY_FORMAT = "gesturecli-trajectory"
TRAJECTORY_FORMAT_VERSION = 1

HDF5_SUFFIXES = (".h5", ".hdf5", ".hdf")
_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def _h5py():
    import h5py  # heavy: imported on first use only

    return h5py


#: Bytes of arrays up to which an HDF5 output is built in memory (:func:`_h5_output`): a model,
#: a demonstration of a few minutes, a short trajectory. The image costs twice the file's size
#: while it is written (:func:`image_bytes`), so larger outputs (an hour's take ingested with
#: ``--steps 0``, a long trajectory's covariances) are written by HDF5 itself.
IMAGE_LIMIT = 16 * 2**20


def image_bytes(payload: int) -> int:
    """The memory an HDF5 output of ``payload`` bytes of arrays takes beyond them while written
    (:func:`_h5_output`): its image and the image's copy handed to Python, or nothing above
    :data:`IMAGE_LIMIT`."""
    return 2 * payload if payload <= IMAGE_LIMIT else 0


@contextlib.contextmanager
def _h5_output(path: Path, payload: int) -> Iterator:
    """An HDF5 file to fill, of ``payload`` bytes of arrays (about the file's size).

    HDF5 crashes (SIGSEGV in ``H5Fclose``) after one of its own writes failed on a full disk or
    past ``ulimit -f``. Up to :data:`IMAGE_LIMIT` the file is built in memory, where HDF5's writes
    cannot fail, and its bytes reach the disk by Python's I/O, whose failure is an ``OSError``
    (exit 7, :func:`gesturecli.fileio.atomic_path`). Above it HDF5 writes the file, after
    :func:`gesturecli.fileio.check_room` has made sure the file system and ``ulimit -f`` leave room
    for it (with a mebibyte for HDF5's own structures): an image would double the memory of the
    largest outputs.
    """
    h5py = _h5py()
    if payload > IMAGE_LIMIT:
        check_room(path, payload + 2**20)
        with h5py.File(str(path), "w") as f:
            yield f
        return
    with h5py.File(str(path), "w", driver="core", backing_store=False) as f:
        yield f
        f.flush()
        image = f.id.get_file_image()
    with open(path, "wb") as fh:
        fh.write(image)


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file's bytes, hex."""
    import hashlib  # not at import: OpenSSL's start costs the commands that hash nothing 3 ms

    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def is_hdf5(path: str | Path) -> bool:
    """Whether a file starts with the HDF5 signature."""
    try:
        with open(path, "rb") as fh:
            return fh.read(8) == _HDF5_SIGNATURE
    except OSError:
        return False


def hdf5_format(path: str | Path) -> str | None:
    """The ``format`` attribute of an HDF5 file (``gesturecli-model``, ...), ``""`` if it has none.

    ``None`` when the file is not HDF5 (e.g. CSV) or cannot be opened, so callers can choose the
    reader without opening HDF5 files themselves.
    """
    if not is_hdf5(path):
        return None
    try:
        with h5guard.open_checked(Path(path)) as f:
            return _attr_str(f.attrs, "format")
    except (OSError, ValueError):
        return None


# ----------------------------------------------------------------------------- demonstrations


def _str_list(dataset) -> list[str]:
    return [v.decode() if isinstance(v, bytes) else str(v) for v in dataset[()]]


def _attr_str(attrs, key: str, default: str = "") -> str:
    val = attrs.get(key, default)
    return val.decode() if isinstance(val, bytes) else str(val)


def _stamp(attrs, fmt: str, version: int) -> None:
    """Write the attributes every gesturecli HDF5 file starts with (what :func:`_check_format` reads back)."""
    attrs["format"] = fmt
    attrs["format_version"] = version
    attrs["gesturecli_version"] = __version__


_KINDS = {DEMO_FORMAT: "demonstration", MODEL_FORMAT: "model", TRAJECTORY_FORMAT: "trajectory"}


def _check_format(attrs, p: Path, expected: str, max_version: int, kind: str) -> None:
    """Refuse an HDF5 file that is not of format ``expected`` or of a version newer than known."""
    fmt = _attr_str(attrs, "format")
    if fmt != expected:
        if fmt in _KINDS:
            raise InputError(f"{p} is a {_KINDS[fmt]}, not a {kind}")
        raise InputError(f"{p} is not a gesturecli {kind} file (format attribute {fmt!r})")
    version = h5guard.scalar_attr(attrs, "format_version", int, str(p), 0)
    if version > max_version:
        raise InputError(
            f"{p} has {kind} format version {version}, newer than the {max_version} "
            f"this gesturecli {__version__} reads; upgrade gesturecli"
        )
    if version < 1:
        raise InputError(f"{p} has an invalid {kind} format version {version}")


def read_demonstration(path: str | Path, fingerprint: bool = True) -> Demonstration:
    """Read a demonstration file, HDF5 or CSV (chosen by content, then extension).

    Parameters
    ----------
    path : str or Path
    fingerprint : bool
        Hash the file (``metadata["file_sha256"]``, what a model's history records of the
        demonstrations it learned); False for a command that only scores it.

    Returns
    -------
    Demonstration
        ``metadata["file_sha256"]`` holds the file's hash if ``fingerprint``.

    Raises
    ------
    InputError
        Missing, unreadable or malformed file, naming the file.
    DataError
        Contents that are not a valid demonstration.
    """
    p = Path(path)
    check_input(p, "demonstration")
    try:
        if is_hdf5(p):
            demo = _read_demo_h5(p)
        elif p.suffix.lower() in HDF5_SUFFIXES:
            raise InputError(f"{p} is not an HDF5 file (bad signature)")
        else:
            demo = _read_demo_csv(p)
    except DataError as exc:
        msg = str(exc)
        raise DataError(msg if str(p) in msg else f"{p}: {msg}") from exc
    if fingerprint:
        demo.metadata["file_sha256"] = file_sha256(p)
    demo.metadata["file"] = str(p)  # the path the user gave, for messages (not written back)
    return demo


def _read_demo_h5(p: Path) -> Demonstration:
    try:
        with h5guard.open_checked(p, h5guard.DEMO_SCHEMA) as f:
            _check_format(f.attrs, p, DEMO_FORMAT, DEMO_FORMAT_VERSION, "demonstration")
            for key in ("time", "angles", "joint_names", "recorded"):
                if key not in f:
                    raise InputError(f"{p} has no '{key}' dataset")
            meta = {}
            if "metadata" in f.attrs:
                meta = json.loads(_attr_str(f.attrs, "metadata"))
            return Demonstration(
                time=f["time"][()],
                angles=f["angles"][()],
                joint_names=tuple(_str_list(f["joint_names"])),
                recorded=f["recorded"][()].astype(bool),
                modality=_attr_str(f.attrs, "modality", "other"),
                gesture=_attr_str(f.attrs, "gesture"),
                source=_attr_str(f.attrs, "source", str(p)) or str(p),
                metadata=meta,
            )
    except (OSError, KeyError, ValueError, TypeError) as exc:
        raise InputError(f"cannot read demonstration {p}: {exc}") from exc


def _read_demo_csv(p: Path) -> Demonstration:
    """A demonstration CSV (``docs/formats.md#csv``), read by the readers' one table reader.

    :func:`gesturecli.ingest.csvfmt.read_joint_table` reads the ``time,<joint>,...`` table
    (layout, units, the errors naming file and line); this gives it the demonstration's meaning:
    ``# modality:``, ``# gesture:``, ``# source:``, ``# unrecorded:`` and the other comments as
    metadata, a column without any value an unrecorded joint.
    """
    from gesturecli.ingest.csvfmt import read_joint_table  # here: the HDF5 commands need no CSV reader

    table = read_joint_table(p)
    meta = dict(table.comments)
    names = list(table.names)
    angles = np.ascontiguousarray(table.data[1:].T)
    recorded = ~np.all(np.isnan(angles), axis=0)
    if "unrecorded" in meta:
        for name in filter(None, (s.strip() for s in meta.pop("unrecorded").split(","))):
            if name not in names:
                raise InputError(f"{p}, line {table.comment_lines['unrecorded']}: '# unrecorded:' names "
                                 f"unknown joint {name!r}")
            recorded[names.index(name)] = False
    extra = {k: v for k, v in meta.items() if k not in ("modality", "gesture", "source")}
    return Demonstration(
        time=np.array(table.data[0]),
        angles=angles,
        joint_names=tuple(names),
        recorded=recorded,
        modality=meta.get("modality", "other"),
        gesture=meta.get("gesture", ""),
        source=meta.get("source", str(p)) or str(p),
        metadata=extra,
    )


def write_demonstration(demo: Demonstration, path: str | Path) -> None:
    """Write a demonstration atomically, HDF5 or CSV by the path's extension.

    Parameters
    ----------
    demo : Demonstration
    path : str or Path
        ``.h5``/``.hdf5`` for HDF5, anything else (``.csv``) for CSV.
    """
    p = Path(path)
    with atomic_path(p) as tmp:
        if p.suffix.lower() in HDF5_SUFFIXES:
            _write_demo_h5(demo, tmp)
        else:
            _write_demo_csv(demo, tmp)


def _write_demo_h5(demo: Demonstration, path: Path) -> None:
    h5py = _h5py()
    with _h5_output(path, demo.time.nbytes + demo.angles.nbytes + demo.recorded.size) as f:
        _stamp(f.attrs, DEMO_FORMAT, DEMO_FORMAT_VERSION)
        f.attrs["modality"] = demo.modality
        f.attrs["gesture"] = demo.gesture
        f.attrs["source"] = demo.source
        meta = {k: v for k, v in demo.metadata.items() if k not in ("file_sha256", "file")}
        f.attrs["metadata"] = json.dumps(meta, sort_keys=True, default=str)
        t = f.create_dataset("time", data=demo.time)
        t.attrs["units"] = "s"
        a = f.create_dataset("angles", data=demo.angles)
        a.attrs["units"] = "rad"
        f.create_dataset("joint_names", data=np.array(demo.joint_names, dtype=h5py.string_dtype()))
        f.create_dataset("recorded", data=demo.recorded.astype(np.uint8))


def _write_demo_csv(demo: Demonstration, path: Path) -> None:
    import csv

    with open(path, "w", newline="", encoding="utf-8") as fh:
        fh.write(f"# modality: {demo.modality}\n")
        if demo.gesture:
            fh.write(f"# gesture: {demo.gesture}\n")
        if demo.source:
            fh.write(f"# source: {demo.source}\n")
        if demo.is_partial:
            missing = [n for n, r in zip(demo.joint_names, demo.recorded) if not r]
            fh.write(f"# unrecorded: {','.join(missing)}\n")
        for key, value in sorted(demo.metadata.items()):
            if key not in ("file_sha256", "file", "units") and "\n" not in str(value) and ":" not in key:
                fh.write(f"# {key}: {value}\n")
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(["time", *demo.joint_names])
        for t, row in zip(demo.time, demo.angles):
            writer.writerow([repr(float(t))] + ["" if np.isnan(v) else repr(float(v)) for v in row])


# ----------------------------------------------------------------------------- models


def write_model(model: GestureModel, path: str | Path) -> None:
    """Write a model to HDF5 atomically (schema in ``docs/formats.md``).

    Raises
    ------
    OutputError
        If the folder does not exist or is not writable.
    """
    p = Path(path)
    with atomic_path(p, lock=True) as tmp:  # the lock: stale temporaries are only removed under it
        _write_model_h5(model, tmp)


def _write_model_h5(model: GestureModel, path: Path) -> None:
    h5py = _h5py()
    with _h5_output(path, 0) as f:  # a model: kilobytes
        _write_model_attrs(f, model)
        sdt = h5py.string_dtype()
        joints = f.create_group("joints")
        joints.create_dataset("names", data=np.array(model.joint_names, dtype=sdt))
        joints.attrs["units"] = "rad"
        _write_latent_gmm(f, model)
        rec = f.create_group("recognition")
        rec.create_dataset("reference_log_likelihoods",
                           data=np.asarray(model.reference_log_likelihoods, dtype=float))
        if model.threshold is not None:  # (GMM part, residual part; -inf without a residual term)
            rec.attrs["threshold"], rec.attrs["residual_threshold"] = model.threshold
            rec.attrs["calibration"] = RECOGNITION_CALIBRATION
        if model.bic is not None:
            _write_bic(f, model.bic)
        _write_history(f.create_group("history"), model.history, sdt)


def _write_model_attrs(f, model: GestureModel) -> None:
    """The root attributes of a model file: format, counts and the fit settings updates reuse."""
    _stamp(f.attrs, MODEL_FORMAT, MODEL_FORMAT_VERSION)
    f.attrs["gesture"] = model.gesture
    f.attrs["steps"] = model.steps
    f.attrs["time_variable"] = "step index 1..T"
    f.attrs["mean_duration"] = model.mean_duration
    f.attrs["n_points"] = model.n_points
    f.attrs["n_demonstrations"] = model.n_demonstrations
    f.attrs["alpha"] = model.alpha
    f.attrs["reg_covar"] = np.asarray(model.reg_covar, dtype=float)
    f.attrs["reg_fraction"] = float(model.reg_fraction)
    f.attrs["tol"] = model.tol
    f.attrs["max_iter"] = model.max_iter
    f.attrs["seed"] = model.seed
    f.attrs["n_init"] = model.n_init
    f.attrs["alignment"] = model.alignment


def _write_latent_gmm(f, model: GestureModel) -> None:
    """The /latent and /gmm groups."""
    lat = f.create_group("latent")
    lat.create_dataset("mean", data=model.latent.mean)
    lat.create_dataset("projection", data=model.latent.projection)
    lat.create_dataset("eigenvalues", data=model.latent.eigenvalues)
    lat.attrs["variance_threshold"] = model.latent.variance_threshold
    lat.attrs["residual_variance"] = model.latent.residual_variance
    lat.attrs["retained_variance"] = model.latent.retained_variance
    lat.attrs["n_latent"] = model.latent.n_latent
    g = f.create_group("gmm")
    g.create_dataset("priors", data=model.gmm.priors)
    g.create_dataset("means", data=model.gmm.means)
    g.create_dataset("covariances", data=model.gmm.covariances)
    g.create_dataset("cumulated_posteriors", data=model.gmm.cumulated_posteriors)
    g.attrs["n_components"] = model.gmm.n_components
    g.attrs["dimensions"] = "time, latent_1..latent_{D-1}"


def _write_bic(f, bic: BICTable) -> None:
    b = f.create_group("bic")
    b.create_dataset("k", data=np.asarray(bic.ks, dtype=np.int64))
    b.create_dataset("bic", data=np.asarray(bic.bics, dtype=float))
    b.create_dataset("log_likelihood", data=np.asarray(bic.log_likelihoods, dtype=float))
    b.attrs["chosen"] = bic.chosen
    b.attrs["skipped"] = json.dumps({str(k): v for k, v in bic.skipped.items()})


def _write_history(h, entries: tuple[HistoryEntry, ...], sdt) -> None:
    """The /history group: one column per field, one row per entry."""
    for name in ("timestamp", "method", "source", "sha256", "version", "alignment", "growth"):
        h.create_dataset(name, data=np.array([getattr(e, name) for e in entries], dtype=sdt))
    for name in ("n_points_added", "n_points", "n_demonstrations", "n_components"):
        h.create_dataset(name, data=np.array([getattr(e, name) for e in entries], dtype=np.int64))
    h.create_dataset("log_likelihood", data=np.array([e.log_likelihood for e in entries], dtype=float))
    h.create_dataset("log_likelihood_before",
                     data=np.array([np.nan if e.log_likelihood_before is None
                                    else e.log_likelihood_before for e in entries], dtype=float))


def read_model(path: str | Path) -> GestureModel:
    """Read a model file, refusing anything that is not a valid, known version.

    Raises
    ------
    InputError
        Missing, not HDF5, truncated, another kind of file, a newer format
        version, or a missing dataset; the message names the file and what
        is wrong.
    """
    p = Path(path)
    check_input(p, "model")
    if not is_hdf5(p):
        raise InputError(f"{p} is not a gesturecli model (not an HDF5 file)")
    try:
        with h5guard.open_checked(p, h5guard.MODEL_SCHEMA) as f:
            model = _read_model_h5(f, p)
    except (InputError, DataError):
        raise
    except KeyError as exc:
        raise InputError(f"model {p} is incomplete: missing {exc}") from exc
    except (OSError, ValueError, TypeError, IndexError) as exc:
        raise InputError(f"cannot read model {p} (truncated or corrupt?): {exc}") from exc
    problem = model_problem(model)
    if problem is not None:
        raise DataError(f"model {p} holds invalid values: {problem}")
    return model


def model_problem(model: GestureModel) -> str | None:
    """What makes a model's values unusable, or None: the checks every model read passes.

    Finite values everywhere; priors non-negative summing to 1; covariances
    symmetric positive definite; cumulated posteriors non-negative; positive
    duration, T, N and counts; a history without negative counts; a positive (or NaN) residual variance.
    """
    g, lat = model.gmm, model.latent
    for name, arr in (("latent mean", lat.mean), ("latent projection", lat.projection),
                      ("latent eigenvalues", lat.eigenvalues)):
        if not np.all(np.isfinite(arr)):
            return f"{name} contain NaN or infinity"
    if np.any(g.priors < 0) or abs(float(g.priors.sum()) - 1.0) > 1e-6:
        return f"the priors must be non-negative and sum to 1, they sum to {float(g.priors.sum()):.6g}"
    if np.any(g.cumulated_posteriors < 0):
        return "negative cumulated posteriors E_k"
    for k, cov in enumerate(g.covariances):
        scale = max(float(np.max(np.abs(cov))), np.finfo(float).tiny)
        if np.max(np.abs(cov - cov.T)) > 1e-8 * scale:
            return f"covariance {k + 1} is not symmetric"
        try:
            np.linalg.cholesky(cov)
        except np.linalg.LinAlgError:
            return f"covariance {k + 1} is not positive definite"
    if not (np.isnan(lat.residual_variance) or 0 < lat.residual_variance < np.inf):
        return f"residual_variance = {lat.residual_variance!r} (must be positive and finite, or NaN: a plain PCA)"
    reg = np.asarray(model.reg_covar, dtype=float)
    if not np.all(np.isfinite(reg)) or np.any(reg < 0):
        return f"reg_covar = {reg.tolist()!r} (must be finite and >= 0 in every dimension)"
    scalars = {"mean_duration": model.mean_duration, "alpha": model.alpha, "tol": model.tol}
    for name, v in scalars.items():
        if not np.isfinite(v) or v < 0 or (name == "mean_duration" and v == 0):
            return f"{name} = {v!r} (must be finite and {'positive' if name == 'mean_duration' else '>= 0'})"
    if model.steps > 100_000:
        return f"T = {model.steps} time steps, more than the 100000 gesturecli handles"
    if model.steps < 2 or model.n_points < 1 or model.n_demonstrations < 1 or model.max_iter < 1:
        return (f"T = {model.steps}, N = {model.n_points}, {model.n_demonstrations} demonstration(s), "
                f"max_iter = {model.max_iter}: each must be positive (T at least 2)")
    if any(np.isnan(v) for v in model.reference_log_likelihoods):
        return "NaN reference log-likelihoods"
    for e in model.history:
        if min(e.n_points_added, e.n_points, e.n_demonstrations, e.n_components) < 0 or np.isnan(e.log_likelihood):
            return f"history entry {e.timestamp!r} has negative counts or a NaN log-likelihood"
    return None


def _read_model_h5(f, p: Path) -> GestureModel:
    _check_format(f.attrs, p, MODEL_FORMAT, MODEL_FORMAT_VERSION, "model")

    def need(name):
        found = f.get(name)
        if found is None:
            raise InputError(f"model {p} is incomplete: dataset '{name}' is missing")
        return found[()]

    latent, gmm = _read_latent_gmm(f, p, need)
    names = tuple(_str_list(need("joints/names")))
    if latent.projection.shape != (latent.projection.shape[0], len(names)) or \
            gmm.n_dims != latent.n_latent + 1:
        raise InputError(f"model {p} is inconsistent: joints, latent space and GMM sizes differ")
    refs = tuple(float(v) for v in f["recognition/reference_log_likelihoods"][()]) \
        if "recognition/reference_log_likelihoods" in f else ()
    a = f.attrs

    def num(key: str, kind: type, *default):  # one number, or an error naming the attribute
        return h5guard.scalar_attr(a, key, kind, f"model {p}", *default)

    model = GestureModel(
        joint_names=names,
        latent=latent,
        gmm=gmm,
        steps=num("steps", int),
        mean_duration=num("mean_duration", float),
        n_points=num("n_points", int),
        n_demonstrations=num("n_demonstrations", int),
        alpha=num("alpha", float, 1.0),
        gesture=_attr_str(a, "gesture"),
        bic=_read_bic(f, need) if "bic" in f else None,
        reference_log_likelihoods=refs,
        history=_read_history(f["history"], p) if "history" in f and "timestamp" in f["history"] else (),
        reg_covar=_read_reg_covar(a, p, gmm.n_dims),
        tol=num("tol", float, DEFAULT_TOL),
        max_iter=num("max_iter", int, DEFAULT_MAX_ITER),
        seed=num("seed", int, DEFAULT_SEED),
        reg_fraction=num("reg_fraction", float, np.nan),
        n_init=num("n_init", int, LEGACY_N_INIT),
        alignment=_attr_str(a, "alignment", LEGACY_ALIGNMENT),
        threshold=_read_threshold(f),
    )
    return model


def _read_latent_gmm(f, p: Path, need) -> tuple[LatentSpace, GMM]:
    """The /latent and /gmm groups; a GMM the file holds wrongly is an input or data error."""
    latent = LatentSpace(
        mean=need("latent/mean"),
        projection=need("latent/projection"),
        eigenvalues=need("latent/eigenvalues"),
        variance_threshold=h5guard.scalar_attr(f["latent"].attrs, "variance_threshold", float, f"model {p}", np.nan),
        residual_variance=h5guard.scalar_attr(f["latent"].attrs, "residual_variance", float, f"model {p}", np.nan),
    )
    try:
        gmm = GMM(
            priors=need("gmm/priors"),
            means=need("gmm/means"),
            covariances=need("gmm/covariances"),
            cumulated_posteriors=need("gmm/cumulated_posteriors"),
        )
    except InputError:
        raise
    except DataError as exc:
        raise InputError(f"model {p} is inconsistent: {exc}") from exc
    except GestureError as exc:  # NumericalError: NaN saved by some other tool
        raise DataError(f"model {p} holds invalid values: {exc}") from exc
    return latent, gmm


def _read_bic(f, need) -> BICTable:
    skipped = json.loads(_attr_str(f["bic"].attrs, "skipped", "{}"))
    return BICTable(
        ks=tuple(int(k) for k in need("bic/k")),
        bics=tuple(float(v) for v in need("bic/bic")),
        log_likelihoods=tuple(float(v) for v in need("bic/log_likelihood")),
        chosen=int(f["bic"].attrs["chosen"]),
        skipped={int(k): v for k, v in skipped.items()},
    )


def _read_history(h, p: Path) -> tuple[HistoryEntry, ...]:
    """The /history columns as entries; columns of different lengths are a data error."""
    cols = {n: _str_list(h[n]) if n in h else [""] * len(h["timestamp"])  # no alignment before version 3
            for n in ("timestamp", "method", "source", "sha256", "version", "alignment", "growth")}
    ints = {n: [int(v) for v in h[n][()]] for n in ("n_points_added", "n_points", "n_demonstrations")}
    ints["n_components"] = [int(v) for v in h["n_components"][()]] if "n_components" in h \
        else [0] * len(h["timestamp"])  # K per entry: recorded since components can grow in an update
    lls = [float(v) for v in h["log_likelihood"][()]]
    lengths = {len(v) for v in (*cols.values(), *ints.values(), lls)}
    if len(lengths) > 1:
        raise DataError(f"model {p} holds invalid values: the /history columns have different "
                        f"lengths ({', '.join(map(str, sorted(lengths)))})")
    before = [float(v) if np.isfinite(v) else None for v in h["log_likelihood_before"][()]] \
        if "log_likelihood_before" in h else [None] * len(lls)
    return tuple(
        HistoryEntry(
            timestamp=cols["timestamp"][i], method=cols["method"][i], source=cols["source"][i],
            sha256=cols["sha256"][i], n_points_added=ints["n_points_added"][i],
            n_points=ints["n_points"][i], n_demonstrations=ints["n_demonstrations"][i],
            log_likelihood=lls[i], version=cols["version"][i],
            log_likelihood_before=before[i], alignment=cols["alignment"][i],
            n_components=ints["n_components"][i], growth=cols["growth"][i],
        )
        for i in range(len(lls))
    )


def _read_threshold(f) -> tuple[float, float] | None:
    """The recognition thresholds (GMM part, residual part) the file holds, if computed with
    today's calibration, else None."""
    rec = f["recognition"] if "recognition" in f else None
    if rec is None or _attr_str(rec.attrs, "calibration") != RECOGNITION_CALIBRATION:
        return None
    value = h5guard.scalar_attr(rec.attrs, "threshold", float, "model", np.nan)
    residual = h5guard.scalar_attr(rec.attrs, "residual_threshold", float, "model", np.nan)
    return (value, residual) if np.isfinite(value) and not np.isnan(residual) else None


def _read_reg_covar(attrs, p: Path, n_dims: int) -> np.ndarray:
    """The regulariser, shape (D,): version 2's per-dimension values or version 1's one value."""
    try:
        return reg_diagonal(np.asarray(attrs.get("reg_covar", DEFAULT_REG_COVAR), dtype=float), n_dims)
    except (DataError, ValueError, TypeError) as exc:  # ValueError, TypeError: not numbers (text)
        why = exc if isinstance(exc, DataError) else "attribute 'reg_covar' is not numbers"
        raise InputError(f"model {p} is inconsistent: {why}") from exc


def find_models(paths: list[str | Path]) -> list[Path]:
    """Expand folders into the ``*.h5`` model files they hold, sorted by name."""
    out: list[Path] = []
    for raw in paths:
        p = Path(raw)
        if p.is_dir():
            found = sorted(q for q in p.iterdir() if q.suffix.lower() in HDF5_SUFFIXES)
            if not found:
                raise InputError(f"folder {p} holds no .h5 model file")
            out.extend(found)
        else:
            out.append(p)
    return out


DEMO_SUFFIXES = (*HDF5_SUFFIXES, ".csv")


def find_demonstrations(folder: str | Path) -> list[Path]:
    """The demonstration files (``.h5``/``.hdf5``/``.hdf``/``.csv``) in a folder, sorted by name.

    Raises
    ------
    InputError
        If the folder does not exist or holds no demonstration file.
    """
    p = Path(folder)
    if not p.is_dir():
        raise InputError(f"folder {p} does not exist")
    found = sorted(q for q in p.iterdir() if q.is_file() and q.suffix.lower() in DEMO_SUFFIXES)
    if not found:
        raise InputError(f"folder {p} holds no demonstration file (.h5, .hdf5 or .csv)")
    return found


def read_protocol_results(path: str | Path) -> dict:
    """Read the JSON results of ``evaluate protocol --format json`` back, as plain data.

    :func:`gesturecli.evaluate.summary_from_results` makes the summary of them.

    Returns
    -------
    dict

    Raises
    ------
    InputError
        Missing or unreadable file, or not a JSON object, naming the file.
    """
    p = check_input(Path(path), "results")
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise InputError(f"{p}: not a JSON file ({exc})") from exc
    if not isinstance(data, dict):
        raise InputError(f"{p}: not the JSON results of evaluate protocol (not an object)")
    return data



# ----------------------------------------------------------------------------- trajectories


def write_trajectory(traj: Trajectory, path: str | Path) -> None:
    """Write a reproduced trajectory, CSV or HDF5 by extension (atomically).

    CSV columns: ``time``, one per joint (rad), ``<joint>_std`` (rad), ``<joint>_vel``, ``_acc``
    (rad/s, rad/s^2) when it has them. HDF5 adds the covariances. ``-``: the CSV to standard output.
    """
    if is_stdout(path):
        buf = io.StringIO()
        _write_trajectory_csv(traj, buf)
        write_stdout(buf.getvalue())
        return
    p = Path(path)
    with atomic_path(p) as tmp:
        if p.suffix.lower() in HDF5_SUFFIXES:
            h5py = _h5py()
            with _h5_output(tmp, _trajectory_payload(traj)) as f:
                _stamp(f.attrs, TRAJECTORY_FORMAT, TRAJECTORY_FORMAT_VERSION)
                f.attrs["covariance"] = traj.covariance_kind
                f.create_dataset("time", data=traj.time).attrs["units"] = "s"
                f.create_dataset("steps", data=traj.steps)
                f.create_dataset("joint_names", data=np.array(traj.joint_names, dtype=h5py.string_dtype()))
                f.create_dataset("angles", data=traj.angles).attrs["units"] = "rad"
                f.create_dataset("angle_std", data=traj.angle_std).attrs["units"] = "rad"
                f.create_dataset("angle_covariances", data=traj.angle_covariances).attrs["units"] = "rad^2"
                f.create_dataset("latent_mean", data=traj.latent_mean)
                f.create_dataset("latent_covariances", data=traj.latent_covariances)
                for key, unit, data in traj.rates:
                    f.create_dataset(key, data=data).attrs["units"] = unit
        else:
            with open(tmp, "w", newline="", encoding="utf-8") as fh:
                _write_trajectory_csv(traj, fh)


def _trajectory_payload(traj: Trajectory) -> int:
    """Bytes of the arrays a trajectory's HDF5 file holds (its covariances above all)."""
    arrays = (traj.time, traj.steps, traj.angles, traj.angle_std, traj.angle_covariances, traj.latent_mean,
              traj.latent_covariances, *(data for _, _, data in traj.rates))
    return sum(np.asarray(a).nbytes for a in arrays)


def _write_trajectory_csv(traj: Trajectory, fh) -> None:
    import csv

    fh.write(f"# gesturecli {__version__} reproduction, covariance: {traj.covariance_kind}\n")
    writer = csv.writer(fh, lineterminator="\n")
    names, table = traj.columns()
    writer.writerow(["time", *names])
    writer.writerows([f"{t:.6f}", *(f"{v:.9g}" for v in row)] for t, row in zip(traj.time, table))


def read_trajectory(path: str | Path) -> tuple[np.ndarray, tuple[str, ...], np.ndarray, str]:
    """Read a trajectory (``reproduce`` output, or any demonstration file).

    Returns
    -------
    time : ndarray, shape (T,)
    joint_names : tuple of str
    angles : ndarray, shape (T, n_joints)
        Without the ``<joint>_std``, ``_vel`` and ``_acc`` columns of a CSV trajectory.
    kind : {"trajectory", "demonstration"}
        ``"trajectory"`` for ``reproduce`` output (HDF5 trajectory, CSV with ``_std`` columns).
    """
    p = Path(path)
    check_input(p, "trajectory")
    if is_hdf5(p):
        try:
            with h5guard.open_checked(p) as f:
                if _attr_str(f.attrs, "format") == TRAJECTORY_FORMAT:
                    h5guard.check_declared_sizes(f, p, h5guard.TRAJECTORY_SCHEMA)
                    return f["time"][()], tuple(_str_list(f["joint_names"])), f["angles"][()], "trajectory"
        except (OSError, KeyError, ValueError, TypeError) as exc:
            raise InputError(f"cannot read trajectory {p} (truncated or corrupt?): {exc}") from None
        demo = read_demonstration(p)
        return demo.time, demo.joint_names, demo.angles, "demonstration"
    demo = read_demonstration(p)
    names = [n for n in demo.joint_names if not n.endswith(("_std", "_vel", "_acc"))]
    idx = [demo.joint_names.index(n) for n in names]
    kind = "trajectory" if len(names) < len(demo.joint_names) else "demonstration"
    return demo.time, tuple(names), demo.angles[:, idx], kind
