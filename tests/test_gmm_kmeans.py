"""The k-means start's batched pieces against the start-by-start loops they replace, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from gesturecli.errors import NumericalError
from gesturecli.gmm_kmeans import (
    _cluster_means,
    _kmeans_plus_plus,
    clusters_gmm,
    clusters_gmms,
    kmeans_plus_plus_starts,
    kmeans_starts,
)


def _data(kind: str) -> np.ndarray:
    rng = np.random.default_rng(21)
    if kind == "spread":  # scales far apart, as time steps next to latent postures
        return rng.standard_normal((400, 4)) * np.array([30.0, 1.0, 1e-3, 5.0])
    if kind == "heap":  # a heap of duplicates next to spread points
        x = rng.standard_normal((60, 3))
        return np.vstack([x, np.repeat(x[:1], 40, axis=0)])
    if kind == "wide":  # D >= 8: numpy's pairwise sums over a row
        return rng.standard_normal((150, 9))
    return np.repeat(np.array([[0.0, 0.0], [1.0, 1.0]]), 10, axis=0)  # "two": 2 distinct points


@pytest.mark.parametrize("kind", ["spread", "heap", "wide", "two"])
@pytest.mark.parametrize("n_clusters", [1, 2, 3, 7])
def test_seeding_side_by_side_is_the_loop_bit_for_bit(kind, n_clusters):
    """Start i's centres are _kmeans_plus_plus's i-th from the same generator, and the generator
    is left where the loop leaves it (the "two" data, 3 or more clusters, take the loop's
    total == 0 branch: the generator is rewound and the starts seeded one by one)."""
    z = _data(kind)
    ours_rng, ref_rng = np.random.default_rng(8), np.random.default_rng(8)
    got = kmeans_plus_plus_starts(z, n_clusters, ours_rng, 6)
    ref = np.stack([_kmeans_plus_plus(z, n_clusters, ref_rng) for _ in range(6)])
    np.testing.assert_array_equal(got, ref)
    assert ours_rng.random() == ref_rng.random()  # the same draws were taken, no more, no fewer
    assert ours_rng.integers(1000) == ref_rng.integers(1000)
    if n_clusters > 1:
        assert len({g.tobytes() for g in got}) > 1  # the starts differ


def test_seeding_centres_are_points_drawn_by_squared_distance():
    """A closed form: from a first centre, the next centre is point j with probability
    d_j^2 / sum d^2 (k-means++); 20,000 seedings of 2 centres on 4 points hit each point within
    5 standard errors of that."""
    z = np.array([[0.0], [1.0], [3.0], [6.0]])
    rng = np.random.default_rng(3)
    centres = kmeans_plus_plus_starts(z, 2, rng, 20_000)[:, :, 0]
    from_zero = centres[centres[:, 0] == 0.0, 1]
    p = np.array([0.0, 1.0, 9.0, 36.0]) / 46.0
    freq = np.array([(from_zero == v).mean() for v in z[:, 0]])
    se = np.sqrt(p * (1 - p) / from_zero.size)
    assert np.all(np.abs(freq - p) <= 5 * se + 1e-12)
    assert 0.2 < (centres[:, 0] == 0.0).mean() < 0.3  # the first centre uniform


def test_cluster_means_are_the_bincounts_per_start_and_dimension():
    rng = np.random.default_rng(5)
    zt = rng.standard_normal((3, 250)) * 1e3
    labels = np.stack([rng.permutation(np.arange(250) % 5) for _ in range(4)])
    got = _cluster_means(zt, labels, 5)
    for s in range(4):
        counts = np.bincount(labels[s], minlength=5)
        ref = np.stack([np.bincount(labels[s], weights=zd, minlength=5) for zd in zt], axis=1) / counts[:, None]
        np.testing.assert_array_equal(got[s], ref)
        np.testing.assert_allclose(got[s], [zt[:, labels[s] == c].mean(axis=1) for c in range(5)], rtol=1e-12)


def test_kmeans_starts_with_degenerate_seeding_still_gives_non_empty_clusters():
    labels = kmeans_starts(_data("two"), 3, np.random.default_rng(0), 4)
    assert all(set(row) == {0, 1, 2} for row in labels)


@pytest.mark.parametrize("reg_covar", [1e-6, np.array([1e-3, 1e-6, 1e-9, 0.0])])
def test_clusters_gmms_are_clusters_gmm_start_by_start_bit_for_bit(reg_covar):
    x = _data("spread")
    labels = kmeans_starts(x, 5, np.random.default_rng(2), 8)
    got = clusters_gmms(x, labels, 5, reg_covar)
    for row, gmm in zip(labels, got):
        ref = clusters_gmm(x, row, 5, reg_covar)
        for name in ("priors", "means", "covariances", "cumulated_posteriors"):
            np.testing.assert_array_equal(getattr(gmm, name), getattr(ref, name))
        # and the moments themselves, independently: a cluster's mean and biased covariance
        c = int(row[0])
        np.testing.assert_allclose(gmm.means[c], x[row == c].mean(axis=0), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(gmm.covariances[c] - np.diag(np.broadcast_to(reg_covar, 4)),
                                   np.cov(x[row == c].T, bias=True), rtol=1e-9, atol=1e-12)


def test_clusters_gmms_keeps_one_start_error_to_that_start():
    """A start with an empty cluster is its own NumericalError; the other starts are still fitted."""
    x = _data("spread")
    labels = kmeans_starts(x, 3, np.random.default_rng(2), 3)
    labels[1][labels[1] == 2] = 0  # start 2 loses cluster 3
    got = clusters_gmms(x, labels, 3, 1e-6)
    assert isinstance(got[1], NumericalError)
    for i in (0, 2):
        np.testing.assert_array_equal(got[i].covariances, clusters_gmm(x, labels[i], 3, 1e-6).covariances)
