"""What the readers return: orientation streams and joint-encoder streams.

A reader turns a file into a list of :class:`OrientationStream` (one per
sensor or body segment) or of :class:`JointStream` (one per encoder). They
carry their own clock (seconds, strictly increasing after
:func:`clean_orientation_stream`), the file they came from and, for each
sample, its place in the file (a line or message number) so that later
errors can point at it.

Quaternions are stored scalar-last ``(x, y, z, w)``, scipy's convention;
readers of scalar-first formats (Xsens) reorder them.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from gesturecli.errors import DataError
from gesturecli.ingest.decimation import (  # noqa: F401 - re-exported: what the readers fill
    DecimatingAccumulator,
    GrowingArray,
    NativeRate,
)


class _Located:
    """Length, label and sample places shared by the stream classes."""

    def __len__(self) -> int:
        return int(self.time.shape[0])

    @property
    def label(self) -> str:
        """``name (source)`` for messages."""
        return f"{self.name} ({self.source})" if self.source else self.name

    def where(self, i: int) -> str:
        """Human place of sample ``i``: ``"line 42"``, or its 1-based number without places."""
        if self.place is not None and 0 <= i < len(self.place):
            return f"{self.place_label} {int(self.place[i])}"
        return f"{self.place_label} {i + 1}"


@dataclass(frozen=True)
class OrientationStream(_Located):
    """Absolute orientations of one sensor or segment over time.

    Parameters
    ----------
    name : str
        Sensor id, topic, frame_id, MVN label or CSV prefix.
    time : ndarray, shape (T,)
        Seconds on the recording's clock.
    quat : ndarray, shape (T, 4)
        Sensor-to-global orientation, scalar-last ``(x, y, z, w)``; rows may
        be NaN or zero before cleaning.
    source : str
        File (or folder) it was read from.
    place : ndarray of int, shape (T,), optional
        Line or message number of each sample in the file; None means the
        samples are numbered 1, 2, ... in the file.
    place_label : str
        What :attr:`place` counts: ``"line"``, ``"message"``, ``"frame"``, ``"row"``.
    aliases : tuple of str
        Other names the stream may be matched by (file name, frame_id, ...).
    segment : str
        Body segment, once mapped by the skeleton.
    info : dict
        Reader notes (time source, sample rate, orientation columns, ...).
    time_origin_ns : int, optional
        Absolute time (ns) that ``time`` counts from, when known (bags).
    """

    name: str
    time: np.ndarray
    quat: np.ndarray
    source: str = ""
    place: np.ndarray | None = None
    place_label: str = "sample"
    aliases: tuple[str, ...] = ()
    segment: str = ""
    info: dict = field(default_factory=dict)
    time_origin_ns: int | None = None

    def rotations(self):
        """The orientations as a scipy ``Rotation`` of length T."""
        from scipy.spatial.transform import Rotation

        return Rotation.from_quat(self.quat)


@dataclass(frozen=True)
class JointStream(_Located):
    """One joint encoder's angle over time (kinesthetic recordings).

    Parameters
    ----------
    name : str
        Joint name in the log (before renaming by the skeleton).
    time : ndarray, shape (T,)
        Seconds.
    position : ndarray, shape (T,)
        Radians.
    source : str
    place : ndarray of int, shape (T,), optional
    place_label : str
    time_origin_ns : int, optional
        Absolute time (ns) that ``time`` counts from, when known (bags).
    info : dict
        Reader notes (time source, ...).
    """

    name: str
    time: np.ndarray
    position: np.ndarray
    source: str = ""
    place: np.ndarray | None = None
    place_label: str = "sample"
    time_origin_ns: int | None = None
    info: dict = field(default_factory=dict)



class NoOrientationError(DataError):
    """An IMU stream that carries no orientation (all-zero quaternions or covariance[0] = -1)."""


def check_time(stream, time: np.ndarray) -> np.ndarray:
    """Indices to keep so that time is finite and strictly increasing.

    Non-finite times are dropped and repeated timestamps keep their first
    sample, each with a warning; a time that goes backwards is an error.

    Parameters
    ----------
    stream : OrientationStream or JointStream
        For the messages (label and places).
    time : ndarray, shape (T,)

    Returns
    -------
    ndarray of int
        Indices of the samples to keep.

    Raises
    ------
    DataError
        When time goes backwards, naming the file and the place.
    """
    keep = np.flatnonzero(np.isfinite(time))
    if keep.size < time.size:
        bad = int(np.flatnonzero(~np.isfinite(time))[0])
        warnings.warn(f"{stream.label}: {time.size - keep.size} sample(s) without a valid time "
                      f"dropped (first at {stream.where(bad)})", stacklevel=2)
    t = time[keep]
    steps = np.diff(t)
    if np.any(steps < 0):
        k = int(np.flatnonzero(steps < 0)[0])
        raise DataError(
            f"{stream.label}: time goes backwards at {stream.where(int(keep[k + 1]))} "
            f"({t[k + 1] - t[0]:.6g} s after the start, following {t[k] - t[0]:.6g} s); "
            "the recording's timestamps are not monotonic"
        )
    dup = np.flatnonzero(steps == 0)
    if dup.size:
        warnings.warn(f"{stream.label}: {dup.size} repeated timestamp(s) dropped (first at "
                      f"{stream.where(int(keep[dup[0] + 1]))})", stacklevel=2)
        keep = np.delete(keep, dup + 1)
    return keep


def clean_orientation_stream(stream: OrientationStream, min_samples: int = 2) -> OrientationStream:
    """Drop unusable samples of an orientation stream and normalise its quaternions.

    Rows whose quaternion has a NaN or a near-zero norm are dropped (they
    become gaps, bridged or refused by the alignment), with a warning giving
    their number and the first place; quaternions are normalised; times are
    checked by :func:`check_time`.

    Parameters
    ----------
    stream : OrientationStream
    min_samples : int
        Fewest valid samples accepted.

    Returns
    -------
    OrientationStream
        With finite unit quaternions and strictly increasing time.

    Raises
    ------
    NoOrientationError
        When every quaternion is zero (the device gives no orientation).
    DataError
        When fewer than ``min_samples`` valid samples remain or time goes backwards.
    """
    if stream.info.get("native") is not None:
        return _check_decimated(stream, min_samples)
    quat = np.asarray(stream.quat, dtype=float)
    time = np.asarray(stream.time, dtype=float)
    if quat.ndim != 2 or quat.shape[1] != 4 or quat.shape[0] != time.shape[0]:
        raise DataError(f"{stream.label}: orientation array has shape {quat.shape} for "
                        f"{time.shape[0]} times")
    with np.errstate(over="ignore", invalid="ignore"):
        norm = np.linalg.norm(quat, axis=1)
    finite = np.all(np.isfinite(quat), axis=1) & np.isfinite(norm)
    zero = finite & (norm < 1e-6)
    if len(stream) and np.all(zero):
        raise NoOrientationError(
            f"{stream.label}: every orientation quaternion is zero: this stream carries no "
            "orientation (raw IMU data); record a fused orientation (e.g. run an orientation "
            "filter such as imu_filter_madgwick) or use another topic"
        )
    valid = finite & ~zero
    sub = stream
    if not np.all(valid):
        bad = int(np.flatnonzero(~valid)[0])
        what = "NaN" if not finite[bad] else "zero-norm"
        warnings.warn(f"{stream.label}: {int(np.sum(~valid))} sample(s) with a NaN or zero-norm "
                      f"quaternion dropped (first at {stream.where(bad)}, {what})", stacklevel=2)
        idx = np.flatnonzero(valid)
        sub = replace(stream, time=time[idx], quat=quat[idx], place=_places(stream)[idx])
        norm = norm[idx]
    keep = check_time(sub, sub.time)
    if keep.size < min_samples:
        raise DataError(f"{stream.label}: only {keep.size} valid orientation sample(s), "
                        f"at least {min_samples} needed")
    if keep.size < len(sub):
        sub = replace(sub, time=sub.time[keep], quat=sub.quat[keep], place=_places(sub)[keep])
        norm = norm[keep]
    if np.max(np.abs(norm - 1.0)) > 1e-12:  # copy only when some quaternion is not unit
        sub = replace(sub, quat=sub.quat / norm[:, None])
    return replace(sub, time=np.asarray(sub.time, dtype=float), quat=np.asarray(sub.quat, dtype=float))


def _check_decimated(stream: OrientationStream, min_samples: int) -> OrientationStream:
    """:func:`clean_orientation_stream` of a stream cleaned while read (``info["native"]``).

    Its decimated rows are already valid and strictly increasing; the
    warnings and errors are those of the whole stream, from the counts kept
    in its :class:`NativeRate`.
    """
    native = stream.info["native"]
    count, place, what = native.invalid
    if count:
        warnings.warn(f"{stream.label}: {count} sample(s) with a NaN or zero-norm quaternion dropped "
                      f"(first at {stream.place_label} {place}, {what})", stacklevel=3)
    _check_native_clock(stream, native, "orientation", min_samples)
    # rows joined from other files (split bags) were not cleaned while read
    return replace(clean_orientation_stream(_without_native(stream), min_samples), info=stream.info)


def _without_native(stream):
    """The stream without its :class:`NativeRate` (``info["native"]``), to clean its rows as read whole."""
    return replace(stream, info={k: v for k, v in stream.info.items() if k != "native"})


def _check_native_clock(stream, native, what: str, min_samples: int) -> None:
    """The time checks of :func:`check_time` and the sample count, from a :class:`NativeRate`'s counts."""
    if native.backwards is not None:
        place, t_bad, t_prev = native.backwards
        raise DataError(
            f"{stream.label}: time goes backwards at {stream.place_label} {place} "
            f"({t_bad:.6g} s after the start, following {t_prev:.6g} s); "
            "the recording's timestamps are not monotonic"
        )
    count, place = native.repeated
    if count:
        warnings.warn(f"{stream.label}: {count} repeated timestamp(s) dropped (first at "
                      f"{stream.place_label} {place})", stacklevel=3)
    if native.samples < min_samples:
        raise DataError(f"{stream.label}: only {native.samples} valid {what} sample(s), "
                        f"at least {min_samples} needed")


def _places(stream) -> np.ndarray:
    """Place numbers of a stream's samples (1-based sample numbers when it has none)."""
    if stream.place is not None:
        return np.asarray(stream.place)
    return np.arange(1, len(stream) + 1)


def clean_joint_stream(stream: JointStream, min_samples: int = 2) -> JointStream:
    """Drop samples with NaN positions or times and check time; see :func:`clean_orientation_stream`.

    A stream decimated while read (``info["native"]``, JointState topics with
    ``--steps`` > 0) gives the warnings and errors of the whole stream, from
    the counts its :class:`NativeRate` kept.
    """
    native = stream.info.get("native")
    if native is not None:
        count, place, _ = native.invalid
        if count and native.samples:
            warnings.warn(f"{stream.label}: {count} NaN position(s) dropped (first at {stream.place_label} "
                          f"{place})", stacklevel=2)
        _check_native_clock(stream, native, "position", min_samples)
        return replace(clean_joint_stream(_without_native(stream), min_samples), info=stream.info)
    pos = np.asarray(stream.position, dtype=float)
    time = np.asarray(stream.time, dtype=float)
    finite = np.isfinite(pos)
    if not np.all(finite) and np.any(finite):
        bad = int(np.flatnonzero(~finite)[0])
        warnings.warn(f"{stream.label}: {int(np.sum(~finite))} NaN position(s) dropped "
                      f"(first at {stream.where(bad)})", stacklevel=2)
    idx = np.flatnonzero(finite)
    sub = replace(stream, time=time[idx], position=pos[idx],
                  place=None if stream.place is None else np.asarray(stream.place)[idx])
    keep = check_time(sub, sub.time)
    if keep.size < min_samples:
        raise DataError(f"{stream.label}: only {keep.size} valid position sample(s), "
                        f"at least {min_samples} needed")
    return replace(sub, time=sub.time[keep], position=sub.position[keep],
                   place=None if sub.place is None else sub.place[keep])

