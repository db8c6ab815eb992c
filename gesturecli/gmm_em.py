"""The EM loop of Gaussian mixtures and its M-step hooks (paper 2.3).

:func:`em_starts` runs EM from several starts side by side (their components
stacked, one E-step and one batch M-step for all); :func:`em` is one start.
The M-step is a hook (:class:`MStep`): :class:`BatchMStep` here, the direct
update's and the weighted one in :mod:`gesturecli.incremental`. Densities
and moments come from :mod:`gesturecli.gmm_density`; each iteration's, from the
sufficient statistics of :mod:`gesturecli.gmm_stats`. Pure numpy, no file I/O.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field, replace
from itertools import groupby
from typing import ClassVar, Protocol

import numpy as np

from gesturecli.defaults import DEFAULT_MAX_ITER, DEFAULT_REG_COVAR, DEFAULT_TOL
from gesturecli.errors import DataError, NumericalError
from gesturecli.gmm_density import (
    GMM,
    augmented_data,
    checked_weighted_moments,
    empty_component_threshold,
    finite_points,
    log_gaussian_augmented,
    normalise_responsibilities,
    reg_diagonal,
    weighted_moments_kn,
)
from gesturecli.gmm_stats import MomentStatistics, log_weighted_statistics, moment_statistics, moments_statistics


class ConvergenceWarning(UserWarning):
    """EM stopped at ``max_iter`` before meeting the convergence test."""


@dataclass
class EMResult:
    """Outcome of an EM run.

    Attributes
    ----------
    gmm : GMM
        Final parameters.
    log_likelihoods : list of float
        Average log-likelihood (eq. 3) of the training data after each
        E-step, starting with the initial parameters: non-decreasing up to
        rounding.
    converged : bool
        Whether the convergence test was met before ``max_iter``.
    n_iter : int
        Number of EM iterations (M-steps) run.
    dropped : list of int
        Indices (in the numbering at the time) of components removed as
        empty, with ``drop_empty=True``.
    start_log_likelihoods : list of float
        With :func:`fit_gmm`: the final L of each k-means start (NaN where
        the start collapsed); the result is the best of them.
    """

    gmm: GMM
    log_likelihoods: list[float] = field(default_factory=list)
    converged: bool = False
    n_iter: int = 0
    dropped: list[int] = field(default_factory=list)
    start_log_likelihoods: list[float] = field(default_factory=list)


def has_converged(previous: float | np.ndarray, current: float | np.ndarray, tol: float) -> bool | np.ndarray:
    """The EM convergence test, a relative change of the log-likelihood.

    The paper stops when the ratio of successive average log-likelihoods
    (eq. 3) changes by less than C1 = 0.01, read as
    ``|L(t+1) - L(t)| < C1 |L(t)|``. We use the same test with
    ``max(|L(t)|, 1)`` in place of ``|L(t)|`` so that an average
    log-likelihood near zero does not make it unreachable, and a default
    ``tol`` of 1e-6 (stricter than the paper's 0.01, so results do not
    depend on where a slow climb happened to be stopped); ``--tol 0.01``
    gives the paper's setting. Element-wise on arrays (one test per EM
    start, :func:`em_starts`); on floats, the same test in Python's own arithmetic (the same
    IEEE operations, without numpy's per-call cost).
    """
    if isinstance(previous, float) and isinstance(current, float):
        return abs(current - previous) <= tol * max(abs(previous), 1.0)
    return np.abs(current - previous) <= tol * np.maximum(np.abs(previous), 1.0)


class MStep(Protocol):
    """The M-step of an EM run (:func:`em`), as scikit-learn's ``BaseMixture._m_step``.

    ``step(x, resp)`` gives the new parameters from the data and the
    responsibilities of the last E-step; ``finish(gmm, resp)`` gives the
    returned model from the last parameters and the responsibilities under
    them. ``label`` names the run in the non-convergence warning. An M-step
    with a ``weights`` attribute, shape (N,), weighs the datapoints: the L
    that the convergence test watches is then ``sum_j w_j log p(xi_j) /
    sum_j w_j`` (``incremental.WeightedMStep``).
    """

    label: ClassVar[str]

    def step(self, x: np.ndarray, resp: np.ndarray) -> GMM:
        """New parameters; ``x`` shape (N, D), ``resp`` shape (N, K)."""
        ...

    def finish(self, gmm: GMM, resp: np.ndarray) -> GMM:
        """The model EM returns, from the last parameters and ``resp`` (N, K) under them."""
        ...


def batch_priors(cumulated: np.ndarray, n_points: int) -> np.ndarray:
    """The batch M-step's priors ``pi_k = E_k / N`` (paper 2.3), shape (K,), from E_k (K,)."""
    return cumulated / n_points


@dataclass(frozen=True, eq=False)  # arrays: == has no truth value, hashing is by identity
class BatchMStep:
    """The batch M-step (paper 2.3): responsibility-weighted moments of the data.

    ``E_k = sum_j P_kj``, ``pi_k = E_k / N``, ``mu_k`` and ``Sigma_k`` the
    weighted mean and covariance plus ``reg_covar`` on the diagonal
    (:func:`weighted_moments`). The returned model's E_k are the posteriors
    under its own parameters.

    Attributes
    ----------
    reg_covar : ndarray, shape (D,)
        The regulariser, as :func:`reg_diagonal` checked it.
    """

    reg_covar: np.ndarray
    label: ClassVar[str] = "EM"

    def step(self, x: np.ndarray, resp: np.ndarray) -> GMM:
        """Priors, means, covariances and E_k from ``x`` (N, D) and ``resp`` (N, K)."""
        cumulated, means, covs = checked_weighted_moments(x, resp, self.reg_covar)
        return GMM(batch_priors(cumulated, x.shape[0]), means, covs, cumulated)

    def finish(self, gmm: GMM, resp: np.ndarray) -> GMM:
        """``gmm`` with E_k = sum_j P_kj under its own parameters."""
        return replace(gmm, cumulated_posteriors=resp.sum(axis=0))


class _Batch:
    """EM runs from several starts advanced together: their components side by side.

    ``priors`` (C,), ``means`` (C, D), ``covs`` (C, D, D) and ``post`` (C,) hold the
    components of every active start one after the other (C the sum of their K), ``sizes``
    their number per start, ``ids`` each start's index in the caller's list and ``resp``
    (C, N) the responsibilities of the last E-step, in the same rows. Plain arrays rather
    than a :class:`GMM` (whose checks cost more than a small iteration): the loop changes
    them in place of building new objects.
    """

    __slots__ = ("priors", "means", "covs", "post", "sizes", "ids", "resp", "log_dens", "diff", "terms",
                 "first", "runs")

    def __init__(self, priors, means, covs, post, sizes, ids, resp=None) -> None:
        self.priors, self.means, self.covs, self.post = priors, means, covs, post
        self.sizes, self.ids, self.resp, self.log_dens = tuple(sizes), tuple(ids), resp, None
        self.diff = None  # xi_j - mu_k (K, D, N) for the current means, when the M-step left them
        self.terms = None  # their GaussianTerms, when the M-step left them
        self.first = np.cumsum((0, *self.sizes)).tolist()
        self.runs = [(k, len(list(g))) for k, g in groupby(self.sizes)]

    @staticmethod
    def of(gmms: list[GMM], ids: list[int]) -> _Batch:
        """The starts ``gmms``, numbered ``ids``, side by side."""
        return _Batch(*(np.concatenate([getattr(g, f) for g in gmms])
                        for f in ("priors", "means", "covariances", "cumulated_posteriors")),
                      [g.n_components for g in gmms], ids)

    def rows(self, i: int) -> slice:
        """The rows (components) of the i-th active start."""
        return slice(self.first[i], self.first[i + 1])

    def start(self, i: int) -> GMM:
        """The i-th active start's own GMM."""
        b = self.rows(i)
        return GMM(self.priors[b], self.means[b], self.covs[b], self.post[b])

    def keep(self, keep: list[int]) -> _Batch:
        """Only the active starts at positions ``keep`` (none: an empty batch, ``ids == ()``)."""
        rows = np.concatenate([np.arange(self.first[i], self.first[i + 1]) for i in keep]) if keep \
            else np.zeros(0, dtype=int)
        return _Batch(self.priors[rows], self.means[rows], self.covs[rows], self.post[rows],
                      [self.sizes[i] for i in keep], [self.ids[i] for i in keep],
                      None if self.resp is None else self.resp[rows])


def _batch_e_step(xt1: np.ndarray | None, stats: MomentStatistics | None, b: _Batch) -> None:
    """The E-step (:func:`posteriors`) of every active start, all components at once.

    Sets ``b.resp`` (each column summing to one within a start) and
    ``b.log_dens``, log p(xi_j) under each start, shape (S, N). One product with the
    sufficient statistics (:func:`log_weighted_statistics`; from the deviations,
    :func:`log_gaussian`'s way, when D is too large for them).
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        if stats is not None:
            w = log_weighted_statistics(stats, np.log(b.priors), b.means, b.covs, b.terms)
        else:
            w = log_gaussian_augmented(xt1, b.means, b.covs, b.diff)
            w += np.log(b.priors)[:, None]
        b.resp, b.log_dens = normalise_responsibilities(w, b.runs)


def _batch_m_step(x: np.ndarray, xt1: np.ndarray | None, stats: MomentStatistics | None, b: _Batch,
                  step: MStep) -> None:
    """The M-step of every active start: the batch one for all at once, a custom one for one start.

    The batch one sums the sufficient statistics (:func:`moments_statistics`; the centred
    two-pass products when D is too large for them).
    """
    if not isinstance(step, BatchMStep):
        g = step.step(x, b.resp.T)
        b.priors, b.means, b.covs, b.post = g.priors, g.means, g.covariances, g.cumulated_posteriors
        b.diff = b.terms = None
        return
    if stats is not None:
        (cumulated, means, covs, terms), diff = moments_statistics(stats, b.resp, step.reg_covar), None
    else:
        (cumulated, means, covs, diff), terms = weighted_moments_kn(xt1, b.resp, step.reg_covar), None
    priors = batch_priors(cumulated, x.shape[0])
    # A NaN or Inf in E_k or the means reaches the covariances; the statistics' M-step has checked them.
    if (terms is None if stats is not None else not np.isfinite(covs).all()):
        GMM(priors, means, covs, cumulated)  # raises the NumericalError that names what is not finite
    b.priors, b.means, b.covs, b.post, b.diff, b.terms = priors, means, covs, cumulated, diff, terms


def _guarded(fn, b: _Batch, results: list, single: bool) -> _Batch:
    """``fn(b)`` (which updates ``b``), setting aside the starts that make it raise NumericalError.

    Each start is then tried alone: a failing one gets its error in
    ``results`` (the error a run from it alone raises) and leaves the batch,
    and ``fn`` runs again on the others. With ``single`` (the caller gave one
    start) the error propagates.
    """
    try:
        fn(b)
        return b
    except NumericalError:
        if single:
            raise
    ok = []
    for i, s in enumerate(b.ids):
        try:
            fn(b.keep([i]))
            ok.append(i)
        except NumericalError as exc:
            results[s] = exc
    b = b.keep(ok)
    if ok:
        fn(b)
    return b


def _drop_empty(b: _Batch, results: list) -> _Batch:
    """The starts without the components that explain no datapoint, with a warning each."""
    keep = b.resp.sum(axis=1) > empty_component_threshold(b.resp.shape[1])
    if keep.all():
        return b
    gmms, parts = [], []
    for i, s in enumerate(b.ids):
        rows = b.rows(i)
        part, kept, g = b.resp[rows].T, keep[rows], b.start(i)
        if not kept.all():
            lost = [int(k) for k in np.flatnonzero(~kept)]
            warnings.warn(
                f"component(s) {[k + 1 for k in lost]} no longer explain any datapoint and were "
                f"removed (K: {part.shape[1]} -> {int(kept.sum())})",
                stacklevel=4,
            )
            results[s].dropped.extend(lost)
            part = part[:, kept] / part[:, kept].sum(axis=1, keepdims=True)
            g = GMM(g.priors[kept], g.means[kept], g.covariances[kept], g.cumulated_posteriors[kept])
        gmms.append(g)
        parts.append(part.T)
    out = _Batch.of(gmms, list(b.ids))
    out.resp = np.vstack(parts)
    return out


def _record(b: _Batch, hist: np.ndarray, it: int, tol: float, step: MStep) -> list[int]:
    """Write each active start's L at iteration ``it``; the positions of those that meet :func:`has_converged`.

    The test is :func:`has_converged` on every start at once. L is the mean
    of log p(xi_j), weighted by the M-step's ``weights`` when it has them.
    """
    ids = list(b.ids)
    weights = getattr(step, "weights", None)
    if len(ids) == 1:  # one start (em, the updates): the mean and the test on floats
        if weights is None:  # the mean, as np.mean computes it (a sum, then one division)
            one = float(np.add.reduce(b.log_dens[0])) / b.log_dens.shape[1]
        else:
            one = float(np.average(b.log_dens, axis=1, weights=weights)[0])
        hist[ids[0], it] = one
        return [0] if it and has_converged(float(hist[ids[0], it - 1]), one, tol) else []
    if weights is None:
        current = np.add.reduce(b.log_dens, axis=1) / b.log_dens.shape[1]
    else:
        current = np.average(b.log_dens, axis=1, weights=weights)
    hist[ids, it] = current
    if it == 0:
        return []
    return np.flatnonzero(has_converged(hist[ids, it - 1], current, tol)).tolist()


def _finish(b: _Batch, positions: list[int], results: list, hist: np.ndarray, it: int, step: MStep,
            converged: bool) -> None:
    """Fill the results of the active starts at ``positions``, stopped at iteration ``it``."""
    for i in positions:
        res = results[b.ids[i]]
        res.log_likelihoods = hist[b.ids[i], : it + 1].tolist()
        res.n_iter, res.converged = it, converged
        res.gmm = step.finish(b.start(i), b.resp[b.rows(i)].T)


def em_starts(
    x: np.ndarray,
    inits: list[GMM],
    *,
    reg_covar: float | np.ndarray = DEFAULT_REG_COVAR,
    tol: float = DEFAULT_TOL,
    max_iter: int = DEFAULT_MAX_ITER,
    drop_empty: bool = False,
    m_step: MStep | None = None,
) -> list[EMResult | NumericalError]:
    """The EM loop (paper 2.3), from several starts at once: :func:`em` for each.

    Each start's run is the one :func:`em` makes from it alone (the same
    iterations and stop, up to float round-off), but the E-steps and
    M-steps of the starts still running are computed together, their
    components side by side (starts of different K too), so that the fixed
    cost of an iteration is paid once for all. A start stops when it meets
    :func:`has_converged` (the others go on) or at ``max_iter``, with a
    :class:`ConvergenceWarning`.

    Parameters
    ----------
    x : ndarray, shape (N, D)
    inits : list of GMM
        The starts.
    reg_covar, tol, max_iter, drop_empty, m_step
        As in :func:`em`; a custom ``m_step`` runs one start.

    Returns
    -------
    list of EMResult or NumericalError
        Per start, its result or the error that stopped it (a collapsed
        component), the one :func:`em` raises from it; with a single start,
        that error is raised.

    Raises
    ------
    DataError
        If ``x`` is empty or holds a NaN or an infinity (:func:`finite_points`).
    """
    x = finite_points(x)
    if m_step is not None and len(inits) != 1:
        raise DataError("a custom M-step runs one start at a time")
    step = BatchMStep(reg_diagonal(reg_covar, x.shape[1])) if m_step is None else m_step
    stats, single = moment_statistics(x), len(inits) == 1
    xt1 = augmented_data(x) if stats is None else None  # the deviations' data, when D is too large for the statistics
    results: list = [EMResult(gmm=g) for g in inits]
    hist = np.empty((len(inits), max_iter + 1))
    b = _Batch.of(inits, list(range(len(inits))))
    for it in range(max_iter + 1):
        if it > 0:
            if drop_empty:
                b = _drop_empty(b, results)
            b = _guarded(lambda s: _batch_m_step(x, xt1, stats, s, step), b, results, single)
        if b.ids:
            b = _guarded(lambda s: _batch_e_step(xt1, stats, s), b, results, single)
        if not b.ids:
            break
        done = _record(b, hist, it, tol, step)
        if done:
            _finish(b, done, results, hist, it, step, True)
            b = b.keep(sorted(set(range(len(b.ids))) - set(done)))
        if not b.ids:
            break
    for s in b.ids:  # the starts still running reached max_iter
        h = hist[s]
        warnings.warn(f"{step.label} did not converge in {max_iter} iterations "
                      f"(last change {h[max_iter] - h[max_iter - 1]:.3g}); raise --max-iter or --tol",
                      ConvergenceWarning, stacklevel=3)
    _finish(b, list(range(len(b.ids))), results, hist, max_iter, step, False)
    return results


def em(
    x: np.ndarray,
    init: GMM,
    *,
    reg_covar: float | np.ndarray = DEFAULT_REG_COVAR,
    tol: float = DEFAULT_TOL,
    max_iter: int = DEFAULT_MAX_ITER,
    drop_empty: bool = False,
    m_step: MStep | None = None,
) -> EMResult:
    """Expectation-Maximisation from given initial parameters (paper 2.3).

    E-step (:func:`posteriors`):
    ``P_kj = pi_k N(xi_j; mu_k, Sigma_k) / sum_i pi_i N(xi_j; mu_i, Sigma_i)``.
    M-step: ``m_step``, by default the batch one (:class:`BatchMStep`:
    ``E_k = sum_j P_kj``, ``pi_k = E_k / N``, ``mu_k`` and ``Sigma_k`` the
    responsibility-weighted mean and covariance plus ``reg_covar`` on the
    diagonal); the direct update (paper 2.5.1) passes its own. Stops by
    :func:`has_converged` on the average log-likelihood of ``x``.

    Parameters
    ----------
    x : ndarray, shape (N, D)
        Training data.
    init : GMM
        Starting parameters (for example from :func:`kmeans_init`).
    reg_covar : float or ndarray, shape (D,)
        Non-negative regulariser of the default M-step, added to every
        covariance diagonal (one value, or one per dimension).
    tol : float
        Convergence tolerance of :func:`has_converged`.
    max_iter : int
        Maximum number of iterations; reaching it issues a
        :class:`ConvergenceWarning`.
    drop_empty : bool
        What to do when a component ends up with no responsibility at all:
        ``False`` (batch fits) raises :class:`NumericalError`; ``True``
        (refining an existing model, where a component can become
        redundant) removes it and records its index in
        :attr:`EMResult.dropped`, with a warning.
    m_step : MStep, optional
        The M-step; default ``BatchMStep(reg_covar)``.

    Returns
    -------
    EMResult
    """
    return em_starts(x, [init], reg_covar=reg_covar, tol=tol, max_iter=max_iter, drop_empty=drop_empty,
                     m_step=m_step)[0]
