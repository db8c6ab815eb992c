"""Clocks and gaps: streams resampled on one clock, short gaps bridged and reported, long ones refused.

:func:`align_streams` resamples sensor streams by Slerp (:func:`slerp_at`),
:func:`align_joint_streams` kinesthetic encoder streams linearly, both on
:func:`common_clock` with the gaps of :func:`find_gaps`. Pure maths, no file I/O.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from gesturecli.errors import DataError
from gesturecli.ingest.cardan import CONJUGATE, compose_quat
from gesturecli.ingest.streams import JointStream, OrientationStream

if TYPE_CHECKING:  # scipy is imported where it is used: joint logs do without it (start-up)
    from scipy.spatial.transform import Rotation

#: Default longest gap (s) bridged by interpolation.
DEFAULT_MAX_GAP = 0.25
#: A step longer than this many nominal sample periods is a gap.
GAP_FACTOR = 1.5

# ----------------------------------------------------------------------------- clocks and gaps


@dataclass(frozen=True)
class Gap:
    """A stretch of a stream without samples.

    Attributes
    ----------
    stream : str
        Stream label (name and file).
    start, duration : float
        Time of the last sample before the gap, relative to the stream's
        first sample, and the time to the next sample (s).
    place : str
        Place in the file of the sample before the gap.
    """

    stream: str
    start: float
    duration: float
    place: str


def nominal_step(time: np.ndarray) -> float:
    """The stream's sample period (s).

    The median time step, refined to the span divided by the whole number of
    such steps it holds, so that timestamp jitter does not bias the clock.
    The steps are the one temporary of the time's length (the median
    partitions them in place).
    """
    t = np.asarray(time, dtype=float)
    steps = np.diff(t)
    if not steps.size:
        return float("nan")
    med = float(np.median(steps, overwrite_input=True))
    if not med > 0:
        return med
    count = round(float(t[-1] - t[0]) / med)
    return float(t[-1] - t[0]) / count if count > 0 else med


def stream_step(stream: OrientationStream | JointStream) -> float:
    """A stream's native sample period: :func:`nominal_step` of its times, or the one kept
    by a decimating reader (``info["native"]``, :class:`~.streams.NativeRate`)."""
    native = getattr(stream, "info", {}).get("native")
    return native.step if native is not None else nominal_step(stream.time)


def find_gaps(stream: OrientationStream | JointStream, t0: float, t1: float,
              step: float | None = None, factor: float = GAP_FACTOR) -> list[Gap]:
    """Gaps of a stream between times t0 and t1: steps longer than ``factor`` periods.

    Parameters
    ----------
    stream : OrientationStream or JointStream
        With strictly increasing time.
    t0, t1 : float
        Only gaps overlapping [t0, t1] are returned.
    step : float, optional
        Nominal period; default :func:`nominal_step`.
    factor : float

    Returns
    -------
    list of Gap
    """
    t = np.asarray(stream.time, dtype=float)
    native = getattr(stream, "info", {}).get("native")
    if native is not None:  # decimated: the gaps were found at the native rate while reading
        step = native.step if step is None else step
        end = native.gap_time + native.gap_duration
        idx = np.flatnonzero((native.gap_duration > factor * step) & (end > t0) & (native.gap_time < t1))
        return [Gap(stream.label, float(native.gap_time[i] - t[0]), float(native.gap_duration[i]),
                    f"{stream.place_label} {int(native.gap_place[i])}") for i in idx]
    step = nominal_step(t) if step is None else step
    dt = np.diff(t)
    idx = np.flatnonzero((dt > factor * step) & (t[1:] > t0) & (t[:-1] < t1))
    return [Gap(stream.label, float(t[i] - t[0]), float(dt[i]), stream.where(int(i))) for i in idx]


@dataclass(frozen=True)
class Aligned:
    """Streams resampled on one clock.

    Attributes
    ----------
    time : ndarray, shape (T,)
        The common clock (s, on the recordings' clock).
    orientations : dict of str to Rotation
        Stream key -> orientations at ``time``.
    rate : float
        Samples per second of the common clock.
    gaps : list of Gap
        Gaps bridged by interpolation.
    """

    time: np.ndarray
    orientations: dict
    rate: float
    gaps: list


def common_clock(streams: Sequence, rate: float | None = None) -> np.ndarray:
    """Equally spaced times covering the span all streams share.

    Parameters
    ----------
    streams : sequence of OrientationStream or JointStream
    rate : float, optional
        Samples per second; default the fastest stream's nominal rate.

    Returns
    -------
    ndarray, shape (T,)

    Raises
    ------
    DataError
        When the streams do not overlap for at least two samples.
    """
    t0 = max(float(s.time[0]) for s in streams)
    t1 = min(float(s.time[-1]) for s in streams)
    step = 1.0 / rate if rate else min(stream_step(s) for s in streams)
    if not np.isfinite(step) or step <= 0:
        raise DataError("cannot find the streams' sample rate (fewer than two samples)")
    if t1 - t0 < step:
        spans = "; ".join(f"{s.label}: {float(s.time[0]):.6g} to {float(s.time[-1]):.6g} s"
                          for s in streams)
        raise DataError(f"the streams do not overlap in time ({spans}); they must be recorded "
                        "together, on one clock")
    n = int(np.floor((t1 - t0) / step + 1e-3)) + 1  # tolerate clock jitter; ends are clipped
    return t0 + step * np.arange(n)


def _check_gaps(streams: Sequence, t0: float, t1: float, max_gap: float) -> list[Gap]:
    gaps: list[Gap] = []
    for s in streams:
        found = find_gaps(s, t0, t1)
        long = [g for g in found if g.duration > max_gap]
        if long:
            g = max(long, key=lambda g: g.duration)
            raise DataError(
                f"{g.stream}: no data for {g.duration:.3g} s after {g.place} "
                f"({g.start:.6g} s after its start), longer than the longest gap bridged "
                f"(--max-gap {max_gap:g} s); cut the recording or raise --max-gap"
            )
        gaps.extend(found)
    return gaps


def clock_and_gaps(streams: Sequence, *, rate: float | None = None,
                   max_gap: float = DEFAULT_MAX_GAP) -> tuple[np.ndarray, list[Gap]]:
    """The common clock of streams (:func:`common_clock`) and their gaps on it.

    Raises
    ------
    DataError
        When the streams do not overlap or a gap is longer than ``max_gap``.
    """
    grid = common_clock(streams, rate)
    return grid, _check_gaps(streams, float(grid[0]), float(grid[-1]), max_gap)


def slerp_window(t: np.ndarray, times: np.ndarray) -> tuple[np.ndarray, int, int]:
    """``times`` clipped to ``[t[0], t[-1]]``, and the samples ``lo:hi`` of ``t`` that
    :func:`slerp_at` interpolates between: from the last at or before the first time to
    the first at or after the last one (at least two samples when ``t`` has them)."""
    times = np.clip(np.asarray(times, dtype=float), t[0], t[-1])
    lo = max(int(np.searchsorted(t, times[0], side="right")) - 1, 0)
    hi = min(int(np.searchsorted(t, times[-1], side="left")) + 1, t.shape[0])
    if hi - lo < 2:
        lo, hi = max(0, min(lo, t.shape[0] - 2)), min(t.shape[0], max(lo, 0) + 2)
    return times, lo, hi


def slerp_at(stream: OrientationStream, times: np.ndarray) -> Rotation:
    """A stream's orientation at ``times`` by Slerp between its neighbouring samples.

    ``R(t) = R_i exp(alpha log(R_i^T R_{i+1}))``, ``alpha = (t - t_i) / (t_{i+1} - t_i)``:
    scipy's ``Slerp`` on the samples around ``times`` (the first of them at or
    before ``times[0]``), computed only for the intervals the times fall in, with
    scipy's own arithmetic (:func:`compose`, ``as_rotvec``, ``from_rotvec``), so
    the result is the same bits as ``Slerp`` at a fraction of its cost on long
    streams (tests/test_ingest_joint_angles.py keeps ``Slerp`` as the reference).
    Times outside the stream are clipped to its ends.

    Parameters
    ----------
    stream : OrientationStream
        Cleaned (strictly increasing time, unit quaternions).
    times : ndarray, shape (n,)
        Increasing.

    Returns
    -------
    Rotation, length n
    """
    from scipy.spatial.transform import Rotation

    t = stream.time
    times, lo, hi = slerp_window(t, times)
    if hi - lo < 2:
        raise ValueError("`rotations` must be a sequence of at least 2 rotations.")
    ind = np.searchsorted(t[lo:hi], times) - 1  # Slerp's interval rule on the samples lo..hi-1
    ind[times == t[lo]] = 0
    if ind.size and (int(ind.min()) < 0 or int(ind.max()) > hi - lo - 2):
        raise ValueError(f"Interpolation times must be within the range [{t[lo]}, {t[hi - 1]}], both inclusive.")
    ind += lo
    alpha = (times - t[ind]) / (t[ind + 1] - t[ind])
    start = Rotation.from_quat(stream.quat[ind]).as_quat()
    step = compose_quat(start * CONJUGATE, Rotation.from_quat(stream.quat[ind + 1]).as_quat())
    rotvec = Rotation(step, normalize=False, copy=False).as_rotvec()
    turn = Rotation.from_rotvec(rotvec * alpha[:, None]).as_quat()
    return Rotation(compose_quat(start, turn), normalize=False, copy=False)


def align_streams(streams: Mapping[str, OrientationStream], *, rate: float | None = None,
                  max_gap: float = DEFAULT_MAX_GAP) -> Aligned:
    """Resample orientation streams on one clock by spherical linear interpolation.

    The common clock spans the time all streams share (by their timestamps,
    not their row numbers), at ``rate`` or the fastest stream's rate. Each
    stream is interpolated with Slerp (constant angular velocity between
    consecutive samples, :func:`slerp_at`). Gaps (steps longer than 1.5
    sample periods, such as dropped packets or rows without a valid
    orientation) up to ``max_gap`` seconds are bridged and reported; longer
    ones are refused.

    Parameters
    ----------
    streams : mapping of str to OrientationStream
        Cleaned streams (:func:`~gesturecli.ingest.streams.clean_orientation_stream`).
    rate : float, optional
        Samples per second of the common clock.
    max_gap : float
        Longest gap bridged, seconds.

    Returns
    -------
    Aligned

    Raises
    ------
    DataError
        When the streams do not overlap, or a gap is longer than ``max_gap``
        (naming the file, place and duration).
    """
    if not streams:
        raise DataError("no orientation stream to align")
    grid, gaps = clock_and_gaps(list(streams.values()), rate=rate, max_gap=max_gap)
    out = {key: slerp_at(s, grid) for key, s in streams.items()}
    step = float(grid[1] - grid[0]) if grid.size > 1 else float("nan")
    return Aligned(time=grid, orientations=out, rate=1.0 / step, gaps=gaps)


def align_joint_streams(streams: Sequence[JointStream], *, rate: float | None = None,
                        max_gap: float = DEFAULT_MAX_GAP) -> tuple[np.ndarray, np.ndarray, list[Gap]]:
    """Resample joint-encoder streams on one clock by linear interpolation.

    Same clock and gap rules as :func:`align_streams`.

    Parameters
    ----------
    streams : sequence of JointStream
    rate : float, optional
    max_gap : float

    Returns
    -------
    time : ndarray, shape (T,)
    positions : ndarray, shape (T, n_streams)
    gaps : list of Gap
    """
    if not streams:
        raise DataError("no joint stream to align")
    grid = common_clock(streams, rate)
    gaps = _check_gaps(streams, float(grid[0]), float(grid[-1]), max_gap)
    pos = np.column_stack([np.interp(grid, s.time, s.position) for s in streams])
    return grid, pos, gaps
