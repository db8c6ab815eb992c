"""The readers' registry: every input format ingest knows, each a :class:`Reader`.

A reader is a name (the ``--format`` value), a ``sniff`` that recognises its
files, a ``read`` that turns a file into streams and a ``describe`` that says
what a file holds for ``gesturecli inspect``. The command line's ``--format``
choices, :func:`detect` (``--format auto``), :func:`gesturecli.ingest.pipeline.read_input`
and :func:`gesturecli.ingest.inspect.inspect_file` all come from here, as
rosbags plugs its storage back-ends: a new format is one :func:`register` call
(docs/ingest.md#adding-a-format).

The built-in readers import their module inside their functions, so a reader
module is imported only when its format is read or described: listing the names
(the command line's start-up) imports none of them, and recognising a file
imports none either (their sniffers are :mod:`.sniff`'s).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from gesturecli.errors import InputError
from gesturecli.ingest.sniff import (
    is_rosbag,
    looks_like_apdm,
    looks_like_bvh,
    looks_like_motive,
    looks_like_mtmanager,
    looks_like_mvnx,
    looks_like_xsensdot,
)

#: Bytes of a file's beginning that sniffers see.
HEAD_BYTES = 8192
#: What a sniffer looks at, in the order :func:`detect` asks them: the path itself (folders and
#: binary containers), the first bytes of a file, or those bytes as text (files with no NUL byte).
LOOKS_AT = ("path", "bytes", "text")


@dataclass(frozen=True)
class Probe:
    """What :func:`detect` shows the sniffers of one input.

    Attributes
    ----------
    path : Path
    head : bytes
        The first :data:`HEAD_BYTES` bytes (empty for a folder and for ``"path"`` sniffers).
    text : str or None
        ``head`` decoded as UTF-8 (undecodable bytes replaced), None when it holds a NUL byte.
    """

    path: Path
    head: bytes = b""

    @property
    def text(self) -> str | None:
        return None if b"\x00" in self.head else self.head.decode("utf-8", errors="replace")


@dataclass(frozen=True)
class ReadRequest:
    """The options of one read (``ingest``'s), passed to every reader, which uses those it knows.

    Attributes
    ----------
    modality : str or None
        ``"sensors"``, ``"kinesthetic"`` or ``"other"`` (bags: which topics).
    rate : float or None
        Sampling rate (Hz) for files without time stamps.
    skeleton : Skeleton or None
        The skeleton being ingested (MVNX reads only its segments).
    progress : callable or None
        ``progress(done, total, what)``.
    capacity : int or None
        Samples kept per stream, for readers that bound while reading.
    topics : list of str or None
        Bag topics to read (``--topic``).
    clock : str
        Bag clock (``auto``, ``header``, ``record``).
    spill : bool
        Long streams read whole may be kept in a temporary file as they are read (bags: ingest
        spills every file's long streams once read, :mod:`.spill`, but a bag is one file).
    """

    modality: str | None = None
    rate: float | None = None
    skeleton: object = None
    progress: Callable | None = None
    capacity: int | None = None
    topics: list[str] | None = None
    clock: str = "auto"
    spill: bool = False


@dataclass(frozen=True)
class Reader:
    """One input format.

    Attributes
    ----------
    name : str
        The ``--format`` value and the demonstration's ``reader``.
    summary : str
        The files it reads, in a few words (error messages).
    sniff : callable
        ``sniff(probe) -> bool``: whether :class:`Probe` is one of its files.
    read : callable
        ``read(path, request) -> list``: the file's orientation or joint streams
        (:class:`ReadRequest`).
    describe : callable
        ``describe(path) -> dict``: what the file holds beside its streams, for ``inspect``:
        an export's ``columns``; a bag's ``topics`` and ``duration_s``.
    looks_at : str
        One of :data:`LOOKS_AT`: what ``sniff`` needs.
    lists_streams : bool
        Whether ``inspect`` reads the file's streams (False for bags: their topics are listed
        from the record, no message read).
    bounded : bool
        Whether the streams are read whole, then bounded with ``--steps`` > 0 (else the reader
        bounds them while reading, or not at all).
    extensions : tuple of str
        File suffixes (lower case) that are its files when no sniffer recognises one, ``why_not``
        then saying why.
    why_not : callable or None
        ``why_not(path) -> str``: why a file with one of ``extensions`` was not recognised.
    combine : callable or None
        ``combine(streams) -> streams``: how the streams of all inputs are put together when one
        of them is this format's (Xsens DOT: synchronised).
    skeleton : str, callable or None
        The shipped skeleton its files use when none is given, or ``skeleton(path) -> str or None``
        choosing it from a file's content (MVNX: from its arm segments' frames; None: the default).
    topics : bool
        Whether it reads ``--topic``.
    """

    name: str
    summary: str
    sniff: Callable[[Probe], bool]
    read: Callable[[Path, ReadRequest], list]
    describe: Callable[[Path], dict]
    looks_at: str = "text"
    lists_streams: bool = True
    bounded: bool = False
    extensions: tuple[str, ...] = ()
    why_not: Callable[[Path], str] | None = None
    combine: Callable[[list], list] | None = None
    skeleton: str | Callable[[Path], str | None] | None = None
    topics: bool = False

    def __post_init__(self) -> None:
        if self.looks_at not in LOOKS_AT:
            raise ValueError(f"reader {self.name}: looks_at must be one of {', '.join(LOOKS_AT)}")


_READERS: dict[str, Reader] = {}


def register(reader: Reader, *, before: str | None = None) -> None:
    """Add a reader; ``before`` names a reader its sniffer is asked before (default: last).

    Raises
    ------
    ValueError
        A reader of that name exists, or ``before`` names none.
    """
    if reader.name in _READERS or reader.name == "auto":
        raise ValueError(f"a reader named {reader.name!r} is already registered")
    if before is not None and before not in _READERS:
        raise ValueError(f"no reader named {before!r} to register {reader.name!r} before")
    items = list(_READERS.items())
    at = len(items) if before is None else [n for n, _ in items].index(before)
    items.insert(at, (reader.name, reader))
    _READERS.clear()
    _READERS.update(items)


def unregister(name: str) -> Reader:
    """Remove the reader ``name`` and return it (KeyError when there is none)."""
    return _READERS.pop(name)


def names() -> tuple[str, ...]:
    """The readers' names, in the order their sniffers are asked (the ``--format`` choices but ``auto``)."""
    return tuple(_READERS)


def readers() -> tuple[Reader, ...]:
    """The readers, in the order of :func:`names`."""
    return tuple(_READERS.values())


def get(name: str) -> Reader:
    """The reader ``name``.

    Raises
    ------
    InputError
        No reader has that name.
    """
    try:
        return _READERS[name]
    except KeyError:
        raise InputError(f"unknown format {name} (expected one of {', '.join(_READERS)})") from None


def detect(path: Path) -> str:
    """The reader for a file or folder, from its content then its extension.

    The sniffers are asked in the order of :data:`LOOKS_AT` (the path, the first bytes, the
    text), each group in registration order; the first that recognises the input wins.

    Returns
    -------
    str
        The reader's name.

    Raises
    ------
    InputError
        Missing path, a folder that is no reader's, or a file none of the readers recognises.
    """
    from gesturecli.fileio import check_input

    check_input(path, "", folder_ok=True)
    found = _sniffed(Probe(path), "path")
    if found:
        return found
    if path.is_dir():
        raise InputError(f"{path} is a folder but not a ROS 2 bag (no metadata.yaml)")
    try:
        with open(path, "rb") as fh:
            probe = Probe(path, fh.read(HEAD_BYTES))
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc.strerror or exc}") from exc
    found = _sniffed(probe, "bytes")
    if found:
        return found
    if probe.text is None:
        if probe.head.startswith(b"\x89HDF\r\n\x1a\n"):
            raise InputError(f"{path}: an HDF5 file, not a recording: a gesturecli demonstration or model is "
                             "already ingested (give it to fit, update, classify or info)")
        raise InputError(f"{path}: binary file of unknown format (not a ROS bag, MVNX or text export)")
    found = _sniffed(probe, "text")
    if found:
        return found
    for reader in readers():
        if reader.why_not is not None and path.suffix.lower() in reader.extensions:
            raise InputError(f"{path}: {reader.why_not(path)}")
    raise InputError(f"{path}: unknown format (expected {_expected()}); ingest --format names the reader")


def _sniffed(probe: Probe, looks_at: str) -> str | None:
    """The name of the first reader looking at ``looks_at`` whose sniffer recognises the probe."""
    return next((r.name for r in readers() if r.looks_at == looks_at and r.sniff(probe)), None)


def _expected() -> str:
    """The readers' summaries as a list for an error message: ``a, b or c``."""
    summaries = list(dict.fromkeys(r.summary for r in readers()))
    return summaries[0] if len(summaries) < 2 else f"{', '.join(summaries[:-1])} or {summaries[-1]}"


# ----------------------------------------------------------------------------- the built-in readers
# Each function imports its reader's module when called (lazy imports: see the module's docstring);
# the sniffers are :mod:`.sniff`'s, which imports no reader.


def _sniff_rosbag(probe: Probe) -> bool:
    return is_rosbag(probe.path)


def _read_rosbag(path: Path, request: ReadRequest) -> list:
    from gesturecli.ingest.rosbag import read_bag

    kind = {"kinesthetic": "joints", "sensors": "imu"}.get(request.modality or "")
    return read_bag(path, kind=kind, topics=request.topics, progress=request.progress,
                    capacity=request.capacity, clock=request.clock, rate=request.rate, spill=request.spill)


def _describe_rosbag(path: Path) -> dict:
    from gesturecli.ingest.bagtopics import describe_bag

    return describe_bag(path)


def _sniff_mvnx(probe: Probe) -> bool:
    return probe.path.suffix.lower() == ".mvnx" or looks_like_mvnx(probe.head)


def _read_mvnx(path: Path, request: ReadRequest) -> list:
    from gesturecli.ingest.mvnx import read_mvnx

    select = None
    if request.skeleton is not None:
        from gesturecli.ingest.skeleton import match_segment

        def select(label, _s=request.skeleton):
            return match_segment(_s, [label]) is not None
    return read_mvnx(path, select=select, capacity=request.capacity)


def _sniff_bvh(probe: Probe) -> bool:
    return probe.path.suffix.lower() == ".bvh" or looks_like_bvh(probe.head)


def _read_bvh(path: Path, _request: ReadRequest) -> list:
    from gesturecli.ingest.bvh import read_bvh

    return read_bvh(path)


def _sniff_xsensdot(probe: Probe) -> bool:
    return looks_like_xsensdot(probe.text)


def _read_xsensdot(path: Path, _request: ReadRequest) -> list:
    from gesturecli.ingest.xsensdot import read_xsensdot

    return [read_xsensdot(path)]


def _combine_xsensdot(streams: list) -> list:
    from gesturecli.ingest.xsensdot import synchronise

    return synchronise(streams)


def _sniff_motive(probe: Probe) -> bool:
    return looks_like_motive(probe.text)


def _read_motive(path: Path, _request: ReadRequest) -> list:
    from gesturecli.ingest.motive import read_motive

    return read_motive(path)


def _describe_motive(path: Path) -> dict:
    from gesturecli.ingest.motive import column_names

    return {"columns": column_names(path)}


def _sniff_apdm(probe: Probe) -> bool:
    return looks_like_apdm(probe.text)


def _read_apdm(path: Path, request: ReadRequest) -> list:
    from gesturecli.ingest.apdm import read_apdm

    return read_apdm(path, capacity=request.capacity)


def _describe_apdm(path: Path) -> dict:
    from gesturecli.ingest.apdm import column_names
    from gesturecli.ingest.textio import text_lines

    return {"columns": column_names([line.split(",") for _, (_, line) in zip(range(3), text_lines(path))])}


def _sniff_xsens(probe: Probe) -> bool:
    return looks_like_mtmanager(probe.text)


def _read_xsens(path: Path, request: ReadRequest) -> list:
    from gesturecli.ingest.xsens import read_mtmanager

    return [read_mtmanager(path, rate=request.rate, capacity=request.capacity)]


def _describe_xsens(path: Path) -> dict:
    """The column header of an MT Manager or Xsens DOT export (its ``PacketCounter``/``SampleTimeFine`` line)."""
    from gesturecli.ingest.textio import detect_separator, text_lines

    for n, (_, line) in enumerate(text_lines(path)):
        if n > 60:
            break
        text = line.strip().lstrip("\ufeff")
        if not text or text.startswith("//") or text.lower() == "sep=,":
            continue
        sep = detect_separator(text)
        cells = [c.strip() for c in (text.split() if sep == " " else text.split(sep))]
        if any(c in ("PacketCounter", "SampleTimeFine") for c in cells):
            return {"columns": [c for c in cells if c]}
    return {"columns": []}


def _csv_header(probe: Probe) -> list[str] | None:
    from gesturecli.ingest.csvfmt import peek_header

    return peek_header(probe.path)


def _sniff_csv(probe: Probe) -> bool:
    from gesturecli.ingest.csvfmt import orientation_groups

    header = _csv_header(probe)
    return header is not None and bool(orientation_groups(header))


def _sniff_joint_csv(probe: Probe) -> bool:
    from gesturecli.ingest.csvfmt import orientation_groups

    header = _csv_header(probe)
    return header is not None and not orientation_groups(header)


def _read_csv(path: Path, request: ReadRequest) -> list:
    from gesturecli.ingest.csvfmt import read_orientation_csv

    return read_orientation_csv(path, capacity=request.capacity)


def _read_joint_csv(path: Path, _request: ReadRequest) -> list:
    from gesturecli.ingest.csvfmt import read_joint_csv

    return read_joint_csv(path)


def _describe_csv(path: Path) -> dict:
    from gesturecli.ingest.csvfmt import peek_header

    return {"columns": peek_header(path) or []}


def _csv_why_not(_path: Path) -> str:
    from gesturecli.ingest.csvfmt import TIME_UNITS

    return f"no header line starting with a time column ({', '.join(sorted(TIME_UNITS))})"


def _mvnx_skeleton(path: Path) -> str | None:
    from gesturecli.ingest.mvnx import shipped_skeleton

    return shipped_skeleton(path)


def _no_columns(_path: Path) -> dict:
    """``describe`` of a file with no column header (MVNX, BVH)."""
    return {"columns": []}


for _reader in (
    Reader("rosbag", "ROS bag", _sniff_rosbag, _read_rosbag, _describe_rosbag, looks_at="path",
           lists_streams=False, topics=True),
    Reader("mvnx", ".mvnx", _sniff_mvnx, _read_mvnx, _no_columns, looks_at="bytes", bounded=True,
           extensions=(".mvnx",), skeleton=_mvnx_skeleton),
    Reader("bvh", ".bvh", _sniff_bvh, _read_bvh, _no_columns, looks_at="bytes", extensions=(".bvh",),
           skeleton="bvh"),
    Reader("xsensdot", "Xsens DOT export", _sniff_xsensdot, _read_xsensdot, _describe_xsens,
           combine=_combine_xsensdot),
    Reader("motive", "Motive export", _sniff_motive, _read_motive, _describe_motive, bounded=True),
    Reader("apdm", "APDM export", _sniff_apdm, _read_apdm, _describe_apdm, bounded=True),
    Reader("xsens", "MT Manager export", _sniff_xsens, _read_xsens, _describe_xsens, bounded=True),
    Reader("csv", "CSV", _sniff_csv, _read_csv, _describe_csv, bounded=True, extensions=(".csv", ".tsv"),
           why_not=_csv_why_not),
    Reader("joint-csv", "CSV", _sniff_joint_csv, _read_joint_csv, _describe_csv),
):
    register(_reader)
del _reader
