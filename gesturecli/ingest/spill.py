"""The quaternions of long orientation streams in a temporary file while ingest works (``--steps 0``).

A stream read whole (not decimated while read) holds 32 bytes of quaternion a sample; eight
sensors hold 1.9 times the joint angles ingest makes of them (128 bytes a frame), and the
heading, the calibration and the functional axes need the whole recording before the first
angle is made. So once a file is read, the quaternions of each of its long streams
(:data:`SPILL_BYTES` or more) are written to an unnamed temporary file (``TMPDIR``, else the
system's temporary folder) and read back through a read-only memory map: the same float64 bits,
in pages the system reads when a step needs them. A step that has gone through the samples lets
go of their pages (:func:`release`), so memory holds the clocks, the output and a window, not
the quaternions. The file is deleted when the stream is let go of (it has no name from the
start); a temporary folder on a ``tmpfs`` keeps it in memory all the same.
"""

from __future__ import annotations

import mmap
import tempfile
import warnings
from array import array
from dataclasses import replace

import numpy as np

#: Quaternion bytes from which a stream is kept in a temporary file (32,768 samples: 5.5 minutes at 100 Hz).
SPILL_BYTES = 1 << 20


def spilled(quat: np.ndarray) -> np.ndarray:
    """``quat`` (float64, C-contiguous rows) as a read-only array on a memory-mapped temporary file.

    Parameters
    ----------
    quat : ndarray, shape (T, 4)

    Returns
    -------
    ndarray, shape (T, 4)
        Equal bit for bit; not writeable; its memory is the map's (:func:`release` lets go of it).
        ``quat`` itself, with a warning, when the temporary file cannot be written (a full or
        read-only temporary folder): the ingest goes on in memory.
    """
    quat = np.ascontiguousarray(quat, dtype=np.float64)
    try:
        with tempfile.TemporaryFile() as fh:
            quat.tofile(fh)
            fh.flush()
            mapped = mmap.mmap(fh.fileno(), quat.nbytes, access=mmap.ACCESS_READ)  # keeps the file open
    except OSError as exc:
        _warn_in_memory(exc)
        return quat
    return np.frombuffer(mapped, dtype=np.float64).reshape(quat.shape)


def _warn_in_memory(exc: OSError) -> None:
    """Say that the temporary file could not be written (one place in this module: shown once by default)."""
    warnings.warn(f"long streams kept in memory: no temporary file could be written in "
                  f"{tempfile.gettempdir()} ({exc.strerror or exc}); set TMPDIR to a folder with room "
                  "to ingest long recordings in less memory", RuntimeWarning, stacklevel=2)


def scratch(n: int) -> np.ndarray:
    """A writeable float64 array of ``n`` values on a memory-mapped temporary file (zeros), or in
    memory below :data:`SPILL_BYTES`.

    What is written goes to the file; :func:`release` lets go of the pages written (the values
    stay in the file, read again when needed).
    """
    if n * 8 < SPILL_BYTES:
        return np.zeros(n)
    try:
        with tempfile.TemporaryFile() as fh:
            fh.truncate(n * 8)
            mapped = mmap.mmap(fh.fileno(), n * 8, access=mmap.ACCESS_WRITE)
    except OSError as exc:
        _warn_in_memory(exc)
        return np.zeros(n)
    return np.frombuffer(mapped, dtype=np.float64)


class Spilling:
    """Rows of float64 (or int64) appended as a reader decodes them, kept in memory until they reach
    :data:`SPILL_BYTES`, then in an unnamed temporary file that grows with them (a bag's topics,
    which come from one file: the reader cannot spill them once read, as :class:`Settle` does).

    :meth:`array` gives them as :func:`spilled` would: the same bits, read-only through a
    memory map once in the file. When the file cannot be written (a full or read-only temporary
    folder) the rows stay in memory, with the warning of :func:`spilled`.

    Parameters
    ----------
    width : int
        Values a row (4: a quaternion ``x y z w``; 1: a bag stream's times in nanoseconds).
    expected : int, optional
        Rows the stream is expected to have (a bag topic's message count from its index): from
        :data:`SPILL_BYTES` of them the rows go to the file from the first, so the bag's streams do
        not each hold their first megabyte in memory at once. Only a hint: fewer or more rows are
        kept all the same.
    dtype : {float64, int64}
        The values' type (8 bytes each), kept bit for bit.
    row_bytes : int, optional
        The bytes a row counts for against :data:`SPILL_BYTES` (default its own, ``8 * width``): a
        bag stream's times count its quaternions' 32, so both go to their files together.
    spill : bool
        False keeps the rows in memory whatever their size (a reader that spills only some reads).
    """

    __slots__ = ("width", "rows", "dtype", "row_bytes", "_mem", "_file")

    def __init__(self, width: int, expected: int | None = None, dtype=np.float64,
                 row_bytes: int | None = None, spill: bool = True) -> None:
        self.width, self.rows, self.dtype = width, 0, np.dtype(dtype)
        if self.dtype not in (np.dtype(np.float64), np.dtype(np.int64)):
            raise ValueError(f"Spilling keeps float64 or int64 values, not {self.dtype}")
        self.row_bytes = 8 * width if row_bytes is None else row_bytes
        self._mem: array | None = self._new_memory()
        self._file = None if spill else False  # False: in memory for good
        if spill and expected is not None and expected * self.row_bytes >= max(SPILL_BYTES, 1):
            self._to_file()

    def __len__(self) -> int:
        return self.rows

    def _new_memory(self) -> array:
        return array("d" if self.dtype == np.float64 else "q")

    def extend(self, values: np.ndarray) -> None:
        """Append rows, shape (k, width) (or (k,) when ``width`` is 1)."""
        values = np.ascontiguousarray(values, dtype=self.dtype)
        self.rows += values.shape[0]
        if not self._file:  # None: not yet in the file; False: kept in memory for good
            self._mem.frombytes(values.tobytes())
            if self._file is None and len(self._mem) // self.width * self.row_bytes >= SPILL_BYTES:
                self._to_file()
            return
        try:
            self._file.write(values.data)
        except OSError as exc:  # the file's rows come back to memory, and the next ones stay there
            self._back_to_memory(exc)
            self._mem.frombytes(values.tobytes())

    def _to_file(self) -> None:
        try:
            fh = tempfile.TemporaryFile()
        except OSError as exc:
            _warn_in_memory(exc)
            self._file = False  # not tried again: the rows stay in memory
            return
        self._file = fh
        mem, self._mem = self._mem, None
        try:
            fh.write(memoryview(mem))
        except OSError as exc:
            self._mem = mem
            self._back_to_memory(exc, written=False)

    def _back_to_memory(self, exc: OSError | None, written: bool = True) -> None:
        fh, self._file = self._file, False
        if written:
            fh.seek(0)
            self._mem = self._new_memory()
            self._mem.frombytes(fh.read())
        fh.close()
        if exc is not None:
            _warn_in_memory(exc)

    def array(self) -> np.ndarray:
        """The rows, shape (rows, width), of ``dtype``: a read-only map of the file, or in memory below the threshold.

        The buffers are handed over: nothing is appended after this.
        """
        if self._file and not self.rows:  # nothing was written (empty blocks only)
            self._back_to_memory(None)
        if not self._file:
            return np.frombuffer(self._mem, dtype=self.dtype).reshape(-1, self.width)
        fh, self._file = self._file, False
        with fh:
            fh.flush()
            nbytes = self.rows * self.width * 8
            try:
                mapped = mmap.mmap(fh.fileno(), nbytes, access=mmap.ACCESS_READ)  # keeps the file open
            except OSError as exc:
                fh.seek(0)
                self._mem = self._new_memory()
                self._mem.frombytes(fh.read())
                _warn_in_memory(exc)
                return np.frombuffer(self._mem, dtype=self.dtype).reshape(-1, self.width)
        return np.frombuffer(mapped, dtype=self.dtype).reshape(-1, self.width)


def _map_of(a: np.ndarray) -> mmap.mmap | None:
    """The memory map an array made by :func:`spilled` views, None for any other array."""
    base = a
    while isinstance(base, (np.ndarray, memoryview)):
        base = base.base if isinstance(base, np.ndarray) else base.obj
    return base if isinstance(base, mmap.mmap) else None


def release(a: np.ndarray, stop: int | None = None) -> None:
    """Let go of the memory of rows ``0..stop - 1`` (default: all) of a spilled array; nothing otherwise.

    The system reads the pages again if a row is read later (the values do not change), so this
    only ever costs time. Only whole pages inside the rows are let go of; an array not made by
    :func:`spilled` (in memory) is left alone, as on a system without ``madvise``.

    Parameters
    ----------
    a : ndarray
        An array returned by :func:`spilled`, or a C-contiguous view of its rows.
    stop : int, optional
        Rows before it are done with.
    """
    mapped = _map_of(a)
    if mapped is None or not hasattr(mapped, "madvise") or not a.flags.c_contiguous:
        return
    offset = a.__array_interface__["data"][0] - np.frombuffer(mapped, np.uint8, count=1).__array_interface__["data"][0]
    rows = a.shape[0] if stop is None else max(0, min(int(stop), a.shape[0]))
    first = -(-offset // mmap.PAGESIZE) * mmap.PAGESIZE  # whole pages inside the rows only
    last = (offset + rows * a.strides[0]) // mmap.PAGESIZE * mmap.PAGESIZE
    if last > first:
        mapped.madvise(mmap.MADV_DONTNEED, first, last - first)


#: Rows of a spilled stream turned at a time (:func:`turned`): scipy's rotations of a block hold
#: a few copies of its quaternions (32 bytes a row each), 0.5 MiB at most for 4096 rows; 65536
#: rows (about 8 MiB) were most of the heading's peak on the 600 s benchmark bag.
TURN_BLOCK = 4096


def turned(turn, quat: np.ndarray, block: int = TURN_BLOCK) -> np.ndarray:
    """``(turn * Rotation.from_quat(quat)).as_quat()``: a spilled stream's quaternions turned into
    another temporary file, ``block`` rows at a time (one rotation composed with each sample's,
    row by row: the same bits as at once).

    Parameters
    ----------
    turn : scipy.spatial.transform.Rotation
        One rotation, composed on the left.
    quat : ndarray, shape (T, 4)
        Quaternions ``x y z w``.

    Returns
    -------
    ndarray, shape (T, 4)
        Read-only on a mapped file (:func:`scratch`) when ``quat`` is spilled, the pages of both let
        go of as they are done; otherwise computed in memory at once.
    """
    from scipy.spatial.transform import Rotation

    if _map_of(quat) is None or not quat.shape[0]:
        return (turn * Rotation.from_quat(quat)).as_quat()
    out = scratch(quat.size).reshape(quat.shape)
    for a in range(0, quat.shape[0], block):
        out[a:a + block] = (turn * Rotation.from_quat(quat[a:a + block])).as_quat()
        release(quat, a + block)
        release(out, a + block)
    out.flags.writeable = False
    return out


def spill_streams(streams: list) -> list:
    """The streams with the quaternions of each long orientation stream spilled (:func:`spilled`).

    Streams decimated while read (bounded, ``info["native"]``), joint streams, short streams and
    streams already spilled are returned as they are (those last let go of their pages:
    :func:`release`).
    """
    out = []
    for s in streams:
        quat = getattr(s, "quat", None)
        if quat is None or s.info.get("native") is not None or quat.nbytes < SPILL_BYTES:
            out.append(s)
        elif _map_of(quat) is not None:
            release(quat)
            out.append(s)
        else:
            out.append(replace(s, quat=spilled(quat)))
    return out


def release_before(stream, t: float) -> None:
    """Let go of the pages of a stream's quaternions before its last sample at or before time ``t``
    (a window's last frame: the next window needs that sample and those after it)."""
    release(stream.quat, int(np.searchsorted(stream.time, t, side="right")) - 1)


class Settle:
    """What ingest does with each file's streams as soon as it is read (:func:`~.parallel.map_in_order`'s ``settle``).

    Its long orientation streams are spilled (:func:`spill_streams`), and a clock or line numbers
    equal, bit for bit, to an earlier stream's (the MT Manager or DOT files of one station) are
    that stream's array: the copy is let go of before the next file is read, so its memory serves
    that file rather than staying with the process as freed memory it keeps.
    """

    def __init__(self) -> None:
        self._seen: list[np.ndarray] = []

    def _shared(self, a):
        if not isinstance(a, np.ndarray) or a.ndim != 1 or not a.flags.c_contiguous or a.dtype.itemsize != 8:
            return a
        bits = a.view(np.int64)
        same = next((b for b in self._seen if b.shape == a.shape and b.dtype == a.dtype
                     and np.array_equal(b.view(np.int64), bits)), None)
        if same is None:
            self._seen.append(a)
            return a
        return same

    def __call__(self, streams: list) -> list:
        return [replace(s, time=self._shared(s.time), place=self._shared(s.place)) for s in spill_streams(streams)]
