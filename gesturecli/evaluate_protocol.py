"""The paper's protocol (3.3): its settings, one gesture's run and its results, several gestures.

:func:`run_protocol` runs the experiment behind Fig. 3 to 6 and Table 1 on
the demonstrations of one gesture, in their order (model 1 fitted on the
first, then every method after each new demonstration; the tables are
``nll[method][k, j]``, -L (eq. 3) of model k+1 on demonstration j+1), as
:mod:`gesturecli.evaluate` describes; :func:`run_protocols` runs it per
gesture and averages over gestures (Fig. 4 and 5). Re-exported by
:mod:`gesturecli.evaluate`. Pure computation, no file I/O.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field, replace

import numpy as np

from gesturecli.defaults import DEFAULT_SAMPLES, FitSettings, ProgressCallback, check_settings
from gesturecli.demonstration import Demonstration
from gesturecli.errors import DataError, GestureError, SettingError
from gesturecli.gmm import GMM, LONG_ROWS, log_density
from gesturecli.gmr import COVARIANCE_KINDS
from gesturecli.incremental import update_model
from gesturecli.model import (
    GestureModel,
    fit_model,
    fit_model_in_latent,
    prepare_demonstration,
    to_latent_data,
    unrecorded_joints,
)
from gesturecli.recognition import calibrated, is_recognised, recognition_threshold

#: Training methods compared by the protocol, in the paper's order (B, IA, IB).
METHODS = ("batch", "direct", "generative")
#: The paper's names of the methods (Fig. 5 and 6).
PAPER_LABELS = {"batch": "B", "direct": "IA", "generative": "IB"}


def parse_methods(text: str | Sequence[str]) -> tuple[str, ...]:
    """Methods from ``"batch,direct"`` (or a list), checked, duplicates removed, in the given order."""
    items = text.split(",") if isinstance(text, str) else list(text)
    out: list[str] = []
    for raw in items:
        m = raw.strip().lower()
        if not m:
            continue
        if m not in METHODS:
            raise SettingError("methods", repr(m), f"unknown method, expected some of {', '.join(METHODS)}")
        if m not in out:
            out.append(m)
    if not out:
        raise SettingError("methods", repr(",".join(items)), f"give at least one of {', '.join(METHODS)}")
    return tuple(out)


# ----------------------------------------------------------------------------- protocol


@dataclass(frozen=True)
class ProtocolSettings(FitSettings):
    """Settings of the protocol's fits and updates (defaults: the paper's, see ``fit``/``update``).

    The fit settings of model 1 (:class:`gesturecli.defaults.FitSettings`: ``n_latent``/
    ``n_components`` fix the latent dimension and K of model 1 instead of the variance threshold
    and BIC; ``reg_covar`` None (the default) gives model 1 the scale-aware regulariser
    ``reg_fraction`` x variance of demonstration 1's datapoints, a number is an absolute
    regulariser; either way the batch models and the updates all use model 1's), and the
    updates': ``n_samples`` is the generative method's n and ``sample_covariance`` the GMR
    covariance its samples are drawn from.
    """

    n_samples: int = DEFAULT_SAMPLES
    sample_covariance: str = "paper"

    def __post_init__(self) -> None:
        super().__post_init__()
        check_settings(self, ("n_samples",))
        if self.sample_covariance not in COVARIANCE_KINDS:
            raise SettingError("sample_covariance", self.sample_covariance,
                               f"must be one of {', '.join(COVARIANCE_KINDS)}")

    def to_dict(self) -> dict:
        """Plain data for JSON, in a fixed order."""
        return {name: getattr(self, name) for name in _SETTINGS_ORDER}


#: The order of :meth:`ProtocolSettings.to_dict` (that of the JSON written before FitSettings).
_SETTINGS_ORDER = ("steps", "variance", "n_latent", "n_components", "kmax", "n_samples",
                   "sample_covariance", "seed", "reg_covar", "tol", "max_iter", "reg_fraction", "n_init",
                   "alignment", "residual")


def update_seed(seed: int, k: int) -> int:
    """Seed of the generative sampling of update k, derived from the protocol's seed.

    Independent streams per update (numpy ``SeedSequence`` of ``(seed, k)``),
    so the result depends on ``--seed`` only.
    """
    return int(np.random.SeedSequence([seed, k]).generate_state(1)[0])


@dataclass(frozen=True)
class FirstModelChoice:
    """What model 1 chose on the first demonstration (Table 1)."""

    latent_dims: int
    retained_variance: float
    n_components: int

    @classmethod
    def of(cls, model: GestureModel) -> FirstModelChoice:
        """The choice a fitted model 1 made."""
        return cls(model.n_latent, float(model.latent.retained_variance), model.n_components)


@dataclass
class ProtocolResult:
    """The protocol's outcome for one gesture.

    Attributes
    ----------
    gesture : str
    sources : tuple of str, length n
        The demonstrations in protocol order.
    methods : tuple of str
    settings : ProtocolSettings
    choice : FirstModelChoice
        Latent dimension, retained variance and K of model 1 (Table 1).
    models : dict of str to tuple of GestureModel
        Models 1..n of each method (model 1 is the same for all); empty for
        a result read back from JSON (:func:`result_from_dict`).
    data : tuple of ndarray, each shape (T, D)
        Each demonstration as datapoints (time step, latent posture) in
        model 1's latent space; empty for a result read back from JSON.
    nll : dict of str to ndarray, shape (n, n)
        ``nll[m][k, j]`` = -L (eq. 3) of model k+1 of method m on
        demonstration j+1.
    recognised : dict of str to tuple of (bool or None)
        Entry k: whether model k (before the update) recognised
        demonstration k+1; entry 0 is None (model 1 is fitted on it).
    seconds : dict of str to ndarray, shape (n,)
        Wall time to obtain each model; entry 0 is model 1's fit.
    filled_joints : tuple of tuple of str
        Per demonstration, the joints it did not record (filled from model 1).
    """

    gesture: str
    sources: tuple[str, ...]
    methods: tuple[str, ...]
    settings: ProtocolSettings
    choice: FirstModelChoice
    models: dict[str, tuple[GestureModel, ...]]
    data: tuple[np.ndarray, ...]
    nll: dict[str, np.ndarray]
    recognised: dict[str, tuple[bool | None, ...]]
    seconds: dict[str, np.ndarray]
    filled_joints: tuple[tuple[str, ...], ...] = field(default_factory=tuple)

    @property
    def n_demonstrations(self) -> int:
        """n."""
        return len(self.sources)

    @property
    def first_model(self) -> GestureModel:
        """Model 1, shared by every method (not kept in JSON: DataError for a result read back)."""
        if not self.models:
            raise DataError(f"gesture '{self.gesture}': the models were not kept (a result read "
                            "from JSON); run 'evaluate protocol' for the figures that draw them")
        return self.models[self.methods[0]][0]

    @property
    def latent_dims(self) -> int:
        """Latent dimension D - 1 chosen on the first demonstration (Table 1)."""
        return self.choice.latent_dims

    @property
    def n_components(self) -> int:
        """K chosen on the first demonstration (Table 1)."""
        return self.choice.n_components

    @property
    def retained_variance(self) -> float:
        """Share of the posture variance model 1's latent space keeps (Table 1)."""
        return self.choice.retained_variance

    def final(self, method: str) -> np.ndarray:
        """-L of the final model n on each demonstration (Fig. 5), shape (n,)."""
        return self.nll[method][-1]

    def update_seconds(self, method: str) -> float:
        """Total wall time of models 2..n of a method."""
        return float(np.sum(self.seconds[method][1:]))

    def to_dict(self) -> dict:
        """Plain data for JSON (without the models and datapoints)."""
        return {
            "gesture": self.gesture,
            "demonstrations": list(self.sources),
            "latent_dims": self.latent_dims,
            "retained_variance": self.retained_variance,
            "n_components": self.n_components,
            "filled_joints": [list(f) for f in self.filled_joints],
            "nll": {m: self.nll[m].tolist() for m in self.methods},
            "final": {m: self.final(m).tolist() for m in self.methods},
            "recognised": {m: list(self.recognised[m]) for m in self.methods},
            "seconds": {m: self.seconds[m].tolist() for m in self.methods},
        }


def protocol_steps(n_demonstrations: int, methods: Sequence[str]) -> int:
    """The models :func:`run_protocol` makes, the steps it reports: model 1, then n - 1 per method."""
    return 1 + (n_demonstrations - 1) * len(methods)


def _settings(settings: ProtocolSettings | None, seed: int | None) -> ProtocolSettings:
    s = settings or ProtocolSettings()
    return s if seed is None else replace(s, seed=int(seed))


def _in_context(exc: GestureError, where: str) -> GestureError:
    """The same kind of error with the protocol step it happened at in front."""
    new = type(exc)(f"{where}: {exc}")
    new.__cause__ = None
    return new


@dataclass(frozen=True)
class _Start:
    """Model 1 and the demonstrations as every method sees them (one gesture's protocol)."""

    label: str
    where: str
    sources: tuple[str, ...]
    model1: GestureModel
    seconds: float
    completed: tuple[Demonstration, ...]
    data: tuple[np.ndarray, ...]
    filled: tuple[tuple[str, ...], ...]
    model1_likelihoods: np.ndarray  # L of model 1 on each demonstration (:func:`log_likelihood_row`)


def _start(demos: list[Demonstration], s: ProtocolSettings, label: str,
           names: Sequence[str] | None) -> _Start:
    """Fit model 1 on demonstration 1; complete every demonstration from it, once."""
    n = len(demos)
    if n < 2:
        raise DataError(f"the protocol needs at least 2 demonstrations of gesture "
                        f"'{label or 'unnamed'}', got {n}")
    sources = tuple(names) if names is not None else tuple(
        d.source or f"demo {i + 1}" for i, d in enumerate(demos))
    where = f"gesture '{label or 'unnamed'}'"
    t0 = time.perf_counter()
    try:
        model1 = fit_model([demos[0]], s, gesture=label)
    except GestureError as exc:
        raise _in_context(exc, f"{where}, model 1 from {sources[0]}") from exc
    seconds = time.perf_counter() - t0
    model1 = calibrated(model1)  # its recognition threshold once, for the first step of every method
    completed = []
    for name, d in zip(sources, demos):
        try:
            completed.append(prepare_demonstration(model1, d))  # completed, and aligned if model 1 aligns
        except DataError as exc:
            raise _in_context(exc, f"{where}, {name}") from exc
    data = tuple(to_latent_data(model1.latent, d, model1.steps) for d in completed)
    filled = tuple(unrecorded_joints(model1, d) for d in demos)
    return _Start(label, where, sources, model1, seconds, tuple(completed), data, filled,
                  log_likelihood_row(model1.gmm, data))


def log_likelihood_row(gmm: GMM, data: Sequence[np.ndarray]) -> np.ndarray:
    """L (eq. 3) of one model on each demonstration: :func:`gesturecli.gmm.average_log_likelihood` of each set.

    The sets' points are scored together, in :func:`gesturecli.gmm.log_density` calls over
    consecutive sets below :data:`gesturecli.gmm.LONG_ROWS` points in all (its short-row path,
    where a point's density does not depend on the points scored with it), and each set's
    densities are averaged over its own slice: the values of one call per set, bit for bit (a
    one-point set scored alone takes BLAS's matrix-vector products: the same to rounding).

    Parameters
    ----------
    gmm : GMM
    data : sequence of ndarray, each shape (T_j, D)

    Returns
    -------
    ndarray, shape (n,)
    """
    out = np.empty(len(data))
    first = 0
    while first < len(data):
        last, rows = first + 1, len(data[first])
        while last < len(data) and rows + len(data[last]) < LONG_ROWS:
            rows += len(data[last])
            last += 1
        dens = log_density(gmm, np.concatenate(data[first:last]) if last - first > 1 else data[first])
        bounds = np.cumsum([0, *(len(x) for x in data[first:last])])
        out[first:last] = [np.mean(dens[lo:hi]) for lo, hi in zip(bounds[:-1], bounds[1:])]
        first = last
    return out


def _next_model(start: _Start, method: str, prev: GestureModel, prev_likelihoods: np.ndarray, k: int,
                s: ProtocolSettings) -> tuple[GestureModel, float, bool]:
    """Model k+1 of a method from model k and its L on each demonstration (batch: refit on
    demonstrations 1..k+1).

    Returns the model, the wall time to make it, and whether model k
    recognised demonstration k+1.
    """
    m1, completed = start.model1, start.completed
    t = time.perf_counter()
    if method == "batch":
        new = fit_model_in_latent(
            list(completed[: k + 1]), m1.latent, m1.n_components,
            FitSettings(steps=s.steps, seed=s.seed, reg_covar=m1.reg_covar, tol=s.tol,
                        max_iter=s.max_iter, n_init=s.n_init, alignment=s.alignment), gesture=start.label)
        dt = time.perf_counter() - t
        before = float(prev_likelihoods[k])  # the GMM part: the protocol's L
        threshold = recognition_threshold(prev).latent
    else:
        new, report = update_model(prev, completed[k], method, n_samples=s.n_samples,
                                   sample_covariance=s.sample_covariance,
                                   seed=update_seed(s.seed, k), force=True)
        dt = time.perf_counter() - t
        before, threshold = report.log_likelihood_before, report.threshold
    return new, dt, is_recognised(before, threshold)


def _chain(start: _Start, method: str, s: ProtocolSettings,
           step: Callable[[str], None] | None) -> tuple[list[GestureModel], list[float], list[bool | None],
                                                        np.ndarray]:
    """Models 1..n of one method, the seconds each took, the recognition flags and the table of
    L, each model's :func:`log_likelihood_row` (shape (n, n); ``step``: one more step done,
    named; :func:`_counter`)."""
    chain, times, recog, rows = [start.model1], [start.seconds], [None], [start.model1_likelihoods]
    for k in range(1, len(start.completed)):
        try:
            new, dt, ok = _next_model(start, method, chain[-1], rows[-1], k, s)
        except GestureError as exc:
            raise _in_context(exc, f"{start.where}, {method} model {k + 1}") from exc
        chain.append(new)
        times.append(dt)
        recog.append(ok)
        rows.append(log_likelihood_row(new.gmm, start.data))
        if step:
            step(f"{start.label}: {method} model {k + 1}")
    return chain, times, recog, np.array(rows)


def run_protocol(
    demos: Sequence[Demonstration],
    methods: Sequence[str] = METHODS,
    settings: ProtocolSettings | None = None,
    *,
    seed: int | None = None,
    gesture: str | None = None,
    names: Sequence[str] | None = None,
    progress: ProgressCallback | None = None,
) -> ProtocolResult:
    """Run the paper's experiment (3.3) on the demonstrations of one gesture, in order.

    Parameters
    ----------
    demos : sequence of Demonstration, length n >= 2
        The first must record every joint.
    methods : sequence of {"batch", "direct", "generative"}
    settings : ProtocolSettings, optional
    seed : int, optional
        Overrides ``settings.seed``: the seed of every k-means start and,
        through :func:`update_seed`, of every generative sampling.
    gesture : str, optional
        Label, default the first demonstration's.
    names : sequence of str, optional
        Demonstration labels, default their sources.
    progress : callable, optional
        ``progress(done, total, what)`` (:data:`gesturecli.defaults.ProgressCallback`) after
        each model is made, ``what`` naming it; ``total`` is :func:`protocol_steps`.

    Returns
    -------
    ProtocolResult

    Raises
    ------
    DataError, NumericalError
        With the gesture, method and model number where it failed.
    """
    s = _settings(settings, seed)
    methods = parse_methods(methods)
    demos = list(demos)
    label = gesture if gesture is not None else (demos[0].gesture if demos else "")
    start = _start(demos, s, label, names)
    step = _counter(progress, protocol_steps(len(demos), methods)) if progress else None
    if step:
        step(f"{label}: model 1")
    models, nll, recognised, seconds = {}, {}, {}, {}
    for method in methods:
        chain, times, recog, likelihoods = _chain(start, method, s, step)
        models[method] = tuple(chain)
        seconds[method] = np.asarray(times)
        recognised[method] = tuple(recog)
        nll[method] = -likelihoods
    return ProtocolResult(
        gesture=label, sources=start.sources, methods=methods, settings=s,
        choice=FirstModelChoice.of(start.model1), models=models, data=start.data, nll=nll,
        recognised=recognised, seconds=seconds, filled_joints=start.filled,
    )


# ----------------------------------------------------------------------------- several gestures


@dataclass
class ProtocolSummary:
    """The protocol over several gestures, with the averages of Fig. 4 and 5.

    Attributes
    ----------
    results : dict of str to ProtocolResult
        Per gesture, in the order given.
    methods : tuple of str
    settings : ProtocolSettings

    Notes
    -----
    Variances over gestures are population variances (``ddof = 0``), so one
    gesture gives 0; the paper's Fig. 4 draws variances, not standard
    deviations.
    """

    results: dict[str, ProtocolResult]
    methods: tuple[str, ...]
    settings: ProtocolSettings

    @property
    def gestures(self) -> list[str]:
        """Gesture names in order."""
        return list(self.results)

    @property
    def n_demonstrations(self) -> int:
        """n, the same for every gesture."""
        return next(iter(self.results.values())).n_demonstrations

    def _stack(self, method: str) -> np.ndarray:
        return np.stack([r.nll[method] for r in self.results.values()])  # (G, n, n)

    def mean(self, method: str) -> np.ndarray:
        """Mean over gestures of ``nll[k, j]`` (Fig. 4 bars), shape (n, n)."""
        return self._stack(method).mean(axis=0)

    def variance(self, method: str) -> np.ndarray:
        """Variance over gestures of ``nll[k, j]`` (Fig. 4 lines), shape (n, n)."""
        return self._stack(method).var(axis=0)

    def final_mean(self, method: str) -> np.ndarray:
        """Mean over gestures of the final models' -L (Fig. 5 last inset), shape (n,)."""
        return self.mean(method)[-1]

    def final_variance(self, method: str) -> np.ndarray:
        """Variance over gestures of the final models' -L, shape (n,)."""
        return self.variance(method)[-1]

    def timings(self) -> dict[str, dict[str, float]]:
        """Per method: seconds of the model-1 fits, of all updates, and per update (sums over gestures)."""
        out = {}
        n_updates = (self.n_demonstrations - 1) * len(self.results)
        for m in self.methods:
            first = float(sum(r.seconds[m][0] for r in self.results.values()))
            updates = float(sum(r.update_seconds(m) for r in self.results.values()))
            out[m] = {"model1_seconds": first, "update_seconds": updates,
                      "seconds_per_update": updates / n_updates, "n_updates": n_updates}
        return out

    # -------------------------------------------------------------------- outputs

    def to_dict(self) -> dict:
        """Plain data for JSON: settings, every gesture's tables, averages, timings."""
        return {
            "methods": list(self.methods),
            "settings": self.settings.to_dict(),
            "convention": "nll[k][j] = -L (eq. 3, nats per datapoint) of model k+1 on "
                          "demonstration j+1; variances over gestures with ddof = 0",
            "gestures": {g: r.to_dict() for g, r in self.results.items()},
            "mean": {m: self.mean(m).tolist() for m in self.methods},
            "variance": {m: self.variance(m).tolist() for m in self.methods},
            "final_mean": {m: self.final_mean(m).tolist() for m in self.methods},
            "final_variance": {m: self.final_variance(m).tolist() for m in self.methods},
            "timings": self.timings(),
        }

def _checked_groups(groups) -> list[tuple[str, Sequence[Demonstration]]]:
    """(gesture, demonstrations) pairs, refused unless distinct with the same count each."""
    items = list(groups.items()) if isinstance(groups, dict) else list(groups)
    if not items:
        raise DataError("no gesture given")
    counts = {g: len(d) for g, d in items}
    if len(set(counts.values())) > 1:
        listed = ", ".join(f"{g}: {c}" for g, c in counts.items())
        raise DataError(f"the gestures have different numbers of demonstrations ({listed}); "
                        "the averages over gestures need the same number for each")
    if len(counts) != len(items):
        raise DataError("a gesture is given twice")
    return items


def _counter(progress: ProgressCallback, total: int, done: int = 0) -> Callable[[str], None]:
    """A function of a step's description that reports ``progress(done, total, what)``, one step more each call."""
    count = [done]

    def step(what: str) -> None:
        count[0] += 1
        progress(count[0], total, what)
    return step


def _gesture_job(job: tuple) -> tuple[ProtocolResult, list[str]]:
    """One gesture's :func:`run_protocol` (in a worker process), with the steps it reported."""
    demos, methods, settings, gesture, names = job
    steps: list[str] = []
    result = run_protocol(demos, methods, settings, gesture=gesture, names=names,
                          progress=lambda _done, _total, what: steps.append(what))
    return result, steps


def run_protocols(
    groups: dict[str, Sequence[Demonstration]] | Sequence[tuple[str, Sequence[Demonstration]]],
    methods: Sequence[str] = METHODS,
    settings: ProtocolSettings | None = None,
    *,
    seed: int | None = None,
    names: dict[str, Sequence[str]] | None = None,
    progress: ProgressCallback | None = None,
    jobs: int = 1,
    executor: Executor | None = None,
) -> ProtocolSummary:
    """Run :func:`run_protocol` per gesture; the summary averages over gestures.

    Parameters
    ----------
    groups : dict of gesture name to demonstrations (or list of pairs)
        The same number n >= 2 of demonstrations per gesture.
    methods, settings, seed, progress
        As in :func:`run_protocol`.
    names : dict of gesture name to demonstration labels, optional
    jobs : int
        Gestures run at the same time, each in a worker process
        (:func:`gesturecli.parallel.ordered_map`); 1 runs them here, one
        after the other. The results are the same; progress and warnings
        come in gesture order either way (with ``jobs > 1``, a gesture's
        progress when it and those before it are done).
    executor : concurrent.futures.Executor, optional
        Run the gestures there instead of ``jobs`` local processes (a Dask
        cluster's executor, :func:`gesturecli.cluster.dask_executor`): the
        same jobs and the same results, progress and warnings in gesture order.

    Returns
    -------
    ProtocolSummary
    """
    items = _checked_groups(groups)
    s = _settings(settings, seed)
    methods = parse_methods(methods)
    labels = names or {}
    step = _counter(progress, sum(protocol_steps(len(d), methods) for _, d in items)) if progress else None
    if executor is None and (jobs <= 1 or len(items) == 1):
        results = {g: run_protocol(d, methods, s, gesture=g, names=labels.get(g),
                                   progress=(lambda _done, _total, what: step(what)) if step else None)
                   for g, d in items}
        return ProtocolSummary(results=results, methods=methods, settings=s)
    from gesturecli.parallel import ordered_map

    results = {}

    def collect(i: int, out: tuple[ProtocolResult, list[str]]) -> None:
        results[items[i][0]] = out[0]
        for what in out[1] if step else ():
            step(what)

    ordered_map(_gesture_job, [(list(d), methods, s, g, labels.get(g)) for g, d in items], jobs, collect,
                executor=executor)
    return ProtocolSummary(results=results, methods=methods, settings=s)
