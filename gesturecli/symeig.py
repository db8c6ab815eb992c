"""``np.linalg.eigh`` of many small symmetric matrices, bit for bit, without a LAPACK call per matrix.

numpy's ``eigh`` calls LAPACK's ``dsyevd`` once per matrix, about 0.3 us each, which the
recognition calibration pays for 20,000 covariances of GMR (:mod:`gesturecli.recognition`).
For a 1x1 or 2x2 matrix ``dsyevd`` does a fixed sequence of operations, written out here
vectorised over the stack: the 2x2 case is ``dsytrd`` (nothing to reduce), ``dsteqr``'s
deflation tests and ``dlaev2`` (the eigen-decomposition of a symmetric 2x2 matrix), then
``dsteqr``'s ascending sort, in LAPACK's order of operations, so that the eigenvalues and
eigenvectors (with their signs) equal numpy's bit for bit (tested against ``np.linalg.eigh``).
Matrices LAPACK would rescale first (norm below 1e-100 or above 1e100, zero or not finite), and
every larger size, go to ``np.linalg.eigh``.

Pure numpy, no I/O.
"""

from __future__ import annotations

import numpy as np

#: LAPACK's ``dlamch('E')`` (relative machine precision) and ``dlamch('S')`` (safe minimum).
_EPS = 2.0**-53
_SAFMIN = 2.0**-1022
#: Norms outside this range are rescaled by dsyevd or dsteqr before the arithmetic below.
_PLAIN_NORMS = (1e-100, 1e100)


def eigh(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (ascending) and eigenvectors (columns) of symmetric matrices, as ``np.linalg.eigh``.

    Parameters
    ----------
    a : ndarray, shape (n, q, q)
        Symmetric; the lower triangle is read, as ``np.linalg.eigh`` does.

    Returns
    -------
    w : ndarray, shape (n, q)
    v : ndarray, shape (n, q, q)
        Equal bit for bit to ``np.linalg.eigh(a)``.
    """
    a = np.asarray(a, dtype=float)
    if a.ndim != 3 or a.shape[1] != a.shape[2] or a.shape[1] > 2 or a.shape[0] == 0:
        return np.linalg.eigh(a)
    if a.shape[1] == 1:  # dsyevd: w = a, v = 1
        return a[:, :, 0].copy(), np.ones_like(a)
    w, v = _eigh_2x2(a[:, 0, 0], a[:, 1, 0], a[:, 1, 1])
    norm = np.max(np.abs(a.reshape(len(a), 4)), axis=1)
    odd = ~((norm > _PLAIN_NORMS[0]) & (norm < _PLAIN_NORMS[1]))  # NaN is odd too
    if odd.any():
        w[odd], v[odd] = np.linalg.eigh(a[odd])
    return w, v


def _eigh_2x2(d1: np.ndarray, e: np.ndarray, d2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """dsteqr on the tridiagonal (d1, e, d2): deflation, dlaev2, ascending sort; shapes (n, 2), (n, 2, 2)."""
    ad1, ad2, ae = np.abs(d1), np.abs(d2), np.abs(e)
    with np.errstate(all="ignore"):
        split = (ae == 0) | (ae <= (np.sqrt(ad1) * np.sqrt(ad2)) * _EPS)
        # QL when |d2| >= |d1|, else QR: the same test with the product taken in the other order
        small = np.where(ad2 < ad1, ((_EPS * _EPS) * ad2) * ad1, ((_EPS * _EPS) * ad1) * ad2) + _SAFMIN
        deflated = split | (ae * ae <= small)
    rt1, rt2, c, s = _dlaev2(d1, e, d2)
    w1, w2 = np.where(deflated, d1, rt1), np.where(deflated, d2, rt2)
    c, s = np.where(deflated, 1.0, c), np.where(deflated, 0.0, s)
    # eigenvalues (w1, w2) with eigenvectors (c, s) and (-s, c), swapped if w2 < w1
    swap = w2 < w1
    w = np.stack([np.where(swap, w2, w1), np.where(swap, w1, w2)], axis=1)
    v = np.stack([np.where(swap, -s, c), np.where(swap, c, -s),
                  np.where(swap, c, s), np.where(swap, s, c)], axis=1).reshape(-1, 2, 2)
    return w, v


def _dlaev2(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, ...]:
    """LAPACK's dlaev2 of ``[[a, b], [b, c]]``: ``rt1`` (larger in absolute value), ``rt2`` and
    the unit eigenvector ``(cs1, sn1)`` of ``rt1``, every branch evaluated and picked with where."""
    sm, df, tb = a + c, a - c, b + b
    adf, ab = np.abs(df), np.abs(tb)
    bigger = np.abs(a) > np.abs(c)
    acmx, acmn = np.where(bigger, a, c), np.where(bigger, c, a)
    with np.errstate(all="ignore"):  # the branches not taken may divide by zero
        rt = np.where(adf > ab, adf * np.sqrt(1.0 + (ab / adf) ** 2),
                      np.where(adf < ab, ab * np.sqrt(1.0 + (adf / ab) ** 2), ab * np.sqrt(2.0)))
        rt1 = np.where(sm < 0, 0.5 * (sm - rt), np.where(sm > 0, 0.5 * (sm + rt), 0.5 * rt))
        rt2 = np.where(sm == 0, -0.5 * rt, (acmx / rt1) * acmn - (b / rt1) * b)
        cs = np.where(df >= 0, df + rt, df - rt)
        ct = -tb / cs
        sn_a = 1.0 / np.sqrt(1.0 + ct * ct)
        tn = -cs / tb
        cs_b = 1.0 / np.sqrt(1.0 + tn * tn)
        by_ct = np.abs(cs) > ab
        cs1 = np.where(by_ct, ct * sn_a, np.where(ab == 0, 1.0, cs_b))
        sn1 = np.where(by_ct, sn_a, np.where(ab == 0, 0.0, tn * cs_b))
    same_sign = (sm < 0) == (df < 0)  # sgn1 == sgn2: the vector of rt1 is the rotated one
    return rt1, rt2, np.where(same_sign, -sn1, cs1), np.where(same_sign, cs1, sn1)
