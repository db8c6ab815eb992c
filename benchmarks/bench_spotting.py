"""Spotting speed: seconds of recording scored per second, 10 models (issue 27).

A 10-minute recording at 100 Hz (a random walk of the 16 robot joints: no gesture, so every
window is scored and none kept) against the ten sample gestures' models (tests/spotting_helpers.py:
fitted on three demonstrations each), every window of 0.6x to 1.6x each model's mean duration,
one every 5 % of its length (``gesturecli.spotting.spot``). The alternative scores the same
windows one by one as ``classify`` scores a demonstration (``demonstration_log_likelihood`` of
each window cut out, resampled to T and projected), on the first minute only (it would take
minutes on the whole), its rate in seconds of recording per second compared. Both are timed in
CPU seconds of the process (``time.process_time``): the shared machine's load changes wall times
by a factor of 3 (docs/cli.md#spot).
"""

from __future__ import annotations

import sys
import time
import warnings

import numpy as np


def _recording(seconds: float, seed: int = 1):
    from spotting_helpers import RATE, as_demonstration

    rng = np.random.default_rng(seed)
    return as_demonstration(np.cumsum(rng.normal(0.0, 0.003, (int(seconds * RATE), 16)), axis=0))


def _one_by_one(demo, models) -> int:
    """The windows of spotting.spot scored one at a time with classify's L; the number of windows."""
    from gesturecli import spotting
    from gesturecli.demonstration import excerpt
    from gesturecli.model import demonstration_log_likelihood

    step = float(np.median(np.diff(demo.time)))
    count = 0
    for _, model in models:
        for width in spotting.window_widths(model, step, demo.n_samples):
            for a in spotting.window_starts(demo.n_samples, width):
                demonstration_log_likelihood(model, excerpt(demo, a, a + width + 1))
                count += 1
    return count


def run(quick: bool = False) -> list[dict]:
    from spotting_helpers import gesture_models

    from gesturecli import spotting

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        models = gesture_models()
    for _, m in models:  # the thresholds are computed once, as a model file keeps them
        spotting.recognition_threshold(m)
    demo = _recording(120.0 if quick else 600.0)
    began = time.process_time()
    _, windows = spotting.spot(demo, models)
    ours = demo.duration / (time.process_time() - began)
    short = _recording(15.0 if quick else 60.0)
    began = time.process_time()
    _one_by_one(short, models)
    theirs = short.duration / (time.process_time() - began)
    return [{"benchmark": f"spotting, {demo.duration / 60:.0f} min at 100 Hz x {len(models)} models "
                          f"({windows} windows): seconds of recording scored per CPU second",
             "ours": ours, "alternative": "each window scored as classify scores a demonstration",
             "theirs": theirs, "unit": "s/s", "higher_is_better": True,
             "note": f"the alternative on the first {short.duration:.0f} s"}]


if __name__ == "__main__":
    for row in run(quick="--quick" in sys.argv):
        print(row)
