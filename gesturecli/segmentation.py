"""Cutting a take into its repetitions: rest to rest, periodic, by example (issue 27).

A take is one recording of a gesture performed several times. Three ways to find the
repetitions in its joint angles ``theta`` (T frames, J recorded joints, radians):

* :func:`rest_to_rest`: the joint speed ``||d theta / dt||`` stays below a threshold for a
  while between repetitions (:func:`smoothed_speed`, :func:`rest_runs`);
* :func:`periodic`: cycles from the autocorrelation of the joint angles
  (:func:`autocorrelation`), cut at a consistent phase (the minima of the first principal
  component, :func:`phase_cuts`);
* :func:`by_example`: a demonstration (or a model's reproduction) of the gesture found by
  subsequence dynamic time warping (:func:`subsequence_dtw`, :func:`dtw_matches`).

:func:`segment` chooses among them. Each returns a :class:`Segmentation`: the repetitions as
frame spans, each with a confidence in [0, 1], and the method's own figures.

Pure computation on arrays: no file I/O (``gesturecli segment`` reads and writes the files).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from gesturecli.dtw import TEMPO_BOUNDED, accumulated_cost, backtrack
from gesturecli.errors import DataError, UsageError

#: Default rest threshold: :data:`REST_NOISE` times the stillest speed of the take (the 5th
#: percentile of the smoothed joint speed), within :data:`REST_SHARE` of its typical moving speed
#: (the 95th percentile): below it the performer is at rest.
REST_NOISE = 3.0
REST_SHARE = (0.02, 0.1)
#: Default shortest rest between two repetitions (s).
REST_TIME = 0.2
#: Default shortest repetition (s): shorter motions between rests are twitches, left out.
MIN_DURATION = 0.3
#: Width of the moving average of the joint velocity whose norm finds the rests (s).
SPEED_SMOOTHING = 0.1
#: Least autocorrelation (Pearson, at the period's lag) for a take to count as periodic.
MIN_PERIODIC_CORRELATION = 0.5
#: Fewest cycles of a periodic take: two similar halves of any take correlate at half its length.
MIN_CYCLES = 3
#: Largest mean squared distance of a match to its example, as a share of the example's own
#: variance about its mean posture (a match explains at least 1 - MAX_EXAMPLE_COST of it).
MAX_EXAMPLE_COST = 0.25
#: Least confidence of a method's segmentation for ``auto`` to take it.
MIN_CONFIDENCE = 0.5
METHODS = ("auto", "rest", "periodic", "example")
#: What a low confidence means, per method (the warning's words).
LOW_CONFIDENCE = {
    "rest": "the rests between the repetitions are barely slower than the threshold",
    "periodic": "the cycles differ from one another",
    "example": "the matches are far from the example",
}


@dataclass(frozen=True)
class Repetition:
    """One repetition: frames ``start..end`` of the take (both included) and a confidence in [0, 1]."""

    start: int
    end: int
    confidence: float


@dataclass(frozen=True)
class Segmentation:
    """The repetitions a method found in a take.

    Attributes
    ----------
    method : str
        ``rest``, ``periodic`` or ``example``.
    repetitions : tuple of Repetition
        In time order, not overlapping.
    confidence : float
        Of the whole segmentation, in [0, 1] (see each method).
    detail : dict
        The method's figures (threshold, period, ...), plain numbers and strings.
    """

    method: str
    repetitions: tuple[Repetition, ...]
    confidence: float
    detail: dict = field(default_factory=dict)

    @property
    def cuts(self) -> list[tuple[int, int]]:
        """``(start, end)`` frames of each repetition."""
        return [(r.start, r.end) for r in self.repetitions]


def recorded_angles(angles: np.ndarray) -> np.ndarray:
    """The columns of ``angles`` (T, n_joints) that are finite throughout: the recorded joints."""
    angles = np.asarray(angles, dtype=float)
    keep = np.all(np.isfinite(angles), axis=0)
    if angles.ndim != 2 or not keep.any():
        raise DataError("the take has no joint recorded throughout")
    return angles[:, keep]


def moving_average(x: np.ndarray, width: int) -> np.ndarray:
    """Centred moving average of ``x`` (T,) or (T, J) along its first axis over ``width`` frames
    (made odd; shorter at the ends), same shape."""
    x = np.asarray(x, dtype=float)
    width = max(1, int(width) | 1)
    if width == 1 or x.shape[0] < width:
        return x
    c = np.concatenate([np.zeros((1, *x.shape[1:])), np.cumsum(x, axis=0)])
    half = width // 2
    idx = np.arange(x.shape[0])
    lo, hi = np.maximum(idx - half, 0), np.minimum(idx + half + 1, x.shape[0])
    count = (hi - lo).reshape(-1, *([1] * (x.ndim - 1)))
    return (c[hi] - c[lo]) / count


def joint_speed(time: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Joint speed ``s_t = ||d theta / dt||_2`` over the joints (rad/s), shape (T,).

    Central differences inside, one-sided at the ends (``np.gradient`` on the time axis).

    Parameters
    ----------
    time : ndarray, shape (T,)
    angles : ndarray, shape (T, J)
    """
    return np.linalg.norm(np.gradient(angles, time, axis=0), axis=1)


def smoothed_speed(time: np.ndarray, angles: np.ndarray, width: int) -> np.ndarray:
    """The joint speed of the velocity averaged over ``width`` frames, ``||mean d theta / dt||``, shape (T,).

    The velocity vector is averaged before its norm is taken, so sensor noise averages out (the
    mean of the norms of noisy velocities would not fall below the noise's own speed).
    """
    return np.linalg.norm(moving_average(np.gradient(angles, time, axis=0), width), axis=1)


def rest_runs(resting: np.ndarray, min_frames: int) -> list[tuple[int, int]]:
    """Runs ``[a, b)`` of True in ``resting`` (T,) that last at least ``min_frames`` frames.

    Runs touching the take's start or end count whatever their length.
    """
    r = np.concatenate([[False], np.asarray(resting, dtype=bool), [False]])
    edges = np.flatnonzero(np.diff(r.astype(np.int8)))
    runs = list(zip(edges[::2], edges[1::2]))
    n = resting.shape[0]
    return [(int(a), int(b)) for a, b in runs if b - a >= min_frames or a == 0 or b == n]


def rest_to_rest(time: np.ndarray, angles: np.ndarray, rest_speed: float | None = None,
                 rest_time: float = REST_TIME, min_duration: float = MIN_DURATION) -> Segmentation:
    """Repetitions between rests: the joint speed below ``rest_speed`` for ``rest_time`` or longer.

    The speed (:func:`smoothed_speed`, the velocity averaged over :data:`SPEED_SMOOTHING`
    seconds) finds the rests; a repetition is a motion between two rests (or a rest and the
    take's start or end) lasting ``min_duration`` or more. Its ends are then moved out into the
    rests (at most halfway), on the raw speed, to the last frame above the rest's noise (three
    times the median speed inside that rest), so a repetition starts where the motion leaves the
    rest, not where it passes the threshold.

    Confidence of a repetition: ``1 - m / rest_speed`` with m the larger median smoothed speed of
    the two rests around it (1: perfectly still rests); of the segmentation, the least of them.

    Parameters
    ----------
    time : ndarray, shape (T,)
        Seconds, increasing.
    angles : ndarray, shape (T, J)
        Recorded joint angles (rad).
    rest_speed : float, optional
        rad/s; default :data:`REST_NOISE` times the 5th percentile of the smoothed speed (the
        take's stillest), clipped to :data:`REST_SHARE` (2 % to 10 %) of its 95th percentile
        (its typical moving speed).
    rest_time, min_duration : float
        Seconds.

    Returns
    -------
    Segmentation
        ``detail``: ``rest_speed`` (rad/s), ``rests`` (their number).
    """
    dt = float(np.median(np.diff(time)))
    raw = joint_speed(time, angles)
    smooth = smoothed_speed(time, angles, round(SPEED_SMOOTHING / dt))
    still, peak = (float(v) for v in np.percentile(smooth, [5, 95]))
    threshold = float(np.clip(REST_NOISE * still, REST_SHARE[0] * peak, REST_SHARE[1] * peak)) \
        if rest_speed is None else float(rest_speed)
    if not threshold > 0:
        return Segmentation("rest", (), 0.0, {"rest_speed": threshold, "rests": 0})
    rests = rest_runs(smooth < threshold, max(1, round(rest_time / dt)))
    if not rests:  # never at rest: no repetition between rests
        return Segmentation("rest", (), 0.0, {"rest_speed": threshold, "rests": 0})
    bounds = [0, *[x for ab in rests for x in ab], raw.shape[0]]
    reps = []
    for i in range(0, len(bounds) - 1, 2):
        a, b = bounds[i], bounds[i + 1]  # a motion: from the end of one rest to the start of the next
        if b - a < 2 or time[b - 1] - time[a] < min_duration:
            continue
        lo = (bounds[i - 1] + a) // 2 if i else 0  # at most halfway into the rests on either side
        hi = (b + bounds[i + 2]) // 2 if i + 2 < len(bounds) else raw.shape[0] - 1
        start = _extend(raw, a, -1, _noise(raw[lo:a], threshold), lo)
        end = _extend(raw, b - 1, 1, _noise(raw[b:hi + 1], threshold), hi)
        around = [float(np.median(smooth[p:q])) for p, q in rests if q == a or p == b]
        conf = 1.0 - max(around, default=threshold) / threshold
        reps.append(Repetition(start, end, float(np.clip(conf, 0.0, 1.0))))
    conf = min((r.confidence for r in reps), default=0.0)
    return Segmentation("rest", tuple(reps), conf, {"rest_speed": threshold, "rests": len(rests)})


def _noise(rest: np.ndarray, threshold: float) -> float:
    """A rest's noise: three times its median raw speed, at least 1e-3 times the threshold (a noisy
    rest's raw speed may exceed the threshold on the smoothed speed: the ends then stay where the
    smoothed speed crosses it)."""
    level = 3.0 * float(np.median(rest)) if rest.size else threshold
    return max(level, 1e-3 * threshold)


def _extend(speed: np.ndarray, frame: int, step: int, floor: float, limit: int) -> int:
    """Move a motion's end ``frame`` by ``step`` (-1: its first frame back, +1: its last on) towards
    ``limit`` while the next frame's speed is above ``floor``: where the motion leaves or reaches rest."""
    while frame != limit and speed[frame + step] > floor:
        frame += step
    return frame


def autocorrelation(x: np.ndarray, max_lag: int) -> np.ndarray:
    """Pearson correlation of a multichannel signal with itself shifted, lags 0..max_lag.

    ``r(tau) = sum_j sum_t y_j(t) y_j(t + tau) / sqrt(sum y(t)^2 sum y(t + tau)^2)`` over the
    overlap ``t = 0..T - 1 - tau``, with ``y`` the signal minus its mean per channel: 1 at lag 0,
    near 1 at a lag of one period. The products come from the FFT; the energies of the overlaps
    from cumulative sums.

    Parameters
    ----------
    x : ndarray, shape (T, J)
    max_lag : int
        Below T.

    Returns
    -------
    ndarray, shape (max_lag + 1,)
    """
    y = x - x.mean(axis=0)
    n = y.shape[0]
    size = 1 << int(np.ceil(np.log2(2 * n)))
    f = np.fft.rfft(y, size, axis=0)
    prod = np.fft.irfft((f * f.conj()).sum(axis=1), size)[: max_lag + 1]
    e = np.concatenate([[0.0], np.cumsum((y * y).sum(axis=1))])
    lags = np.arange(max_lag + 1)
    head = e[n - lags]             # sum over t = 0 .. T - 1 - tau
    tail = e[n] - e[lags]          # sum over t = tau .. T - 1
    return prod / np.sqrt(np.maximum(head * tail, 1e-300))


def dominant_period(r: np.ndarray, min_lag: int) -> tuple[int, float]:
    """The period of a signal from its :func:`autocorrelation` ``r``: the lag of its first major peak.

    The peaks of ``r`` at lags ``min_lag`` or more; the first whose value is at least 0.9 of the
    highest (so a multiple of the period, almost as high, is not taken for it), refined to the
    vertex of the parabola through it and its neighbours.

    Returns
    -------
    (int, float)
        The lag in frames (0 if ``r`` has no peak) and ``r`` there.
    """
    if r.size < min_lag + 3:
        return 0, 0.0
    mid = r[1:-1]
    peaks = np.flatnonzero((mid > r[:-2]) & (mid >= r[2:])) + 1
    peaks = peaks[peaks >= max(min_lag, 1)]
    if peaks.size == 0:
        return 0, 0.0
    best = float(r[peaks].max())
    if not best > 0:
        return int(peaks[np.argmax(r[peaks])]), best
    lag = int(peaks[np.flatnonzero(r[peaks] >= 0.9 * best)[0]])
    return lag, float(r[lag])


def first_component(x: np.ndarray) -> np.ndarray:
    """The take projected on its first principal component (the direction of largest variance), shape (T,).

    The sign is chosen so that the joint with the largest loading moves the same way as the
    component, which makes the phase the same for any take of the same motion.
    """
    y = x - x.mean(axis=0)
    _, _, vt = np.linalg.svd(y, full_matrices=False)
    v = vt[0] * np.sign(vt[0][np.argmax(np.abs(vt[0]))])
    return y @ v


def phase_cuts(p: np.ndarray, period: int, start: int, end: int) -> list[int]:
    """Frames of the same phase in successive cycles: the minima of ``p`` one period apart.

    The first cut is the lowest local minimum of ``p`` in the first period of ``start..end`` (a
    take's first frame is no phase: the lowest value if there is no local minimum); each next one the
    minimum within a quarter period of the previous cut plus one period (so the tempo may drift),
    until that window passes ``end``.

    Parameters
    ----------
    p : ndarray, shape (T,)
        The phase signal (:func:`first_component`, smoothed).
    period : int
        Frames.
    start, end : int
        The moving part of the take (frames, ``end`` included).
    """
    first = p[start:min(start + period, end + 1)]
    inner = np.flatnonzero((first[1:-1] < first[:-2]) & (first[1:-1] <= first[2:])) + 1
    cuts = [start + int(inner[np.argmin(first[inner])] if inner.size else np.argmin(first))]
    slack = max(1, period // 4)
    while True:
        lo, hi = cuts[-1] + period - slack, cuts[-1] + period + slack
        if hi > end:
            if lo <= end and end - cuts[-1] >= 0.9 * period:
                cuts.append(lo + int(np.argmin(p[lo:end + 1])))
            return cuts
        cuts.append(lo + int(np.argmin(p[lo:hi + 1])))


def periodic(time: np.ndarray, angles: np.ndarray, min_duration: float = MIN_DURATION) -> Segmentation:
    """Cycles of a periodic take (strides, waves, circles), cut at a consistent phase.

    The still ends of the take are left out (the rests of :func:`rest_to_rest` touching them);
    the period is the :func:`dominant_period` of the :func:`autocorrelation` of the rest, at lags
    of ``min_duration`` up to half its length, found a second time after the drift slower than
    that period is taken out (:func:`high_pass`); the cuts are the :func:`phase_cuts` of its
    :func:`first_component`, smoothed over a tenth of the period. A cycle runs from one cut to the
    next (both frames included).

    Confidence: of a cycle, the Pearson correlation between it and the mean cycle (each
    resampled to the period, the drift taken out), clipped to [0, 1]; of the segmentation, the
    autocorrelation at the period. Fewer than :data:`MIN_CYCLES` cycles, or an autocorrelation
    below :data:`MIN_PERIODIC_CORRELATION`, is no periodic take (no repetitions, the figures kept).

    Returns
    -------
    Segmentation
        ``detail``: ``period_s``, ``autocorrelation``.
    """
    dt = float(np.median(np.diff(time)))
    still = rest_to_rest(time, angles, min_duration=min_duration)
    lo, hi = _moving_part(still, angles.shape[0])
    x = angles[lo:hi + 1]
    max_lag, min_lag = x.shape[0] // 2, max(2, round(min_duration / dt))
    lag, corr = dominant_period(autocorrelation(x, max_lag), min_lag)
    if lag:  # again without the drift slower than a cycle (a turn, a slow lean)
        x = high_pass(x, lag)
        lag, corr = dominant_period(autocorrelation(x, max_lag), min_lag)
    detail = {"period_s": lag * dt, "autocorrelation": corr}
    if lag == 0 or corr < MIN_PERIODIC_CORRELATION:
        return Segmentation("periodic", (), max(corr, 0.0), detail)
    p = moving_average(first_component(x), max(1, lag // 10))
    cuts = [lo + c for c in phase_cuts(p, lag, 0, x.shape[0] - 1)]
    if len(cuts) < MIN_CYCLES + 1:
        return Segmentation("periodic", (), corr, detail)
    cycles = [resample_rows(x[a - lo:b - lo + 1], lag) for a, b in zip(cuts[:-1], cuts[1:])]
    mean = np.mean(cycles, axis=0)
    reps = tuple(Repetition(a, b, float(np.clip(_pearson(c, mean), 0.0, 1.0)))
                 for (a, b), c in zip(zip(cuts[:-1], cuts[1:]), cycles))
    return Segmentation("periodic", reps, corr, detail)


def high_pass(x: np.ndarray, width: int) -> np.ndarray:
    """``x`` (T, J) minus its mean over a sliding window of ``width`` frames, per column, shape (T, J).

    A mean over one period removes a periodic component entirely and keeps the drift slower than
    it, so the difference keeps the cycles and drops the drift. Near the ends, where no whole
    window fits, the nearest whole window's mean is used (a shorter window would leave part of a
    cycle in the drift).
    """
    width = min(max(1, int(width)), x.shape[0])
    c = np.concatenate([np.zeros((1, x.shape[1])), np.cumsum(x, axis=0)])
    whole = (c[width:] - c[:-width]) / width  # windows starting at 0 .. T - width
    first = np.clip(np.arange(x.shape[0]) - width // 2, 0, whole.shape[0] - 1)
    return x - whole[first]


def _moving_part(still: Segmentation, n: int) -> tuple[int, int]:
    """First and last frames of the take between its still ends (the whole take if it never rests)."""
    if not still.repetitions:
        return 0, n - 1
    return still.repetitions[0].start, still.repetitions[-1].end


def resample_rows(x: np.ndarray, n: int) -> np.ndarray:
    """Rows of ``x`` (m, J) linearly interpolated to ``n`` evenly spaced rows, shape (n, J)."""
    u = np.linspace(0.0, x.shape[0] - 1.0, n)
    return np.column_stack([np.interp(u, np.arange(x.shape[0]), x[:, j]) for j in range(x.shape[1])])


def _pearson(a: np.ndarray, b: np.ndarray) -> float:
    a, b = a - a.mean(axis=0), b - b.mean(axis=0)
    den = np.sqrt((a * a).sum() * (b * b).sum())
    return float((a * b).sum() / den) if den > 0 else 0.0


def subsequence_dtw(example: np.ndarray, take: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Subsequence dynamic time warping of an example (L, J) against a take (T, J).

    Accumulated cost ``D[n, m]`` of the best alignment of example rows ``0..n`` ending at take
    frame m, starting anywhere in the take (``D[0, m] = C[0, m]``), with the step sizes (1, 1),
    (2, 1) and (1, 2) (example rows, take frames) of Mueller (Fundamentals of Music Processing,
    2015, 4.2 and 7.2), which bound the tempo to 0.5x .. 2x the example's:
    ``D[n, m] = min(D[n-1, m-1] + C[n, m], D[n-2, m-1] + C[n-1, m] + C[n, m], D[n-1, m-2] + C[n, m])``
    with ``C[n, m] = ||example_n - take_m||^2``. Every example row adds exactly one cost, so
    ``D[L-1, m] / L`` is the mean squared distance of the match ending at m. This is
    :func:`gesturecli.dtw.accumulated_cost` with the :data:`gesturecli.dtw.TEMPO_BOUNDED` steps and
    an open start (row 0 is where a match may start), row by row, each row vectorised over the take.

    Returns
    -------
    cost : ndarray, shape (T,)
        ``D[L-1, m] / L``; infinite where no alignment ends.
    steps : ndarray of int8, shape (L, T)
        The step taken into each cell (0: (1, 1), 1: (2, 1), 2: (1, 2), -1: a start), for
        :func:`dtw_start`.
    """
    n_rows, n_frames = example.shape[0], take.shape[0]
    take_sq = (take * take).sum(axis=1)

    def cost_row(n: int) -> np.ndarray:  # C[n, :], one row at a time: the whole C may not fit
        return np.maximum(take_sq - 2.0 * (take @ example[n]) + example[n] @ example[n], 0.0)

    last, steps = accumulated_cost(cost_row, n_rows, n_frames, TEMPO_BOUNDED, open_start=True)
    return last / n_rows, steps


def dtw_start(steps: np.ndarray, end: int) -> int:
    """The take frame where the :func:`subsequence_dtw` alignment ending at frame ``end`` starts."""
    return int(backtrack(steps, TEMPO_BOUNDED, (steps.shape[0] - 1, end))[0, 1])


def dtw_matches(cost: np.ndarray, steps: np.ndarray, max_cost: float) -> list[tuple[int, int, float]]:
    """Non-overlapping matches of a :func:`subsequence_dtw`, best first: ``(start, end, cost)``.

    The lowest ``cost[m]`` at or below ``max_cost`` is taken, its start found by
    :func:`dtw_start`; the ends whose alignment would overlap it are left out, and so on.
    """
    cost = cost.copy()
    taken: list[tuple[int, int, float]] = []
    while True:
        m = int(np.argmin(cost))
        if not cost[m] <= max_cost:
            return sorted(taken)
        s = dtw_start(steps, m)
        if all(m < a or s > b for a, b, _ in taken):
            taken.append((s, m, float(cost[m])))
            cost[s:m + 1] = np.inf
        cost[m] = np.inf


def by_example(time: np.ndarray, angles: np.ndarray, example_time: np.ndarray, example: np.ndarray,
               max_cost: float = MAX_EXAMPLE_COST) -> Segmentation:
    """Repetitions of an example gesture in the take, by :func:`subsequence_dtw`.

    The example is resampled to the take's frame rate (its duration in the take's frames), so
    the step sizes bound a repetition to half to twice the example's duration. A match is kept
    when its mean squared distance to the example is at most ``max_cost`` times the example's
    variance ``v = mean_n ||example_n - mean||^2`` (:data:`MAX_EXAMPLE_COST`).

    Confidence of a match: ``1 - cost / v`` (the share of the example's variance it explains);
    of the segmentation, the least of them.

    Parameters
    ----------
    time : ndarray, shape (T,)
    angles : ndarray, shape (T, J)
    example_time : ndarray, shape (L,)
    example : ndarray, shape (L, J)
        The same joints as ``angles``, in the same order.
    max_cost : float

    Returns
    -------
    Segmentation
        ``detail``: ``example_s`` (its duration), ``example_variance``.
    """
    dt = float(np.median(np.diff(time)))
    frames = max(2, int(round((example_time[-1] - example_time[0]) / dt)) + 1)
    ex = resample_rows(example, frames)
    var = float(((ex - ex.mean(axis=0)) ** 2).sum(axis=1).mean())
    detail = {"example_s": float(example_time[-1] - example_time[0]), "example_variance": var}
    if not var > 0:
        raise DataError("the example does not move: nothing to look for")
    cost, steps = subsequence_dtw(ex, angles)
    matches = dtw_matches(cost, steps, max_cost * var)
    reps = tuple(Repetition(a, b, float(np.clip(1.0 - c / var, 0.0, 1.0))) for a, b, c in matches)
    return Segmentation("example", reps, min((r.confidence for r in reps), default=0.0), detail)


def segment(time: np.ndarray, angles: np.ndarray, method: str = "auto", *, example=None,
            rest_speed: float | None = None, rest_time: float = REST_TIME,
            min_duration: float = MIN_DURATION) -> Segmentation:
    """Cut a take into repetitions with ``method``; ``auto`` chooses.

    ``auto``: by example when an example is given; else rest to rest when it finds two or more
    repetitions with a confidence of :data:`MIN_CONFIDENCE` or more, else periodic if it does,
    else the first of them that finds two or more, else one. A cut whose confidence is below
    :data:`MIN_CONFIDENCE` is returned with a warning saying so.

    Parameters
    ----------
    time : ndarray, shape (T,)
    angles : ndarray, shape (T, J)
        Recorded joint angles only (:func:`recorded_angles`).
    method : str
        One of :data:`METHODS`.
    example : (ndarray (L,), ndarray (L, J)), optional
        Time and angles of the example (``example`` method).
    rest_speed, rest_time, min_duration
        See :func:`rest_to_rest`.

    Returns
    -------
    Segmentation

    Raises
    ------
    UsageError
        An unknown method, or ``example`` without an example.
    DataError
        No repetition found: the message gives what each method tried found.
    """
    if method not in METHODS:
        raise UsageError(f"--method must be one of {', '.join(METHODS)}, got {method!r}")
    if method == "example" and example is None:
        raise UsageError("--method example needs --example MODEL.h5|DEMO")
    tried = []
    if example is not None and method in ("auto", "example"):
        tried.append(by_example(time, angles, *example))
    else:
        if method in ("auto", "rest"):
            tried.append(rest_to_rest(time, angles, rest_speed, rest_time, min_duration))
            if method == "rest" or _enough(tried[-1]):
                return _found(tried[-1], tried)
        tried.append(periodic(time, angles, min_duration))
    chosen = next((s for s in tried if _enough(s)), None) or \
        next((s for s in tried if len(s.repetitions) >= 2), None) or \
        next((s for s in tried if s.repetitions), tried[-1])
    return _found(chosen, tried)


def _enough(s: Segmentation) -> bool:
    return len(s.repetitions) >= 2 and s.confidence >= MIN_CONFIDENCE


def _found(chosen: Segmentation, tried: list[Segmentation]) -> Segmentation:
    if chosen.repetitions:
        if chosen.confidence < MIN_CONFIDENCE:
            warnings.warn(f"the {chosen.method} cut has a low confidence, {chosen.confidence:.2f} "
                          f"(below {MIN_CONFIDENCE}): {LOW_CONFIDENCE[chosen.method]}; check the cuts",
                          stacklevel=3)
        return chosen
    raise DataError("no repetition found: " + "; ".join(describe_failure(s) for s in tried))


def describe_failure(s: Segmentation) -> str:
    """Why a method found no repetition, in words, with its figures."""
    d = s.detail
    if s.method == "rest":
        return (f"rest to rest found {len(s.repetitions)} motion(s) between {d['rests']} rest(s) "
                f"below {d['rest_speed']:.3g} rad/s (try --rest-speed, --rest-time)")
    if s.method == "periodic":
        return (f"periodic: the best period, {d['period_s']:.3g} s, has an autocorrelation of "
                f"{d['autocorrelation']:.2f} (at least {MIN_PERIODIC_CORRELATION} and {MIN_CYCLES} cycles needed)")
    return (f"by example: no part of the take within {MAX_EXAMPLE_COST:g} of the example's variance "
            f"({d['example_variance']:.3g} rad^2) of the {d['example_s']:.3g} s example")


# ----------------------------------------------------------------------------- demonstrations


def take_arrays(take) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """A take's time (T,), recorded joint angles (T, J) and those joints' names.

    Parameters
    ----------
    take : gesturecli.demonstration.Demonstration
    """
    from gesturecli.demonstration import recorded_joints

    names = recorded_joints(take)
    if take.n_samples < 4:
        raise DataError(f"{take.label or 'the take'} has {take.n_samples} samples: too few to cut "
                        "(ingest the take with --steps 0 to keep its frames)")
    return take.time, take.angles[:, take.recorded], names


def example_arrays(example, joints: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """An example's time (L,) and angles (L, J') on those of the take's ``joints`` it has.

    A :class:`~gesturecli.model.GestureModel` gives its reproduction (GMR, eq. 4 and 5) over
    its mean duration; a demonstration its own frames (its recorded joints).

    Returns
    -------
    time : ndarray, shape (L,)
    angles : ndarray, shape (L, J')
    columns : list of int
        Which of ``joints`` (the take's columns) the example's columns are, in order.

    Raises
    ------
    DataError
        The example has none of ``joints``.
    """
    from gesturecli.demonstration import joint_list, recorded_joints
    from gesturecli.model import GestureModel, reproduce

    if isinstance(example, GestureModel):
        traj = reproduce(example)
        have, angles, time = example.joint_names, traj.angles, traj.time
    else:
        have, angles, time = recorded_joints(example), example.angles[:, example.recorded], example.time
    columns = [i for i, j in enumerate(joints) if j in have]
    if not columns:
        raise DataError(f"--example has none of the take's joints {joint_list(joints)} (it has "
                        f"{joint_list(have)})")
    return time, angles[:, [list(have).index(joints[i]) for i in columns]], columns


def repetitions_as_demonstrations(take, seg: Segmentation) -> list:
    """Each repetition of ``seg`` as a demonstration: the take's frames, time from 0, its span in the metadata.

    Metadata added: ``take`` (the take's file), ``take_span_s`` (``START..END`` on the take's
    clock), ``take_frames`` (``A..B``), ``segment_method``, ``segment_confidence`` (of the
    repetition), ``repetition`` (``I of N``).
    """
    from gesturecli.demonstration import excerpt

    n = len(seg.repetitions)
    return [excerpt(take, r.start, r.end + 1, take=take.label,
                    take_span_s=f"{take.time[r.start]:.6g}..{take.time[r.end]:.6g}",
                    take_frames=f"{r.start}..{r.end}", segment_method=seg.method,
                    segment_confidence=round(r.confidence, 4), repetition=f"{i} of {n}")
            for i, r in enumerate(seg.repetitions, start=1)]
