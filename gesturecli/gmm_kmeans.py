"""The k-means start of EM: Lloyd's k-means with k-means++ seeding, clusters as a GMM (paper 2.3).

Pure numpy (importing ``scipy.cluster.vq`` would cost 0.8 s at start-up), no file I/O.
"""

from __future__ import annotations

import numpy as np

from gesturecli.defaults import DEFAULT_REG_COVAR
from gesturecli.errors import DataError, NumericalError
from gesturecli.gmm_density import GMM, LONG_ROWS, weighted_moments


def kmeans(
    x: np.ndarray, n_clusters: int, rng: np.random.Generator, max_iter: int = 100
) -> np.ndarray:
    """Lloyd's k-means with k-means++ seeding, on standardised data.

    Each dimension is scaled to unit variance first so that time (in steps)
    does not outweigh the latent postures. Written here rather than taken
    from ``scipy.cluster.vq`` only because importing that costs 0.8 s, paid
    on every CLI call.

    Parameters
    ----------
    x : ndarray, shape (N, D)
    n_clusters : int
    rng : numpy.random.Generator
        Source of the seeding, for reproducibility.
    max_iter : int

    Returns
    -------
    ndarray of int, shape (N,)
        Cluster label of each point; every cluster is non-empty.
    """
    return kmeans_starts(x, n_clusters, rng, 1, max_iter)[0]


def kmeans_starts(x: np.ndarray, n_clusters: int, rng: np.random.Generator, n_starts: int,
                  max_iter: int = 100) -> np.ndarray:
    """:func:`kmeans` ``n_starts`` times from one generator, the Lloyd iterations of all at once.

    Start i is the clustering :func:`kmeans` gives from ``rng`` after the
    starts before it: the seedings draw from ``rng`` one after the other
    (the Lloyd iterations draw nothing), then every start iterates side by
    side until its labels stop changing.

    Returns
    -------
    ndarray of int, shape (n_starts, N)
    """
    n = x.shape[0]
    if n_clusters > n:
        raise DataError(f"cannot make {n_clusters} clusters from {n} points")
    scale = x.std(axis=0)
    scale[scale == 0] = 1.0
    z = (x - x.mean(axis=0)) / scale
    centres = kmeans_plus_plus_starts(z, n_clusters, rng, n_starts)  # (S, C, D)
    zt = np.ascontiguousarray(z.T)  # (D, N): the distances below reduce over D along rows
    labels = np.full((n_starts, n), -1)
    going = np.arange(n_starts)
    offsets = (np.arange(n_starts) * n_clusters)[:, None]
    for _ in range(max_iter):
        dist = _squared_distances(zt, centres[going])  # (S, C, N)
        new_labels = np.argmin(dist, axis=1)
        counts = np.bincount((new_labels + offsets[: len(going)]).ravel(),
                             minlength=len(going) * n_clusters).reshape(len(going), n_clusters)
        for i in np.flatnonzero((counts == 0).any(axis=1)):
            _reseed_empty(new_labels[i], dist[i], n_clusters)
        moved = ~(new_labels == labels[going]).all(axis=1)
        labels[going] = new_labels
        going, new_labels = going[moved], new_labels[moved]
        if not going.size:
            break
        centres[going] = _cluster_means(zt, new_labels, n_clusters)
    return labels


def _cluster_means(zt: np.ndarray, labels: np.ndarray, n_clusters: int) -> np.ndarray:
    """Lloyd's update, the mean of each cluster's points, for every start at once.

    One ``np.bincount`` over (dimension, start, cluster) bins: each bin adds its points in
    point order, as a ``np.bincount`` per start and dimension does, so the sums are theirs bit
    for bit.

    Parameters
    ----------
    zt : ndarray, shape (D, N)
    labels : ndarray of int, shape (S, N)
        Every cluster non-empty.
    n_clusters : int
        C.

    Returns
    -------
    ndarray, shape (S, C, D)
    """
    n_dims, n = zt.shape
    n_bins = labels.shape[0] * n_clusters
    flat = (labels + (np.arange(labels.shape[0]) * n_clusters)[:, None]).ravel()  # (S N,)
    counts = np.bincount(flat, minlength=n_bins)
    by_dim = (flat + (np.arange(n_dims) * n_bins)[:, None]).ravel()  # (D S N,)
    weights = np.broadcast_to(zt[:, None, :], (n_dims, labels.shape[0], n)).ravel()
    sums = np.bincount(by_dim, weights=weights, minlength=n_dims * n_bins).reshape(n_dims, n_bins)
    return (sums.T / counts[:, None]).reshape(labels.shape[0], n_clusters, n_dims)


def _squared_distances(zt: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """``sum_d (z_dn - c_scd)^2``, shape (S, C, N), from ``zt`` (D, N) and ``centres`` (S, C, D).

    One dimension at a time, added in order: the sum over D of the squares, as ``((z - c) ** 2).sum``
    of the (S, C, D, N) differences gives it bit for bit, without that array.
    """
    dist = np.subtract(zt[0], centres[:, :, 0, None])
    dist *= dist
    for d in range(1, zt.shape[0]):
        diff = np.subtract(zt[d], centres[:, :, d, None])
        diff *= diff
        dist += diff
    return dist


def kmeans_plus_plus_starts(z: np.ndarray, n_clusters: int, rng: np.random.Generator,
                            n_starts: int) -> np.ndarray:
    """:func:`_kmeans_plus_plus` ``n_starts`` times from one generator, the starts side by side.

    Start i's centres are those :func:`_kmeans_plus_plus` draws from ``rng`` after the starts
    before it, bit for bit, and ``rng`` is left where it leaves it. Start by start, its draws are
    ``rng.integers(N)`` then ``C - 1`` uniforms, whatever the data: they are drawn first, in that
    order, and each next centre is the point where the uniform falls on the cumulated squared
    distances, ``rng.choice(N, p=closest / total)``'s inverse-CDF rule (its ``cumsum``, divided
    by the last entry, ``searchsorted(u, side="right")``). Only when every remaining point of a
    start coincides with a centre (``total == 0``) does the loop draw otherwise
    (``rng.integers``); then ``rng`` is put back where it was and the starts are seeded one
    after the other.

    Parameters
    ----------
    z : ndarray, shape (N, D)
    n_clusters : int
        C >= 1.
    rng : numpy.random.Generator
    n_starts : int
        S.

    Returns
    -------
    ndarray, shape (S, C, D)
    """
    n = z.shape[0]
    state = rng.bit_generator.state
    first = np.empty(n_starts, dtype=np.intp)
    uniforms = np.empty((n_starts, n_clusters - 1))
    for s in range(n_starts):  # the draws of the loop below, start after start
        first[s] = rng.integers(n)
        uniforms[s] = rng.random(n_clusters - 1)
    centres = np.empty((n_starts, n_clusters, z.shape[1]))
    centres[:, 0] = z[first]
    closest = np.sum((z - centres[:, :1]) ** 2, axis=2)  # (S, N), per start as in _kmeans_plus_plus
    for c in range(1, n_clusters):
        total = closest.sum(axis=1)
        if not np.all(total > 0):
            rng.bit_generator.state = state
            return np.stack([_kmeans_plus_plus(z, n_clusters, rng) for _ in range(n_starts)])
        cdf = np.cumsum(closest / total[:, None], axis=1)
        cdf /= cdf[:, -1:]
        centres[:, c] = z[np.count_nonzero(cdf <= uniforms[:, c - 1, None], axis=1)]
        np.minimum(closest, np.sum((z - centres[:, c, None]) ** 2, axis=2), out=closest)
    return centres


def _kmeans_plus_plus(z: np.ndarray, n_clusters: int, rng: np.random.Generator) -> np.ndarray:
    """k-means++ seeding: the first centre at random, each next one drawn by squared distance.

    ``z`` shape (N, D); returns the centres, shape (C, D).
    """
    n = z.shape[0]
    centres = np.empty((n_clusters, z.shape[1]))
    centres[0] = z[rng.integers(n)]
    closest = np.sum((z - centres[0]) ** 2, axis=1)
    for c in range(1, n_clusters):
        total = closest.sum()
        if total <= 0:  # all remaining points coincide with a centre
            idx = rng.integers(n)
        else:
            idx = int(rng.choice(n, p=closest / total))
        centres[c] = z[idx]
        closest = np.minimum(closest, np.sum((z - centres[c]) ** 2, axis=1))
    return centres


def _reseed_empty(labels: np.ndarray, dist: np.ndarray, n_clusters: int) -> None:
    """Give each empty cluster, in turn, the point farthest from its centre (in place).

    ``labels`` shape (N,), ``dist`` shape (C, N) the squared distances to the centres.
    """
    points = np.arange(labels.shape[0])
    for c in range(n_clusters):
        if not np.any(labels == c):
            far = int(np.argmax(dist[labels, points]))
            labels[far] = c


def kmeans_init(x: np.ndarray, n_components: int, rng: np.random.Generator,
                reg_covar: float | np.ndarray = DEFAULT_REG_COVAR) -> GMM:
    """Initial GMM from a k-means segmentation (paper 2.3).

    Priors, means and covariances are those of the hard k-means clusters
    (an M-step with one-hot responsibilities).

    Parameters
    ----------
    x : ndarray, shape (N, D)
    n_components : int
    rng : numpy.random.Generator
    reg_covar : float or ndarray, shape (D,)

    Returns
    -------
    GMM
    """
    return clusters_gmm(x, kmeans(x, n_components, rng), n_components, reg_covar)


def clusters_gmm(x: np.ndarray, labels: np.ndarray, n_components: int,
                  reg_covar: float | np.ndarray) -> GMM:
    """The GMM of hard clusters: :func:`kmeans_init` from the labels (N,)."""
    resp = np.zeros((x.shape[0], n_components))
    resp[np.arange(x.shape[0]), labels] = 1.0
    cumulated, means, covs = weighted_moments(x, resp, reg_covar)
    return GMM(cumulated / x.shape[0], means, covs, cumulated)


def clusters_gmms(x: np.ndarray, labels: np.ndarray, n_components: int,
                  reg_covar: float | np.ndarray) -> list[GMM | NumericalError]:
    """:func:`clusters_gmm` of every start's labels, or the NumericalError it raises, start by start.

    Below :data:`gesturecli.gmm_density.LONG_ROWS` points, one :func:`weighted_moments` call
    over the S K clusters side by side (one-hot responsibilities, shape (N, S K)), whose sums
    are per component (the same whatever the other components), so each start's GMM is
    :func:`clusters_gmm`'s bit for bit; from it on (one matrix product for all components
    there), and when that call fails, start by start.

    Parameters
    ----------
    x : ndarray, shape (N, D)
    labels : ndarray of int, shape (S, N)
    n_components : int
    reg_covar : float or ndarray, shape (D,)

    Returns
    -------
    list of GMM or NumericalError, length S
    """
    n_starts, n = labels.shape
    if n_starts > 1 and n < LONG_ROWS:
        resp = np.zeros((n, n_starts * n_components))
        resp[np.arange(n), (labels + (np.arange(n_starts) * n_components)[:, None])] = 1.0
        try:
            moments = weighted_moments(x, resp, reg_covar)
        except NumericalError:
            pass
        else:
            cumulated, means, covs = (m.reshape(n_starts, n_components, *m.shape[1:]) for m in moments)
            return [_or_error(GMM, c / n, m, v, c) for c, m, v in zip(cumulated, means, covs)]
    return [_or_error(clusters_gmm, x, row, n_components, reg_covar) for row in labels]


def _or_error(make, *args) -> GMM | NumericalError:
    """``make(*args)``, or the NumericalError it raises."""
    try:
        return make(*args)
    except NumericalError as exc:
        return exc
