"""Checks that say when a recording is not what it seems: a joint log that never moves, a long
take squeezed into too few steps (pure functions over arrays, warnings and DataError).
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from gesturecli.defaults import CONSTANT_SPREAD_DEG
from gesturecli.errors import DataError

#: Largest change (rad) of every joint below which a joint log never moves (0.01 deg, as the
#: constant-orientation check of :mod:`.pipeline`; fit's warning uses the same figure).
CONSTANT_JOINT_SPREAD = float(np.deg2rad(CONSTANT_SPREAD_DEG))
#: Shortest span (s) over which a joint log that never moves is refused.
CONSTANT_JOINT_SPAN = 1.0
#: Share of the motion's variance above the resampled clock's Nyquist rate that is warned about (the real
#: MT Manager thigh/shank take of 33.7 s in 100 steps has 1.1%: not warned).
ALIASED_SHARE = 0.02
#: Fewest resampled points per cycle of the motion's dominant frequency not warned about.
MIN_POINTS_PER_CYCLE = 10.0
#: Fewest cycles for the points-per-cycle check (one or two waves are not a periodic take).
MIN_CYCLES = 3.0
#: Share of the variance the suggested ``--steps`` keeps below its Nyquist rate.
KEPT_SHARE = 0.99


def check_joint_log_moves(names, time: np.ndarray, positions: np.ndarray, allow: bool, what: str) -> None:
    """Refuse (with ``allow``, warn about) a joint log in which no joint moves.

    Parameters
    ----------
    names : sequence of str
        The joints, columns of ``positions``.
    time : ndarray, shape (T,)
        Seconds.
    positions : ndarray, shape (T, n)
        The encoders' values (radians for revolute joints; NaN where not recorded).
    allow : bool
        ``--allow-constant``: warn instead of refusing.
    what : str
        The log, for the message (its file).

    Raises
    ------
    DataError
        When every joint changes by less than :data:`CONSTANT_JOINT_SPREAD` over
        :data:`CONSTANT_JOINT_SPAN` seconds or more, and not ``allow``.
    """
    if time.size < 2 or float(time[-1] - time[0]) < CONSTANT_JOINT_SPAN or positions.size == 0:
        return
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns
        spread = np.nanmax(positions, axis=0) - np.nanmin(positions, axis=0)
    if not np.any(np.isfinite(spread)) or np.nanmax(spread) >= CONSTANT_JOINT_SPREAD:
        return
    k = int(np.nanargmax(spread))
    msg = (f"{what}: no joint moves: over {float(time[-1] - time[0]):.3g} s the largest change of any of its "
           f"{len(names)} joints is {spread[k]:.3g} ({np.degrees(spread[k]):.2g} deg for a joint in radians, "
           f"{names[k]}), encoder noise: is the robot moving in this recording?")
    if not allow:
        raise DataError(msg + " (--allow-constant to ingest it anyway)")
    warnings.warn(msg, stacklevel=3)


def motion_spectrum(time: np.ndarray, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The frequencies and the power of the motion, summed over the joints (one-sided, mean removed).

    Parameters
    ----------
    time : ndarray, shape (T,)
        An evenly spaced clock (s).
    angles : ndarray, shape (T, n)
        Joint angles; columns holding a NaN are left out.

    Returns
    -------
    freq : ndarray, shape (T // 2 + 1,)
        Hz.
    power : ndarray, shape (T // 2 + 1,)
        ``sum_j |rfft(a_j - mean a_j)|^2`` (the DC bin is 0), proportional to each bin's share of
        the variance (Parseval).
    """
    x = angles[:, np.all(np.isfinite(angles), axis=0)]
    step = float(time[1] - time[0])
    freq = np.fft.rfftfreq(time.size, step)
    if x.shape[1] == 0:
        return freq, np.zeros(freq.size)
    spectrum = np.fft.rfft(x - x.mean(axis=0), axis=0)
    power = np.sum(np.abs(spectrum) ** 2, axis=1)
    if time.size % 2 == 0:
        power[1:-1] *= 2.0  # one-sided: the bins other than DC and Nyquist stand for two
    else:
        power[1:] *= 2.0
    power[0] = 0.0
    return freq, power


def warn_undersampled(time: np.ndarray, angles: np.ndarray, steps: int) -> str:
    """Warn when resampling to ``steps`` points undersamples the motion; the warning, or "".

    Resampling (linear, no anti-alias filter) to ``steps`` points over the take's duration ``D``
    gives ``(steps - 1) / D`` Hz: the motion's energy above half that rate (the Nyquist rate) is
    aliased. Warned about when more than :data:`ALIASED_SHARE` of the variance lies above it, or
    when the take holds :data:`MIN_CYCLES` or more cycles of its dominant frequency with fewer than
    :data:`MIN_POINTS_PER_CYCLE` points each. The message suggests the ``--steps`` that keeps
    :data:`KEPT_SHARE` of the variance (and ten points per cycle), cropping, or cutting the take.

    Parameters
    ----------
    time : ndarray, shape (T,)
        The native clock (evenly spaced, s).
    angles : ndarray, shape (T, n)
        Joint angles on it.
    steps : int
        ``--steps``.
    """
    if steps < 2 or time.size <= steps:
        return ""
    duration = float(time[-1] - time[0])
    freq, power = motion_spectrum(time, angles)
    total = float(power.sum())
    if duration <= 0 or total <= 0:
        return ""
    nyquist = 0.5 * (steps - 1) / duration
    aliased = float(power[freq > nyquist].sum()) / total
    dominant = float(freq[int(np.argmax(power))])
    cycles = dominant * duration
    per_cycle = (steps - 1) / cycles if cycles > 0 else math.inf
    if aliased <= ALIASED_SHARE and (cycles < MIN_CYCLES or per_cycle >= MIN_POINTS_PER_CYCLE):
        return ""
    kept = float(freq[min(int(np.searchsorted(np.cumsum(power) / total, KEPT_SHARE)), freq.size - 1)])
    suggest = int(math.ceil(max(2.0 * kept * duration, MIN_POINTS_PER_CYCLE * cycles))) + 1
    msg = (f"resampling {duration:.3g} s to --steps {steps} points ({(steps - 1) / duration:.3g} Hz) undersamples "
           f"the motion: {aliased:.0%} of its variance is above the new Nyquist rate ({nyquist:.3g} Hz), and it "
           f"holds about {cycles:.0f} cycle(s) at {dominant:.3g} Hz ({per_cycle:.1f} points per cycle); use "
           f"--steps {suggest} or more (or 0 to keep the native rate), crop the take, or cut it into its "
           "repetitions (one demonstration each)")
    warnings.warn(msg, stacklevel=3)
    return msg
