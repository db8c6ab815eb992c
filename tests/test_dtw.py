"""The DTW recursion both DTWs share (gesturecli/dtw.py): alignment's and segmentation's.

The two differ in their steps and their start. Where they should agree, they do: a subsequence
DTW (open start) is the whole-sequence DTW (closed start) of the same steps minimised over where
the match starts, for either step pattern; each module's own tests check it against a
cell-by-cell dynamic programme (tests/test_recognition_styles.py, tests/test_segmentation.py).
"""

from __future__ import annotations

import numpy as np
import pytest

from gesturecli import segmentation
from gesturecli.alignment import dtw_cost_path, dtw_path
from gesturecli.dtw import START, SYMMETRIC, TEMPO_BOUNDED, accumulated_cost, backtrack


def _squared_distances(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return ((x[:, None, :] - y[None, :, :]) ** 2).sum(axis=2)


def test_open_start_symmetric_steps_is_alignment_minimised_over_the_start():
    """Open start with alignment's steps: D[n-1, e] = min over s of dtw_cost_path(C[:, s..e])."""
    rng = np.random.default_rng(5)
    c = _squared_distances(rng.normal(size=(7, 2)), rng.normal(size=(25, 2)))
    last, choices = accumulated_cost(c.__getitem__, 7, 25, SYMMETRIC, open_start=True)
    for e in range(25):
        costs = [dtw_cost_path(c[:, s:e + 1])[1] for s in range(e + 1)]
        assert last[e] == pytest.approx(min(costs), rel=1e-12)
        path = backtrack(choices, SYMMETRIC, (6, e))
        assert path[0, 0] == 0 and costs[path[0, 1]] == pytest.approx(min(costs), rel=1e-12)
    assert np.all(choices[0] == START)


def test_subsequence_dtw_is_the_closed_start_recursion_minimised_over_the_start():
    """segmentation's DTW: L x cost[e] = min over s of the closed-start TEMPO_BOUNDED DTW of take[s..e]."""
    rng = np.random.default_rng(6)
    ex, take = rng.normal(size=(6, 3)), rng.normal(size=(30, 3))
    take[10:19] = segmentation.resample_rows(ex, 9) + 0.05 * rng.normal(size=(9, 3))  # a slower copy
    cost, steps = segmentation.subsequence_dtw(ex, take)
    c = _squared_distances(ex, take)
    for e in range(30):
        closed = [accumulated_cost(c[:, s:e + 1].__getitem__, 6, e + 1 - s, TEMPO_BOUNDED, open_start=False)[0][-1]
                  for s in range(e + 1)]
        best = min(closed)
        assert cost[e] * 6 == pytest.approx(best, rel=1e-10) if np.isfinite(best) else not np.isfinite(cost[e])
        if np.isfinite(best):
            assert closed[segmentation.dtw_start(steps, e)] == pytest.approx(best, rel=1e-10)
    e = int(np.argmin(cost))
    assert (segmentation.dtw_start(steps, e), e) == (10, 18)


def test_both_take_the_diagonal_of_a_copy_at_the_example_s_tempo():
    """An exact copy: both DTWs match it row for row, at no cost."""
    rng = np.random.default_rng(7)
    ex, take = rng.normal(size=(12, 2)), rng.normal(size=(50, 2))
    take[20:32] = ex
    cost, steps = segmentation.subsequence_dtw(ex, take)
    assert int(np.argmin(cost)) == 31 and cost[31] < 1e-12 and segmentation.dtw_start(steps, 31) == 20
    path, total = dtw_path(ex, take[20:32])
    assert total < 1e-12 and np.array_equal(path, np.column_stack([np.arange(12), np.arange(12)]))


def test_a_closed_start_without_a_horizontal_step_cannot_cross_row_zero():
    """TEMPO_BOUNDED, closed start: only cell (0, 0) of row 0 is reachable."""
    c = np.ones((3, 5))
    last, choices = accumulated_cost(c.__getitem__, 3, 5, TEMPO_BOUNDED, open_start=False)
    # row 1: (1, 1) and (1, 2); row 2: (2, 1) by the (2, 1) step from (0, 0) over (1, 1), (2, 2)
    # and (2, 3) from (1, 1), (2, 3) and (2, 4) from (1, 2); each path adds one cost per row
    assert np.isinf(last[0]) and last[1:].tolist() == [3.0, 3.0, 3.0, 3.0]
    assert backtrack(choices, TEMPO_BOUNDED, (2, 1)).tolist() == [[0, 0], [2, 1]]
    assert backtrack(choices, TEMPO_BOUNDED, (2, 4)).tolist() == [[0, 0], [1, 2], [2, 4]]
    with pytest.raises(ValueError, match="not finite"):
        backtrack(choices, TEMPO_BOUNDED, (2, 0))
