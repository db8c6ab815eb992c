"""Gaussian mixture model: BIC selection of K and the fit from k-means starts (paper 2.3).

The pieces live in their own modules and are re-exported here, so
``gesturecli.gmm`` stays the one name to import: densities
(:mod:`gesturecli.gmm_density`), the EM loop and its M-step hooks
(:mod:`gesturecli.gmm_em`), the k-means start (:mod:`gesturecli.gmm_kmeans`).
Pure numpy (no scipy import) so that the command line starts quickly; no file I/O.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from gesturecli.defaults import (  # noqa: F401 - re-exported: the defaults' home is gesturecli.defaults
    DEFAULT_MAX_ITER,
    DEFAULT_N_INIT,
    DEFAULT_REG_COVAR,
    DEFAULT_REG_FRACTION,
    DEFAULT_TOL,
)
from gesturecli.errors import DataError, NumericalError, SettingError
from gesturecli.gmm_density import (  # noqa: F401 - re-exported: gesturecli.gmm is the mixture's public name
    GMM,
    LONG_ROWS,
    average_log_likelihood,
    cholesky_factors,
    finite_points,
    log_density,
    log_gaussian,
    logsumexp,
    n_parameters,
    posteriors,
    reg_diagonal,
    scale_aware_reg_covar,
    scatter,
    weighted_moments,
)
from gesturecli.gmm_em import (  # noqa: F401 - re-exported
    BatchMStep,
    ConvergenceWarning,
    EMResult,
    MStep,
    em,
    em_starts,
    has_converged,
)
from gesturecli.gmm_kmeans import (  # noqa: F401 - re-exported
    clusters_gmm,
    clusters_gmms,
    kmeans,
    kmeans_init,
    kmeans_starts,
)

#: Relative difference of final log-likelihoods below which two k-means starts are a tie.
_TIE = 1e-12


def bic(gmm: GMM, x: np.ndarray) -> float:
    """Bayesian information criterion, ``-2 sum_j log p(xi_j) + n_p log N``.

    Lower is better; used to choose K (paper 2.3).
    """
    n = x.shape[0]
    return float(-2.0 * np.sum(log_density(gmm, x)) + n_parameters(gmm.n_components, gmm.n_dims) * np.log(n))


def max_supported_components(n_points: int, n_dims: int) -> int:
    """Largest K whose GMM has fewer free parameters than there are datapoints.

    The upper end of the range BIC may be widened to (:func:`select_by_bic`);
    0 when not even one component qualifies.
    """
    k = 0
    while n_parameters(k + 1, n_dims) < n_points:
        k += 1
    return k


@dataclass
class Selection:
    """Result of choosing K by BIC.

    Attributes
    ----------
    result : EMResult
        EM result of the chosen K.
    ks : list of int
        Candidate K values that could be fitted.
    bics : list of float
        Their BIC.
    log_likelihoods : list of float
        Their average log-likelihood (eq. 3) on the training data.
    skipped : dict of int to str
        K values that could not be fitted, with the reason.
    kmax : int
        Largest K asked for; ``ks`` goes beyond it when the range was widened.
    """

    result: EMResult
    ks: list[int]
    bics: list[float]
    log_likelihoods: list[float]
    skipped: dict[int, str]
    kmax: int = 0

    @property
    def chosen(self) -> int:
        """The chosen number of components."""
        return self.result.gmm.n_components

    @property
    def widened(self) -> bool:
        """Whether K beyond ``kmax`` were tried because the best K was the largest."""
        return bool(self.ks) and max(self.ks) > self.kmax

    @property
    def at_edge(self) -> bool:
        """Whether the lowest BIC is at the largest K fitted (the curve may still fall)."""
        return len(self.ks) > 1 and self.chosen == max(self.ks)


def format_bic_curve(ks: list[int] | tuple[int, ...], bics: list[float] | tuple[float, ...]) -> str:
    """``"K=1: 812.3, K=2: 640.1, ..."``, the BIC curve for messages."""
    return ", ".join(f"K={k}: {b:.1f}" for k, b in zip(ks, bics))


def fit_gmm(
    x: np.ndarray,
    n_components: int,
    *,
    seed: int = 0,
    reg_covar: float | np.ndarray = DEFAULT_REG_COVAR,
    tol: float = DEFAULT_TOL,
    max_iter: int = DEFAULT_MAX_ITER,
    n_init: int = DEFAULT_N_INIT,
) -> EMResult:
    """Fit a K-component GMM by EM from the best of several seeded k-means starts.

    EM is run from ``n_init`` k-means starts drawn one after the other from
    one generator seeded with ``seed`` (so the first start is the one a
    single-start fit uses) and the result with the highest average
    log-likelihood (eq. 3) on ``x`` is kept; ties (equal up to float
    round-off) keep the earliest. The starts' EM runs are computed together
    (:func:`em_starts`). A start
    whose components collapse is skipped; :attr:`EMResult.start_log_likelihoods`
    lists every start's final L (NaN for a skipped one).

    Parameters
    ----------
    x : ndarray, shape (N, D)
    n_components : int
    seed : int
        Seed of the k-means++ seedings.
    reg_covar : float or ndarray, shape (D,)
    tol, max_iter
        As in :func:`em`.
    n_init : int
        Number of k-means starts, >= 1.

    Raises
    ------
    DataError
        When N is smaller than the number of free parameters (``n_init`` >= 1 is trusted), or
        a datapoint is not finite.
    SettingError
        When ``n_components`` is below 1.
    NumericalError
        When the components collapse from every start.
    """
    x = finite_points(x)
    runs = _kmeans_starts(x, n_components, seed, reg_covar, n_init)
    return _best_start(_run_starts(x, [runs], reg_covar=reg_covar, tol=tol, max_iter=max_iter)[0])


def _kmeans_starts(x: np.ndarray, n_components: int, seed: int, reg_covar: float | np.ndarray,
                   n_init: int) -> list[GMM | NumericalError]:
    """The ``n_init`` k-means starts of :func:`fit_gmm` (a NumericalError for one that collapsed).

    Raises
    ------
    DataError
        When N is smaller than the number of free parameters (``n_init`` >= 1 is trusted).
    """
    n, d = x.shape
    if n_components < 1:
        raise SettingError("n_components", n_components, "must be at least 1")
    n_par = n_parameters(n_components, d)
    if n < n_par:
        raise DataError(
            f"{n} datapoints are fewer than the {n_par} parameters of a {n_components}-component "
            f"GMM in {d} dimensions; use fewer components (--components, --kmax), fewer latent "
            "dimensions (--latent-dims, or a smaller --variance), more points per demonstration "
            "(--steps) or more demonstrations"
        )
    labels = kmeans_starts(x, n_components, np.random.default_rng(seed), n_init)
    return clusters_gmms(x, labels, n_components, reg_covar)  # kmeans_init's, start by start


def _run_starts(x: np.ndarray, groups: list[list], **em_kw) -> list[list]:
    """EM from every start of every group (list of GMM or NumericalError) in one :func:`em_starts` call.

    Returns the groups with each GMM start replaced by its EMResult or NumericalError.
    """
    where = [(g, i) for g, runs in enumerate(groups) for i, r in enumerate(runs) if isinstance(r, GMM)]
    try:
        done = em_starts(x, [groups[g][i] for g, i in where], **em_kw) if where else []
    except NumericalError as exc:  # a single start raises its error
        done = [exc]
    out = [list(runs) for runs in groups]
    for (g, i), r in zip(where, done):
        out[g][i] = r
    return out


def _best_start(runs: list[EMResult | NumericalError]) -> EMResult:
    """The run with the highest final L, with every start's L; if none ran, the first error.

    Starts whose final L are equal up to float round-off (within
    :data:`_TIE` relative) are ties, and the earliest of them is kept: two
    starts that reach the same optimum (often with the components in
    another order) differ by a few units in the last place, and which is
    larger depends on the order of the floating-point operations.
    """
    lls = [r.log_likelihoods[-1] if isinstance(r, EMResult) else float("nan") for r in runs]
    if all(np.isnan(lls)):
        raise next(r for r in runs if isinstance(r, NumericalError))
    top = float(np.nanmax(lls))
    best = next(r for r, ll in zip(runs, lls) if ll >= top - _TIE * max(abs(top), 1.0))
    best.start_log_likelihoods = lls
    return best


def _fit_candidates(x: np.ndarray, ks, fit_kw: dict) -> list[EMResult | DataError | NumericalError]:
    """:func:`fit_gmm` for each K of ``ks``, or the error that K gives, with all their starts in one EM loop.

    Each K's result is the one :func:`fit_gmm` gives for it alone: the same
    k-means starts (each K's from its own generator seeded with ``seed``)
    and the same EM runs, computed side by side (:func:`em_starts`).
    """
    em_kw = {k: fit_kw[k] for k in ("reg_covar", "tol", "max_iter")}
    runs: list = []
    for k in ks:
        try:
            runs.append(_kmeans_starts(x, k, fit_kw["seed"], fit_kw["reg_covar"], fit_kw["n_init"]))
        except (DataError, NumericalError) as exc:
            runs.append(exc)
    todo = [i for i, r in enumerate(runs) if isinstance(r, list)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        done = _run_starts(x, [runs[i] for i in todo], **em_kw)
    for i, group in zip(todo, done):
        try:
            runs[i] = _best_start(group)
        except NumericalError as exc:
            runs[i] = exc
    return runs


def select_by_bic(
    x: np.ndarray,
    kmax: int,
    *,
    kmin: int = 1,
    seed: int = 0,
    reg_covar: float | np.ndarray = DEFAULT_REG_COVAR,
    tol: float = DEFAULT_TOL,
    max_iter: int = DEFAULT_MAX_ITER,
    n_init: int = DEFAULT_N_INIT,
    widen: bool = True,
) -> Selection:
    """Fit K = kmin..kmax components and keep the lowest BIC (paper 2.3).

    A K that the data cannot support (more parameters than points, or a
    component that collapses) is skipped and reported in
    :attr:`Selection.skipped` rather than failing the whole selection.

    When the lowest BIC is at the largest K fitted, the minimum has not been
    seen: with ``widen`` the range goes on, K = kmax+1, kmax+2, ..., while
    the newest K is the best and its model has fewer parameters than there
    are points (:func:`max_supported_components`). If the lowest BIC is
    still at the end of the range, a warning gives the curve.

    Raises
    ------
    DataError
        If no K in the range can be fitted, or a datapoint is not finite.
    """
    x = finite_points(x)
    fit_kw = {"seed": seed, "reg_covar": reg_covar, "tol": tol, "max_iter": max_iter,
              "n_init": n_init}
    ks: list[int] = []
    bics: list[float] = []
    lls: list[float] = []
    skipped: dict[int, str] = {}
    best: EMResult | None = None
    best_bic = np.inf

    def attempt(k: int, fitted: EMResult | Exception) -> None:
        nonlocal best, best_bic
        if isinstance(fitted, Exception):
            skipped[k] = str(fitted)
            return
        score = bic(fitted.gmm, x)
        ks.append(k)
        bics.append(score)
        lls.append(fitted.log_likelihoods[-1])
        if score < best_bic:
            best, best_bic = fitted, score

    for k, fitted in zip(range(kmin, kmax + 1), _fit_candidates(x, range(kmin, kmax + 1), fit_kw)):
        attempt(k, fitted)
    if best is None:
        first = next(iter(skipped.values()), "empty range")
        raise DataError(f"no number of components in {kmin}..{kmax} could be fitted: {first}")
    limit = max_supported_components(x.shape[0], x.shape[1])
    k = kmax + 1
    while widen and best.gmm.n_components == max(ks) and ks[-1] == max(ks) and k <= limit:
        attempt(k, _fit_candidates(x, [k], fit_kw)[0])
        k += 1
    sel = Selection(result=best, ks=ks, bics=bics, log_likelihoods=lls, skipped=skipped, kmax=kmax)
    if sel.at_edge:
        if not widen:
            why = f"range {kmin}..{kmax}"
        elif max(ks) >= limit:
            why = f"{x.shape[0]} points support no more components in {x.shape[1]} dimensions"
        else:
            why = f"K = {max(ks) + 1} could not be fitted"
        warnings.warn(
            f"BIC is lowest at the largest K tried (K = {sel.chosen}; {why}): the curve is still "
            f"falling, so K is a lower bound rather than a minimum; fix it with --components. "
            f"BIC: {format_bic_curve(ks, bics)}",
            stacklevel=2,
        )
    return sel
