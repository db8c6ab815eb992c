"""Dynamic time warping: the accumulated-cost recursion and its backtracking, for any step pattern.

One recursion serves the two DTWs of the package, which differ in their step pattern and their
boundary conditions, both explicit parameters here:

* :func:`gesturecli.alignment.dtw_cost_path` aligns a whole demonstration to a whole reference
  (Sakoe and Chiba, 1978): steps :data:`SYMMETRIC`, the path from cell (0, 0) (``open_start=False``)
  to the last cell, within a band;
* :func:`gesturecli.segmentation.subsequence_dtw` finds an example anywhere in a take (Mueller,
  Fundamentals of Music Processing, 2015, 4.2 and 7.2): steps :data:`TEMPO_BOUNDED`, the path from
  any cell of row 0 (``open_start=True``) to any cell of the last row.

Pure numpy, no I/O.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

#: The choice recorded for a cell where a path starts (:func:`accumulated_cost`).
START = -1


@dataclass(frozen=True)
class Step:
    """One step of a step pattern: from cell ``(i - rows, j - cols)`` to ``(i, j)``.

    It adds the local cost ``C[i, j]`` and those of the cells ``(i - a, j - b)`` listed in ``via``.
    """

    rows: int
    cols: int
    via: tuple[tuple[int, int], ...] = ()


#: Steps (1, 1), (1, 0), (0, 1), each adding the cost of the cell it reaches (in the order of
#: preference on ties).
SYMMETRIC = (Step(1, 1), Step(1, 0), Step(0, 1))
#: Steps (1, 1), (2, 1), (1, 2) (rows, columns), each row adding exactly one cost (the (2, 1)
#: step adds the cell it passes over): a tempo of 0.5x to 2x.
TEMPO_BOUNDED = (Step(1, 1), Step(2, 1, ((1, 0),)), Step(1, 2))
#: The within-row step, allowed only last in a pattern and without ``via``.
HORIZONTAL = Step(0, 1)
_ZERO = np.zeros(1)


def accumulated_cost(cost_row: Callable[[int], np.ndarray], n_rows: int, n_cols: int,
                     pattern: tuple[Step, ...], open_start: bool,
                     bounds: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The accumulated cost of DTW, row by row, and the step chosen into each cell.

    ``D[i, j] = C[i, j] + min_s (D[i - s.rows, j - s.cols] + sum_{(a, b) in s.via} C[i - a, j - b])``
    over the steps s of ``pattern``; cells outside the table or the row's ``bounds`` are infinite.
    Boundary: ``open_start=False``, a path starts at (0, 0) only (``D[0, 0] = C[0, 0]``, row 0 then
    reached by :data:`HORIZONTAL` steps if the pattern has them); ``open_start=True``, anywhere in
    row 0 (``D[0, j] = C[0, j]``). Each row is vectorised; a :data:`HORIZONTAL` step makes row i
    depend on itself, solved at once: with ``a_j`` the minimum over the other steps and
    ``S_j = sum_{k<=j} C[i, k]``, ``D[i, j] = S_j + min_{k<=j} (a_k - S_{k-1})``, a running minimum.

    Parameters
    ----------
    cost_row : callable
        ``cost_row(i)``, the local costs ``C[i, :]``, shape (n_cols,) (one row at a time: the whole
        table may not fit).
    n_rows, n_cols : int
    pattern : tuple of Step
        Steps of at least one row, then optionally :data:`HORIZONTAL`; ties go to the first.
    open_start : bool
    bounds : (ndarray of int, ndarray of int), optional
        Per row i the columns ``lo[i] <= j < hi[i]`` used (a band); default all.

    Returns
    -------
    last : ndarray, shape (n_cols,)
        ``D[n_rows - 1, :]``.
    choices : ndarray of int8, shape (n_rows, n_cols)
        The index in ``pattern`` of the step into each cell, :data:`START` where a path starts,
        for :func:`backtrack`.
    """
    horizontal = pattern[-1] == HORIZONTAL
    vertical = pattern[:-1] if horizontal else pattern
    if not vertical or any(s.rows < 1 for s in vertical):
        raise ValueError(f"a step pattern needs steps of at least one row, then optionally (0, 1): {pattern}")
    lo, hi = bounds if bounds is not None else (np.zeros(n_rows, np.intp), np.full(n_rows, n_cols, np.intp))
    # rows are kept with `pad` infinite cells in front, so that D[i - r, j - c] and C[i - a, j - b]
    # over a row's columns are views (column j at index pad + j), infinite before column 0
    pad = max([s.cols for s in pattern] + [b for s in vertical for _, b in s.via])
    # ring buffers of the last rows: d_ring[i % len] = D[i], c_ring[i % len] = C[i]; rows not yet
    # written (i < 0) stay infinite
    d_ring = np.full((max(s.rows for s in vertical) + 1, pad + n_cols), np.inf)
    c_ring = np.full((max([a for s in vertical for a, _ in s.via], default=0) + 1, pad + n_cols), np.inf)
    nd, nc = d_ring.shape[0], c_ring.shape[0]
    choices = np.full((n_rows, n_cols), START, dtype=np.int8)
    for i in range(n_rows):
        c, d = c_ring[i % nc], d_ring[i % nd]
        c[pad:] = cost_row(i)
        a, b = pad + lo[i], pad + hi[i]
        options = np.empty((len(vertical) + horizontal, b - a))  # the steps', then D[i, j - 1]
        if i == 0:  # the boundary condition: where a path may start, at no cost before C[0, j]
            options[:len(vertical)] = np.inf
            if open_start:
                options[0] = 0.0
            elif lo[0] == 0:
                options[0, 0] = 0.0
        else:
            for k, step in enumerate(vertical):
                options[k] = d_ring[(i - step.rows) % nd, a - step.cols:b - step.cols]
                for via_row, via_col in step.via:
                    options[k] += c_ring[(i - via_row) % nc, a - via_col:b - via_col]
        d.fill(np.inf)
        best = options[0].copy()
        for k in range(1, len(vertical)):
            np.minimum(best, options[k], out=best)
        if horizontal:
            run = c[a:b].cumsum()
            d[a:b] = run + np.minimum.accumulate(best - np.concatenate((_ZERO, run[:-1])))
            options[-1] = d[a - 1:b - 1]
        else:
            d[a:b] = best + c[a:b]
        if i > 0:
            choices[i, lo[i]:hi[i]] = options.argmin(axis=0)
        elif horizontal and not open_start:
            choices[0, lo[0] + 1:hi[0]] = len(pattern) - 1
    return d_ring[(n_rows - 1) % nd, pad:].copy(), choices


def backtrack(choices: np.ndarray, pattern: tuple[Step, ...], end: tuple[int, int]) -> np.ndarray:
    """The path of :func:`accumulated_cost` into cell ``end``, back to where it starts.

    Parameters
    ----------
    choices : ndarray of int8, shape (n_rows, n_cols)
    pattern : tuple of Step
        The pattern ``choices`` indexes.
    end : (int, int)
        A cell of finite accumulated cost.

    Returns
    -------
    ndarray of int, shape (L, 2)
        The cells (i, j) the steps join, first to last.
    """
    i, j = end
    path = [(i, j)]
    while choices[i, j] != START:
        s = pattern[choices[i, j]]
        i, j = i - s.rows, j - s.cols
        if i < 0 or j < 0:
            raise ValueError(f"the path into {end} leaves the table: its accumulated cost is not finite")
        path.append((i, j))
    return np.asarray(path[::-1], dtype=np.intp)
