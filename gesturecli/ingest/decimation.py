"""Bounded decimation of long streams, vectorised (``--steps`` > 0), and the streaming readers' sinks.

:class:`DecimatingAccumulator` keeps any stream in at most ``capacity``
rows, evenly spaced by sample number, and what needs the native rate in a
:class:`NativeRate`. Samples are added in blocks (:meth:`~DecimatingAccumulator.extend`)
and cleaned with numpy, with the same result as adding them one at a time.
:class:`StreamSinks` is where a file reader puts its streams a block at a
time: every sample, or decimated while read as :func:`bound_stream`
decimates a stream read whole; :func:`read_streamed` reads a file again whole
when streaming meets what only the whole file decides (:class:`WholeRead`).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

#: Samples :meth:`DecimatingAccumulator.append` holds before cleaning them as one block.
_PENDING = 1024


@dataclass(frozen=True)
class NativeRate:
    """What a decimated stream keeps of its native rate (``info["native"]``).

    Attributes
    ----------
    step : float
        Nominal sample period of the whole stream (s): the mean step outside gaps, refined
        by the span as :func:`~.joint_angles.nominal_step` refines its median step.
    gap_time, gap_duration : ndarray, shape (g,)
        Time (s, on the stream's clock) of the valid sample before each native step longer
        than the gap threshold, and that step.
    gap_place : ndarray of int, shape (g,)
        Message number of the sample before each gap.
    invalid : tuple of (int, int, str)
        Samples with a NaN or zero-norm quaternion: count, first place, ``"NaN"`` or ``"zero-norm"``.
    repeated : tuple of (int, int)
        Repeated timestamps dropped: count and place of the first.
    backwards : tuple of (int, float, float) or None
        First time going backwards: place, its time and the previous one (s after the start).
    samples : int
        Valid samples of the whole stream.
    """

    step: float
    gap_time: np.ndarray
    gap_duration: np.ndarray
    gap_place: np.ndarray
    invalid: tuple = (0, 0, "")
    repeated: tuple = (0, 0)
    backwards: tuple | None = None
    samples: int = 0




class DecimatingAccumulator:
    """Bounded store of one orientation stream: full rate while short, evenly decimated when long.

    Samples go into buffers of ``capacity`` rows. The first ``capacity``
    samples are kept raw, so a stream that fits is returned exactly as read.
    When the buffers fill, the stream is cleaned on the fly (NaN and
    zero-norm quaternions and repeated timestamps dropped and counted, time
    checked), its first ``head`` valid samples stay at full rate (the
    calibration frames), and the others are kept one in ``stride``: when the
    buffers fill again every other kept sample is dropped and the stride
    doubles (bounded decimation), so any stream holds at most ``capacity``
    samples evenly spaced by sample number, plus its last one. What needs
    the native rate is kept aside in a :class:`NativeRate`: the nominal step
    and every step longer than ``factor`` of them (the gaps), the counts of
    dropped samples and the first time going backwards.

    Parameters
    ----------
    capacity : int
        Rows kept (at least 64).
    head : int, optional
        Leading valid samples kept at full rate once decimating; default
        ``min(1000, capacity // 4)`` (10 s at 100 Hz: the calibration frames
        and the streams' different starts).
    factor : float
        A native step longer than ``factor`` nominal steps is a gap
        (:data:`~.joint_angles.GAP_FACTOR`).
    extra : int
        Columns carried with each quaternion and kept with it (a reader's own
        float times): :meth:`extend` then takes rows of ``4 + extra``.
    """

    def __init__(self, capacity: int, head: int | None = None, factor: float = 1.5, extra: int = 0) -> None:
        self.capacity = max(int(capacity), 64)
        self.head = min(1000, self.capacity // 4) if head is None else min(int(head), self.capacity // 2)
        self.factor = factor
        self.width = 4 + int(extra)
        self.ns = np.empty(self.capacity, dtype=np.int64)
        self.quat = np.empty((self.capacity, self.width))
        self.place = np.empty(self.capacity, dtype=np.int64)
        self.n = 0          # rows stored
        self.seen = 0       # samples given
        self.native: dict | None = None  # the on-the-fly state once decimating
        self._pending: list = []

    def __len__(self) -> int:
        return self.seen + len(self._pending)

    def append(self, ns: int, quat) -> None:
        """Add one sample (time in ns, quaternion ``x y z w``); its place is its 1-based number."""
        self._pending.append((ns, *quat))
        if len(self._pending) >= _PENDING:
            self._flush()

    def _flush(self) -> None:
        if self._pending:
            rows, self._pending = self._pending, []
            ns = np.array([r[0] for r in rows], dtype=np.int64)
            self.extend(ns, np.array([r[1:] for r in rows], dtype=float).reshape(-1, self.width))

    def extend(self, ns: np.ndarray, quat: np.ndarray, place: np.ndarray | None = None) -> None:
        """Add samples: times (ns), shape (k,), quaternions ``x y z w``, shape (k, 4 + extra).

        The same as :meth:`append` of each sample in turn. ``place``, shape
        (k,), numbers the samples (line or frame numbers, at least 0, in the
        counts and gaps of :class:`NativeRate`); default their 1-based numbers.
        """
        self._flush()
        ns, quat = np.asarray(ns, dtype=np.int64), np.asarray(quat, dtype=float).reshape(-1, self.width)
        if place is None:
            place = np.arange(self.seen + 1, self.seen + ns.shape[0] + 1, dtype=np.int64)
        else:
            place = np.asarray(place, dtype=np.int64)
        self.seen += ns.shape[0]
        if self.native is None:
            take = min(self.capacity - self.n, ns.shape[0])
            end = self.n + take
            self.ns[self.n:end], self.quat[self.n:end], self.place[self.n:end] = ns[:take], quat[:take], place[:take]
            self.n = end
            if take == ns.shape[0]:
                return
            ns, quat, place = ns[take:], quat[take:], place[take:]
            self._start_decimating()
        self._add_clean(ns, quat, place)

    def _start_decimating(self) -> None:
        """Clean the raw buffers and set up the native-rate bookkeeping (the median step)."""
        st = self.native = {"prev": None, "valid": 0, "invalid": [0, 0, ""], "repeated": [0, 0],
                            "backwards": None, "gaps": [], "stride": 1, "steps": []}
        ns, quat, place = self.ns[:self.n].copy(), self.quat[:self.n].copy(), self.place[:self.n].copy()
        self.n = 0
        self._add_clean(ns, quat, place, collect=True)
        steps = st.pop("steps")
        steps = np.concatenate(steps) if steps else np.zeros((0, 3), dtype=np.int64)
        st["median_ns"] = float(np.median(steps[:, 1] / 1e9)) * 1e9 if steps.shape[0] else 0.0
        big = steps[:, 1] > 0.9 * self.factor * st["median_ns"]
        st["gaps"] = [tuple(g) for g in steps[big].tolist()]
        st["sum"] = int(steps[~big, 1].sum())
        st["count"] = int(np.count_nonzero(~big))

    def _add_clean(self, ns: np.ndarray, quat: np.ndarray, place: np.ndarray, collect: bool = False) -> None:
        """Count and drop invalid, repeated and backward samples, record the steps, keep one in stride."""
        st = self.native
        norm2 = quat[:, 0] * quat[:, 0] + quat[:, 1] * quat[:, 1] + quat[:, 2] * quat[:, 2] + quat[:, 3] * quat[:, 3]
        bad = ~np.isfinite(norm2) | (norm2 < 1e-12)
        if bad.any():
            first = int(np.argmax(bad))
            rec = st["invalid"]
            if not rec[0]:
                rec[1], rec[2] = int(place[first]), ("zero-norm" if np.isfinite(norm2[first]) else "NaN")
            rec[0] += int(np.count_nonzero(bad))
            ns, quat, place = ns[~bad], quat[~bad], place[~bad]
        if not ns.shape[0]:
            return
        ns, quat, place, steps, prev_place = self._accepted(ns, quat, place)
        if collect:
            st["steps"].append(np.stack([ns - steps, steps, prev_place], axis=1)[prev_place >= 0])
        elif steps.shape[0]:
            has = prev_place >= 0
            big = has & (steps > 0.9 * self.factor * st["median_ns"])
            st["gaps"].extend((int(a), int(b), int(c)) for a, b, c in zip(ns[big] - steps[big], steps[big],
                                                                          prev_place[big]))
            st["sum"] += int(steps[has & ~big].sum())
            st["count"] += int(np.count_nonzero(has & ~big))
        if ns.shape[0]:
            st["prev"] = (int(ns[-1]), quat[-1].copy(), int(place[-1]))
            self._keep(ns, quat, place)

    def _accepted(self, ns, quat, place):
        """The samples later than every earlier one (others counted as repeated or backwards).

        Returns the accepted samples, their step from the previous accepted
        one and its place (-1 for the very first sample, which has none).
        """
        st = self.native
        prev = st["prev"]
        before = np.maximum.accumulate(np.r_[prev[0] if prev is not None else ns[0] - 1, ns])[:-1]
        accept = ns > before
        if prev is None:
            accept[0] = True
        rejected = np.flatnonzero(~accept)
        if rejected.size:
            back = rejected[ns[rejected] < before[rejected]]
            if back.size and st["backwards"] is None:
                i = int(back[0])
                st["backwards"] = (int(place[i]), int(ns[i]), int(before[i]))
            same = rejected[ns[rejected] == before[rejected]]
            if same.size:
                rep = st["repeated"]
                if not rep[0]:
                    rep[1] = int(place[same[0]])
                rep[0] += int(same.size)
        idx = np.flatnonzero(accept)
        ns, quat, place = ns[idx], quat[idx], place[idx]
        prev_place = np.r_[prev[2] if prev is not None else -1, place[:-1]]
        steps = ns - before[idx]
        return ns, quat, place, steps, prev_place

    def _keep(self, ns: np.ndarray, quat: np.ndarray, place: np.ndarray) -> None:
        """Store one accepted sample in ``stride`` (all of the first ``head``), halving when full."""
        st = self.native
        j = st["valid"] + np.arange(ns.shape[0])
        st["valid"] += ns.shape[0]
        cand = np.flatnonzero((j < self.head) | ((j - self.head) % st["stride"] == 0))
        while cand.size:
            take = min(self.capacity - self.n, cand.size)
            rows, end = cand[:take], self.n + take
            self.ns[self.n:end], self.quat[self.n:end], self.place[self.n:end] = ns[rows], quat[rows], place[rows]
            self.n, cand = end, cand[take:]
            if not cand.size:
                break
            keep = np.r_[np.arange(self.head), np.arange(self.head, self.n, 2)]
            k = keep.size
            self.ns[:k], self.quat[:k], self.place[:k] = self.ns[keep], self.quat[keep], self.place[keep]
            self.n = k
            st["stride"] *= 2
            cand = cand[(j[cand] < self.head) | ((j[cand] - self.head) % st["stride"] == 0)]

    def arrays(self, origin_ns: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, NativeRate | None]:
        """The stream so far.

        Parameters
        ----------
        origin_ns : int
            Subtracted from the times before turning them into seconds.

        Returns
        -------
        time : ndarray, shape (T,)
            Seconds since ``origin_ns``.
        quat : ndarray, shape (T, 4)
        place : ndarray of int, shape (T,), or None
            Sample numbers of the kept rows (None when nothing was dropped).
        native : NativeRate or None
            None when the stream fitted in the buffers (returned as given).
        """
        self._flush()
        n, st = self.n, self.native
        ns, quat, place = self.ns[:n], self.quat[:n], self.place[:n]
        if st is None:
            return (ns - origin_ns) / 1e9, quat.copy(), None, None
        last = st["prev"]
        if last is not None and (n == 0 or place[-1] != last[2]):  # keep the last sample
            ns, quat, place = np.r_[ns, last[0]], np.vstack([quat, last[1]]), np.r_[place, last[2]]
        time = (ns - origin_ns) / 1e9
        gaps = np.array([g[:2] for g in st["gaps"]], dtype=np.int64).reshape(-1, 2)
        gap_time = (gaps[:, 0] - origin_ns) / 1e9
        gap_duration = (gaps[:, 0] + gaps[:, 1] - origin_ns) / 1e9 - gap_time
        # the mean step outside gaps (exact integers), then refined like nominal_step
        step = st["sum"] / st["count"] / 1e9 if st["count"] else st["median_ns"] / 1e9
        if time.size > 1 and step > 0:
            count = round(float(time[-1] - time[0]) / step)
            step = float(time[-1] - time[0]) / count if count > 0 else step
        back = st["backwards"]
        if back is not None:
            t0 = float(time[0]) if time.size else 0.0
            back = (back[0], (back[1] - origin_ns) / 1e9 - t0, (back[2] - origin_ns) / 1e9 - t0)
        big = gap_duration > self.factor * step
        native = NativeRate(step=step, gap_time=gap_time[big], gap_duration=gap_duration[big],
                            gap_place=np.array([g[2] for g in st["gaps"]], dtype=np.int64)[big],
                            invalid=tuple(st["invalid"]), repeated=tuple(st["repeated"]),
                            backwards=back, samples=st["valid"])
        return time, quat.copy(), place.copy(), native


def bound_stream(stream, capacity: int | None):
    """An orientation stream read whole, bounded as a bag's Imu stream is while read.

    A stream of more than ``capacity`` samples goes through a
    :class:`DecimatingAccumulator`; the rows it keeps are taken from the
    stream as they were (times, quaternions, places), and its
    :class:`NativeRate` counts name the stream's own places (line or frame
    numbers). Shorter streams, and streams with non-finite times (left to
    the cleaning's checks), are returned unchanged.

    Parameters
    ----------
    stream : OrientationStream
    capacity : int or None
        None keeps every sample.

    Returns
    -------
    OrientationStream
        With ``info["native"]`` when decimated.
    """
    from dataclasses import replace

    time = np.asarray(stream.time, dtype=float)
    if capacity is None or len(stream) <= max(int(capacity), 64) or stream.info.get("native") is not None \
            or not np.all(np.isfinite(time)):
        return stream
    quat = np.asarray(stream.quat, dtype=float)
    acc = DecimatingAccumulator(capacity)
    acc.extend(np.rint(time * 1e9).astype(np.int64), quat)
    _, _, kept, native = acc.arrays(0)
    places = np.asarray(stream.place) if stream.place is not None else np.arange(1, len(stream) + 1)
    rows = kept - 1

    def at(number: int) -> int:
        return int(places[number - 1]) if number else 0

    native = replace(native, gap_place=places[native.gap_place - 1],
                     invalid=(native.invalid[0], at(native.invalid[1]), native.invalid[2]),
                     repeated=(native.repeated[0], at(native.repeated[1])),
                     backwards=None if native.backwards is None else (at(native.backwards[0]),
                                                                       *native.backwards[1:]))
    return replace(stream, time=time[rows], quat=quat[rows], place=places[rows],
                   info={**stream.info, "native": native})


class WholeRead(Exception):
    """A streamed read met what only the whole stream decides (a non-finite time, another clock).

    Raised by a reader while streaming (:class:`StreamSinks`); :func:`read_streamed`
    then reads the file again whole, as it was read before streaming, and bounds it after.
    """


def read_streamed(streamed: Callable[[], list], whole: Callable[[], list]) -> list:
    """``streamed()``, or ``whole()`` when it raises :class:`WholeRead`.

    The warnings of ``streamed()`` are held back and given once it has
    returned (or failed), so a read begun again warns only once.
    """
    again, out, error = False, None, None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")  # the caller's filters decide what is shown, below
        try:
            out = streamed()
        except WholeRead:
            again = True
        except Exception as exc:  # noqa: BLE001 - raised below, after its warnings
            error = exc
    if again:
        return whole()
    registry: dict = {}
    for w in caught:
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno, registry=registry)
    if error is not None:
        raise error
    return out


class StreamSinks:
    """Where a reader puts the orientation streams of one file as it reads them, in blocks.

    Without ``capacity`` every sample is kept: one time and one place array
    shared by the streams and one quaternion array each, grown in place
    (:class:`GrowingArray`), so memory is the output's. With
    ``capacity`` each stream goes through a :class:`DecimatingAccumulator` as
    it is read, which keeps the reader's own float times beside the quaternions:
    the rows, places and :class:`NativeRate` are those :func:`bound_stream`
    gives of the stream read whole, in memory bounded by ``capacity``.

    Parameters
    ----------
    count : int
        Streams of the file.
    capacity : int or None
        Rows kept per stream (None: all).
    rows : int
        Rows expected (a line count), to size the unbounded arrays once.
    """

    def __init__(self, count: int, capacity: int | None, rows: int = 1024) -> None:
        self.capacity, self.n = capacity, 0
        if capacity is None:
            self._time, self._place = GrowingArray(1, rows), GrowingArray(1, rows, dtype=np.int64)
            self._quat = [GrowingArray(4, rows) for _ in range(count)]
        else:
            self._acc = [DecimatingAccumulator(capacity, extra=1) for _ in range(count)]

    def __len__(self) -> int:
        return self.n

    def extend(self, time: np.ndarray, quats: list, place: np.ndarray) -> None:
        """Add a block: times (s), shape (k,); one quaternion array (k, 4) per stream; places (k,).

        Raises
        ------
        WholeRead
            With ``capacity``, on a non-finite time (left to the cleaning of
            the stream read whole, as :func:`bound_stream` leaves it).
        """
        self.n += time.shape[0]
        if self.capacity is None:
            self._time.extend(time)
            self._place.extend(place)
            for sink, q in zip(self._quat, quats):
                sink.extend(q)
            return
        if not np.all(np.isfinite(time)):
            raise WholeRead
        ns = np.rint(time * 1e9).astype(np.int64)
        for acc, q in zip(self._acc, quats):
            acc.extend(ns, np.column_stack([q, time]), place)

    def results(self) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, NativeRate | None]]:
        """(time, quat, place, native) of each stream; ``native`` None when not decimated."""
        if self.capacity is None:
            time, place = self._time.array()[:, 0], self._place.array()[:, 0]
            return [(time, q.array(), place, None) for q in self._quat]
        out = []
        for acc in self._acc:
            acc._flush()
            if acc.native is None:
                rows = acc.quat[:acc.n]
                out.append((rows[:, 4].copy(), rows[:, :4].copy(), acc.place[:acc.n].copy(), None))
            else:
                _, rows, place, native = acc.arrays(0)
                out.append((rows[:, 4].copy(), np.ascontiguousarray(rows[:, :4]), place, native))
        return out


class StepMedian:
    """The median of a clock's positive steps, given its times a block at a time.

    Exactly ``np.median`` of the positive ``np.diff`` of the finite times, from
    the count of each step value (a clock has few distinct steps).
    """

    def __init__(self) -> None:
        self.prev: float | None = None
        self.counts: dict[float, int] = {}

    def add(self, time: np.ndarray) -> None:
        """The next block of times (s), shape (k,)."""
        t = time[np.isfinite(time)]
        if not t.size:
            return
        steps = np.diff(t) if self.prev is None else np.diff(t, prepend=self.prev)
        self.prev = float(t[-1])
        values, counts = np.unique(steps[steps > 0], return_counts=True)
        for v, c in zip(values.tolist(), counts.tolist()):
            self.counts[v] = self.counts.get(v, 0) + c

    def median(self) -> float | None:
        """The median step (s), or None without a positive step."""
        if not self.counts:
            return None
        keys = sorted(self.counts)
        cum = np.cumsum([self.counts[k] for k in keys])
        n = int(cum[-1])

        def at(rank: int) -> float:
            return keys[int(np.searchsorted(cum, rank, side="right"))]

        return at(n // 2) if n % 2 else (at(n // 2 - 1) + at(n // 2)) / 2.0


class GrowingArray:
    """Rows accumulated in one buffer grown in place (amortised O(1) appends, no second copy).

    Readers accumulate samples here instead of keeping one Python object per
    message. The buffer grows by a quarter of its size with ``realloc``
    (:meth:`numpy.ndarray.resize`, which moves no bytes for large buffers), and
    :meth:`array` shrinks it to the rows given and returns it: memory is the
    bytes of the rows plus at most a quarter of them while reading, and the rows
    once read (never a joined copy). With ``capacity`` the number of rows to
    come (a line count), the buffer never grows.

    Parameters
    ----------
    width : int
        Columns per row.
    capacity : int
        Rows of the first buffer.
    dtype : numpy dtype
    """

    def __init__(self, width: int, capacity: int = 1024, dtype=float) -> None:
        self._width, self._dtype = width, dtype
        self._buf = np.empty((max(int(capacity), 16), width), dtype=dtype)
        self._n = 0
        self._shared = False  # the buffer was returned by array(): grow a copy

    def append(self, row) -> None:
        """Add one row."""
        if self._n == self._buf.shape[0]:
            self._grow(self._n + 1)
        self._buf[self._n] = row
        self._n += 1

    def extend(self, rows: np.ndarray) -> None:
        """Add several rows, shape (k, width)."""
        rows = np.asarray(rows, dtype=self._dtype).reshape(-1, self._width)
        end = self._n + rows.shape[0]
        if end > self._buf.shape[0]:
            self._grow(end)
        self._buf[self._n:end] = rows
        self._n = end

    def _grow(self, need: int) -> None:
        size = max(need, self._buf.shape[0] + self._buf.shape[0] // 4, 16)
        if self._shared:
            buf = np.empty((size, self._width), dtype=self._dtype)
            buf[:self._n] = self._buf[:self._n]
            self._buf, self._shared = buf, False
        else:
            self._buf.resize((size, self._width), refcheck=False)

    def __len__(self) -> int:
        return self._n

    def array(self) -> np.ndarray:
        """The rows so far, shape (n, width): the buffer itself, shrunk to them (no copy)."""
        if not self._shared and self._buf.shape[0] != self._n:
            self._buf.resize((self._n, self._width), refcheck=False)
        self._shared = True
        return self._buf[:self._n]
