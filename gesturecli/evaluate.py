"""The paper's evaluation: log-likelihood tables of batch and incremental training (paper 3.3).

:func:`evaluate_demonstrations` scores demonstrations under one model
(eq. 3). :func:`run_protocol` runs the experiment behind Fig. 3 to 6 and
Table 1 on the demonstrations of one gesture, in their order:

* model 1 is :func:`gesturecli.model.fit_model` on the first demonstration
  (latent dimension by the variance threshold, K by BIC: Table 1);
* after demonstration k (k = 2..n) model k is obtained by every method:
  ``batch`` retrains on demonstrations 1..k in model 1's latent space with
  model 1's K (:func:`gesturecli.model.fit_model_in_latent`), ``direct`` and
  ``generative`` update model k-1 with demonstration k only
  (:func:`gesturecli.incremental.update_model`, forced, so the protocol never
  stops on the recognition check; whether the demonstration was recognised
  is recorded);
* ``nll[method][k, j]`` is -L (eq. 3) of model k+1 on demonstration j+1,
  observed (j <= k) or not yet (j > k): the data of Fig. 4; its last row is
  Fig. 5.

Every model lives in model 1's latent space, so every -L is computed on the
same datapoints and the methods compare. A partial (kinesthetic)
demonstration is completed once, before any training, from model 1's
reproduction, so that every method and every model sees the same data.

:func:`run_protocols` runs it per gesture and averages over gestures (the
means and variances of Fig. 4 and 5). Pure computation, no file I/O.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field, replace

import numpy as np

from gesturecli.defaults import DEFAULT_SAMPLES, LEGACY_ALIGNMENT, FitSettings, ProgressCallback, check_settings
from gesturecli.demonstration import Demonstration
from gesturecli.errors import DataError, GestureError, InputError, SettingError
from gesturecli.gmm import average_log_likelihood
from gesturecli.gmr import COVARIANCE_KINDS
from gesturecli.incremental import update_model
from gesturecli.model import (
    GestureModel,
    demonstration_data,
    fit_model,
    fit_model_in_latent,
    prepare_demonstration,
    to_latent_data,
    unrecorded_joints,
)
from gesturecli.recognition import Thresholds, is_recognised, recognition_threshold, score, thresholds_dict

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


# ----------------------------------------------------------------------------- one model


@dataclass(frozen=True)
class DemoScore:
    """One demonstration's average log-likelihood under a model."""

    name: str
    log_likelihood: float
    recognised: bool
    filled_joints: tuple[str, ...] = ()


@dataclass(frozen=True)
class ModelEvaluation:
    """Scores of demonstrations under one model (``gesturecli evaluate MODEL DEMO...``).

    Attributes
    ----------
    gesture : str
    threshold : Thresholds or float
        Recognition thresholds the ``recognised`` flags use (a float: ``--min-loglik``).
    scores : tuple of DemoScore
    data : tuple of ndarray, each shape (T, D)
        Each demonstration as the model's datapoints (time step, latent
        posture), for plots.
    """

    gesture: str
    threshold: Thresholds | float
    scores: tuple[DemoScore, ...]
    data: tuple[np.ndarray, ...] = field(default=(), compare=False, repr=False)

    @property
    def mean_log_likelihood(self) -> float:
        """Mean over the demonstrations of their L."""
        return float(np.mean([s.log_likelihood for s in self.scores]))

    def to_dict(self) -> dict:
        """Plain data for JSON."""
        return {
            "gesture": self.gesture,
            **thresholds_dict(self.threshold),
            "demonstrations": [
                {"demonstration": s.name, "log_likelihood": s.log_likelihood,
                 "recognised": s.recognised, "filled_joints": list(s.filled_joints)}
                for s in self.scores
            ],
            "mean_log_likelihood": self.mean_log_likelihood,
        }


def evaluate_demonstrations(
    model: GestureModel,
    demos: Sequence[Demonstration],
    names: Sequence[str] | None = None,
    min_log_likelihood: float | None = None,
) -> ModelEvaluation:
    """Average log-likelihood (eq. 3) of each demonstration under a model.

    Parameters
    ----------
    model : GestureModel
    demos : sequence of Demonstration
        With the model's joints; partial ones are completed from the model
        (see :func:`gesturecli.model.complete_demonstration`).
    names : sequence of str, optional
        Row labels, default each demonstration's source.
    min_log_likelihood : float, optional
        Recognition threshold, default the model's own.

    Returns
    -------
    ModelEvaluation
    """
    if not demos:
        raise DataError("no demonstration given")
    labels = list(names) if names is not None else [d.source or f"demo {i + 1}" for i, d in enumerate(demos)]
    thr = recognition_threshold(model) if min_log_likelihood is None else float(min_log_likelihood)
    scores, data = [], []
    for label, demo in zip(labels, demos):
        try:
            x = demonstration_data(model, demo)
            sc = score(label, model, demo, thr)
        except DataError as exc:
            raise DataError(f"{label}: {exc}") from exc
        filled = unrecorded_joints(model, demo)
        scores.append(DemoScore(label, sc.log_likelihood, sc.recognised, filled))
        data.append(x)
    return ModelEvaluation(gesture=model.gesture, threshold=thr, scores=tuple(scores), data=tuple(data))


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
    completed = []
    for name, d in zip(sources, demos):
        try:
            completed.append(prepare_demonstration(model1, d))  # completed, and aligned if model 1 aligns
        except DataError as exc:
            raise _in_context(exc, f"{where}, {name}") from exc
    data = tuple(to_latent_data(model1.latent, d, model1.steps) for d in completed)
    filled = tuple(unrecorded_joints(model1, d) for d in demos)
    return _Start(label, where, sources, model1, seconds, tuple(completed), data, filled)


def _next_model(start: _Start, method: str, prev: GestureModel, k: int,
                s: ProtocolSettings) -> tuple[GestureModel, float, bool]:
    """Model k+1 of a method from model k (batch: refit on demonstrations 1..k+1).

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
        before = average_log_likelihood(prev.gmm, start.data[k])  # the GMM part: the protocol's L
        threshold = recognition_threshold(prev).latent
    else:
        new, report = update_model(prev, completed[k], method, n_samples=s.n_samples,
                                   sample_covariance=s.sample_covariance,
                                   seed=update_seed(s.seed, k), force=True)
        dt = time.perf_counter() - t
        before, threshold = report.log_likelihood_before, report.threshold
    return new, dt, is_recognised(before, threshold)


def _chain(start: _Start, method: str, s: ProtocolSettings,
           step: Callable[[str], None] | None) -> tuple[list[GestureModel], list[float], list[bool | None]]:
    """Models 1..n of one method, the seconds each took and the recognition flags (``step``: one
    more step done, named; :func:`_counter`)."""
    chain, times, recog = [start.model1], [start.seconds], [None]
    for k in range(1, len(start.completed)):
        try:
            new, dt, ok = _next_model(start, method, chain[-1], k, s)
        except GestureError as exc:
            raise _in_context(exc, f"{start.where}, {method} model {k + 1}") from exc
        chain.append(new)
        times.append(dt)
        recog.append(ok)
        if step:
            step(f"{start.label}: {method} model {k + 1}")
    return chain, times, recog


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
        chain, times, recog = _chain(start, method, s, step)
        models[method] = tuple(chain)
        seconds[method] = np.asarray(times)
        recognised[method] = tuple(recog)
        nll[method] = np.array([[-average_log_likelihood(m.gmm, x) for x in start.data] for m in chain])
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


# ----------------------------------------------------------------------------- saved results


def _settings_from_dict(data: dict) -> ProtocolSettings:
    """ProtocolSettings from :meth:`ProtocolSettings.to_dict`'s output; DataError on other keys."""
    expected = set(ProtocolSettings.__dataclass_fields__)
    if isinstance(data, dict):  # results written before issue 26: a plain PCA, no time alignment
        data = {"alignment": LEGACY_ALIGNMENT, "residual": False, **data}
    if not isinstance(data, dict) or set(data) != expected:
        got = set(data) if isinstance(data, dict) else set()
        raise DataError(f"settings: expected the keys {', '.join(sorted(expected))}"
                        + (f"; missing {', '.join(sorted(expected - got))}" if expected - got else "")
                        + (f"; unknown {', '.join(sorted(got - expected))}" if got - expected else ""))
    return ProtocolSettings(**data)


def result_from_dict(data: dict, methods: tuple[str, ...], settings: ProtocolSettings) -> ProtocolResult:
    """A gesture's result from :meth:`ProtocolResult.to_dict`'s output (without models or datapoints).

    Raises
    ------
    KeyError, TypeError, ValueError
        When ``data`` is not such an output.
    """
    return ProtocolResult(
        gesture=str(data["gesture"]),
        sources=tuple(str(x) for x in data["demonstrations"]),
        methods=methods,
        settings=settings,
        choice=FirstModelChoice(int(data["latent_dims"]), float(data["retained_variance"]),
                                int(data["n_components"])),
        models={},
        data=(),
        nll={m: np.asarray(data["nll"][m], dtype=float).reshape(len(data["demonstrations"]), -1)
             for m in methods},
        recognised={m: tuple(None if v is None else bool(v) for v in data["recognised"][m])
                    for m in methods},
        seconds={m: np.asarray(data["seconds"][m], dtype=float) for m in methods},
        filled_joints=tuple(tuple(str(j) for j in f) for f in data["filled_joints"]),
    )


def summary_from_dict(data: dict) -> ProtocolSummary:
    """A summary from :meth:`ProtocolSummary.to_dict`'s output (the ``--format json`` results).

    The models and datapoints are not in it: the tables, the JSON and the
    figures over gestures (Fig. 4, 5) can be made again, not Fig. 3 or 6.

    Raises
    ------
    DataError
        When ``data`` is not such an output (the message says what is wrong).
    """
    try:
        methods = parse_methods(list(data["methods"]))
        settings = _settings_from_dict(data["settings"])
        results = {g: result_from_dict(r, methods, settings) for g, r in data["gestures"].items()}
    except DataError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError, SettingError) as exc:
        raise DataError(f"not the JSON results of 'evaluate protocol' ({type(exc).__name__}: {exc})") from exc
    if not results:
        raise DataError("the results hold no gesture")
    return ProtocolSummary(results=results, methods=methods, settings=settings)


def summary_from_results(label: str, data: dict) -> ProtocolSummary:
    """:func:`summary_from_dict` of results read from ``label`` (a file,
    ``storage.read_protocol_results``): what is wrong with them is an
    :class:`InputError` naming it."""
    try:
        return summary_from_dict(data)
    except DataError as exc:
        raise InputError(f"{label}: {exc}") from exc


def _setting_differences(a: ProtocolSettings, b: ProtocolSettings) -> str:
    """``name a vs b`` for each setting that differs."""
    da, db = a.to_dict(), b.to_dict()
    return ", ".join(f"{k} {da[k]!r} vs {db[k]!r}" for k in da if da[k] != db[k])


def merge_summaries(parts: Sequence[tuple[str, ProtocolSummary]]) -> ProtocolSummary:
    """One summary of the gestures of several protocol runs, in the order given.

    Equal to the summary of one run over all those gestures (timings apart:
    each run measured its own).

    Parameters
    ----------
    parts : sequence of (label, ProtocolSummary)
        The label (a file name) names a part in error messages.

    Raises
    ------
    DataError
        When the runs differ in settings, methods or number of
        demonstrations, or a gesture is in two of them.
    """
    if not parts:
        raise DataError("no results given")
    first_label, first = parts[0]
    results: dict[str, ProtocolResult] = {}
    where: dict[str, str] = {}
    for label, part in parts:
        if part.settings != first.settings:
            raise DataError(f"{label} was run with other settings than {first_label}: "
                            f"{_setting_differences(part.settings, first.settings)}")
        if part.methods != first.methods:
            raise DataError(f"{label} compares the methods {', '.join(part.methods)}, {first_label} "
                            f"{', '.join(first.methods)}; run every gesture with the same --methods")
        if part.n_demonstrations != first.n_demonstrations:
            raise DataError(f"{label} has {part.n_demonstrations} demonstrations per gesture, "
                            f"{first_label} {first.n_demonstrations}; the averages over gestures need "
                            "the same number for each")
        for g, r in part.results.items():
            if g in results:
                raise DataError(f"gesture {g!r} is in {where[g]} and in {label}; give each gesture once")
            results[g], where[g] = r, label
    return ProtocolSummary(results=results, methods=first.methods, settings=first.settings)


def group_by_gesture(
    items: Sequence[tuple[str, Demonstration]], default: str = "unnamed"
) -> dict[str, list[tuple[str, Demonstration]]]:
    """Group (label, demonstration) pairs by the demonstrations' gesture label.

    Groups come in order of first appearance and keep the given order within;
    a demonstration without a label goes to ``default``.
    """
    out: dict[str, list[tuple[str, Demonstration]]] = {}
    for label, demo in items:
        out.setdefault(demo.gesture or default, []).append((label, demo))
    return out


# ----------------------------------------------------------------------------- recognition


@dataclass(frozen=True)
class RecognitionCheck:
    """One recognition decision: a demonstration's L under a model and the threshold on L it is held to
    (:func:`gesturecli.recognition.threshold_for`)."""

    model_gesture: str
    model_demonstrations: int
    gesture: str
    demonstration: str
    log_likelihood: float
    threshold: float

    @property
    def recognised(self) -> bool:
        """Whether the model recognises the demonstration (:func:`gesturecli.recognition.is_recognised`)."""
        return is_recognised(self.log_likelihood, self.threshold)


@dataclass(frozen=True)
class RecognitionStudy:
    """How well the recognition threshold discriminates, on the update chains of several gestures.

    Attributes
    ----------
    genuine : dict of str to tuple of RecognitionCheck
        Per method: model k of each gesture's chain on its demonstration k+1
        (the update the check guards).
    others : dict of str to tuple of RecognitionCheck
        Per method: each final model on every demonstration of the other
        gestures (held-back ones included).
    heldback : dict of str to tuple of (str, str, bool)
        Per method: (gesture, gesture of the best final model by L, whether
        its own final model recognises it) for each held-back demonstration.
    """

    genuine: dict[str, tuple[RecognitionCheck, ...]]
    others: dict[str, tuple[RecognitionCheck, ...]]
    heldback: dict[str, tuple[tuple[str, str, bool], ...]]

    def acceptance(self, method: str) -> float:
        """Share of genuine next demonstrations the chain's models recognise."""
        return float(np.mean([c.recognised for c in self.genuine[method]]))

    def refusal(self, method: str) -> float:
        """Share of the other gestures' demonstrations the final models refuse."""
        return float(np.mean([not c.recognised for c in self.others[method]]))

    def top1(self, method: str) -> float:
        """Share of held-back demonstrations whose best final model is their gesture's (NaN if none)."""
        rows = self.heldback[method]
        return float(np.mean([g == best for g, best, _ in rows])) if rows else float("nan")

    def heldback_accepted(self, method: str) -> float:
        """Share of held-back demonstrations their own final model recognises (NaN if none)."""
        rows = self.heldback[method]
        return float(np.mean([ok for _, _, ok in rows])) if rows else float("nan")


def recognition_study(
    groups: dict[str, Sequence[Demonstration]],
    heldback: dict[str, Demonstration] | None = None,
    methods: Sequence[str] = ("direct", "generative"),
    *,
    seed: int = 1,
    threshold: Callable[[GestureModel], Thresholds | float] | None = None,
    fit_options: dict | None = None,
) -> RecognitionStudy:
    """Run ``make demo``'s update chains and measure the recognition check on them.

    For each gesture: model 1 is :func:`gesturecli.model.fit_model` on its
    first demonstration (``seed``), then demonstration i = 2..n updates it
    with update seed i (forced, so that every chain is complete; whether the
    model recognised it is recorded). The final models are then checked on
    every demonstration of the other gestures and, when given, the held-back
    demonstrations are ranked among all final models (top-1).

    Parameters
    ----------
    groups : dict of gesture name to demonstrations, in order
    heldback : dict of gesture name to one demonstration, optional
    methods : sequence of {"direct", "generative"}
    seed : int
    threshold : callable, optional
        The thresholds of a model (:func:`gesturecli.recognition.threshold_for`); default
        :func:`gesturecli.recognition.recognition_threshold`.
    fit_options : dict, optional
        More keyword arguments of ``fit_model``.

    Returns
    -------
    RecognitionStudy
    """
    thr_of = threshold or recognition_threshold
    held = dict(heldback or {})
    genuine: dict[str, list[RecognitionCheck]] = {}
    others: dict[str, list[RecognitionCheck]] = {}
    ranks: dict[str, list[tuple[str, str, bool]]] = {}
    for method in methods:
        genuine[method], finals = [], {}
        for g, demos in groups.items():
            model = fit_model([demos[0]], seed=seed, gesture=g, **(fit_options or {}))
            for i, demo in enumerate(demos[1:], start=2):
                sc = score(g, model, demo, thr_of(model))
                genuine[method].append(RecognitionCheck(g, model.n_demonstrations, g, demo.source or f"demo {i}",
                                                        sc.log_likelihood, sc.threshold))
                model, _ = update_model(model, demo, method, seed=i, force=True)
            finals[g] = (model, thr_of(model))
        others[method] = [
            RecognitionCheck(g, model.n_demonstrations, g2, d.source or g2, sc.log_likelihood, sc.threshold)
            for g, (model, thr) in finals.items()
            for g2, demos in groups.items() if g2 != g
            for d in [*demos, *([held[g2]] if g2 in held else [])]
            for sc in [score(g, model, d, thr)]
        ]
        ranks[method] = []
        for g, d in held.items():
            scores = {g2: score(g2, m, d, t) for g2, (m, t) in finals.items()}
            best = max(scores, key=lambda k: scores[k].log_likelihood)
            ranks[method].append((g, best, g in finals and scores[g].recognised))
    return RecognitionStudy(
        genuine={m: tuple(v) for m, v in genuine.items()},
        others={m: tuple(v) for m, v in others.items()},
        heldback={m: tuple(v) for m, v in ranks.items()},
    )
