"""The protocol's table of L: each model's row from a few log_density calls, against L set by set."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from gesturecli.evaluate_protocol import log_likelihood_row
from gesturecli.gmm import GMM, LONG_ROWS, average_log_likelihood


def _gmm(rng, k=4, d=3):
    a = rng.normal(size=(k, d, d))
    priors = rng.dirichlet(np.ones(k))
    return GMM(priors, rng.normal(size=(k, d)) * 3, a @ np.transpose(a, (0, 2, 1)) + 0.5 * np.eye(d), priors * 100)


@pytest.mark.parametrize("lengths", [[100] * 6, [1, 37, 100, 5], [3000, 3000, 50, 4000, 1], [LONG_ROWS + 5], []])
def test_row_is_average_log_likelihood_of_each_set(lengths):
    """The L of each set scored alone, bit for bit (also across the LONG_ROWS groupings), but for a
    one-point set (alone, its products take BLAS's matrix-vector path: to 1e-15), and scipy's
    mixture density to 1e-12."""
    rng = np.random.default_rng(len(lengths))
    gmm = _gmm(rng)
    data = [rng.normal(size=(n, 3)) * 4 for n in lengths]
    row = log_likelihood_row(gmm, data)
    assert row.shape == (len(lengths),)
    alone = np.array([average_log_likelihood(gmm, x) for x in data])
    many = np.array([len(x) > 1 for x in data], dtype=bool)
    np.testing.assert_array_equal(row[many], alone[many])
    np.testing.assert_allclose(row, alone, rtol=1e-15, atol=0)
    for x, got in zip(data[:3], row):
        dens = sum(w * multivariate_normal(m, c).pdf(x) for w, m, c in zip(gmm.priors, gmm.means, gmm.covariances))
        assert got == pytest.approx(np.mean(np.log(np.atleast_1d(dens))), rel=1e-12)
