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
from dataclasses import dataclass, field, replace

import numpy as np

from gesturecli.demonstration import Demonstration
from gesturecli.errors import DataError, GestureError
from gesturecli.gmm import (
    DEFAULT_MAX_ITER,
    DEFAULT_N_INIT,
    DEFAULT_REG_FRACTION,
    DEFAULT_TOL,
    average_log_likelihood,
)
from gesturecli.incremental import DEFAULT_SAMPLES, update_model
from gesturecli.latent import DEFAULT_VARIANCE
from gesturecli.model import (
    DEFAULT_KMAX,
    DEFAULT_STEPS,
    GestureModel,
    complete_demonstration,
    demonstration_data,
    demonstration_log_likelihood,
    fit_model,
    fit_model_in_latent,
    unrecorded_joints,
)
from gesturecli.recognition import is_recognised, recognition_threshold
from gesturecli.tables import Table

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
            raise DataError(f"--methods: unknown method {m!r}, expected some of {', '.join(METHODS)}")
        if m not in out:
            out.append(m)
    if not out:
        raise DataError(f"--methods: give at least one of {', '.join(METHODS)}")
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
    threshold : float
        Recognition threshold the ``recognised`` flags use.
    scores : tuple of DemoScore
    data : tuple of ndarray, each shape (T, D)
        Each demonstration as the model's datapoints (time step, latent
        posture), for plots.
    """

    gesture: str
    threshold: float
    scores: tuple[DemoScore, ...]
    data: tuple[np.ndarray, ...] = field(default=(), compare=False, repr=False)

    @property
    def mean_log_likelihood(self) -> float:
        """Mean over the demonstrations of their L."""
        return float(np.mean([s.log_likelihood for s in self.scores]))

    def table(self) -> Table:
        """One row per demonstration and a last row with the mean."""
        rows = [[s.name, s.log_likelihood, -s.log_likelihood, s.recognised] for s in self.scores]
        rows.append(["mean", self.mean_log_likelihood, -self.mean_log_likelihood, None])
        return Table(
            title=f"L (eq. 3) under the model of '{self.gesture or 'unnamed'}'",
            columns=["demonstration", "L", "-L", "recognised"],
            rows=rows,
            note=f"L in nats per datapoint (higher is better); recognised: L >= {self.threshold:.3f}",
        )

    def to_dict(self) -> dict:
        """Plain data for JSON."""
        return {
            "gesture": self.gesture,
            "threshold": self.threshold,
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
            ll = demonstration_log_likelihood(model, demo)
        except DataError as exc:
            raise DataError(f"{label}: {exc}") from None
        filled = unrecorded_joints(model, demo)
        scores.append(DemoScore(label, ll, is_recognised(ll, thr), filled))
        data.append(x)
    return ModelEvaluation(gesture=model.gesture, threshold=thr, scores=tuple(scores), data=tuple(data))


# ----------------------------------------------------------------------------- protocol


@dataclass(frozen=True)
class ProtocolSettings:
    """Settings of the protocol's fits and updates (defaults: the paper's, see ``fit``/``update``).

    ``n_latent``/``n_components`` fix the latent dimension and K of model 1
    instead of the variance threshold and BIC; ``n_samples`` is the
    generative method's n and ``sample_covariance`` the GMR covariance its
    samples are drawn from. ``reg_covar`` None (the default) gives model 1
    the scale-aware regulariser ``reg_fraction`` x variance of demonstration
    1's datapoints; a number is an absolute regulariser. Either way the batch
    models and the updates all use model 1's.
    """

    steps: int = DEFAULT_STEPS
    variance: float = DEFAULT_VARIANCE
    n_latent: int | None = None
    n_components: int | None = None
    kmax: int = DEFAULT_KMAX
    n_samples: int = DEFAULT_SAMPLES
    sample_covariance: str = "paper"
    seed: int = 0
    reg_covar: float | None = None
    tol: float = DEFAULT_TOL
    max_iter: int = DEFAULT_MAX_ITER
    reg_fraction: float = DEFAULT_REG_FRACTION
    n_init: int = DEFAULT_N_INIT

    def to_dict(self) -> dict:
        """Plain data for JSON."""
        return dict(self.__dict__)


def update_seed(seed: int, k: int) -> int:
    """Seed of the generative sampling of update k, derived from the protocol's seed.

    Independent streams per update (numpy ``SeedSequence`` of ``(seed, k)``),
    so the result depends on ``--seed`` only.
    """
    return int(np.random.SeedSequence([seed, k]).generate_state(1)[0])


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
    models : dict of str to tuple of GestureModel
        Models 1..n of each method (model 1 is the same for all).
    data : tuple of ndarray, each shape (T, D)
        Each demonstration as datapoints (time step, latent posture) in
        model 1's latent space.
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
        """Model 1, shared by every method."""
        return self.models[self.methods[0]][0]

    @property
    def latent_dims(self) -> int:
        """Latent dimension D - 1 chosen on the first demonstration (Table 1)."""
        return self.first_model.n_latent

    @property
    def n_components(self) -> int:
        """K chosen on the first demonstration (Table 1)."""
        return self.first_model.n_components

    def final(self, method: str) -> np.ndarray:
        """-L of the final model n on each demonstration (Fig. 5), shape (n,)."""
        return self.nll[method][-1]

    def update_seconds(self, method: str) -> float:
        """Total wall time of models 2..n of a method."""
        return float(np.sum(self.seconds[method][1:]))

    def to_dict(self) -> dict:
        """Plain data for JSON (without the models and datapoints)."""
        m1 = self.first_model
        return {
            "gesture": self.gesture,
            "demonstrations": list(self.sources),
            "latent_dims": self.latent_dims,
            "retained_variance": m1.latent.retained_variance,
            "n_components": self.n_components,
            "filled_joints": [list(f) for f in self.filled_joints],
            "nll": {m: self.nll[m].tolist() for m in self.methods},
            "final": {m: self.final(m).tolist() for m in self.methods},
            "recognised": {m: list(self.recognised[m]) for m in self.methods},
            "seconds": {m: self.seconds[m].tolist() for m in self.methods},
        }


ProgressCallback = Callable[[str], None]


def _settings(settings: ProtocolSettings | None, seed: int | None) -> ProtocolSettings:
    s = settings or ProtocolSettings()
    return s if seed is None else replace(s, seed=int(seed))


def _in_context(exc: GestureError, where: str) -> GestureError:
    """The same kind of error with the protocol step it happened at in front."""
    new = type(exc)(f"{where}: {exc}")
    new.__cause__ = None
    return new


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
        Called with a short description after each model is made.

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
    n = len(demos)
    if n < 2:
        raise DataError(f"the protocol needs at least 2 demonstrations of gesture "
                        f"'{label or 'unnamed'}', got {n}")
    sources = tuple(names) if names is not None else tuple(
        d.source or f"demo {i + 1}" for i, d in enumerate(demos))
    where = f"gesture '{label or 'unnamed'}'"
    t0 = time.perf_counter()
    try:
        model1 = fit_model([demos[0]], steps=s.steps, variance=s.variance, n_latent=s.n_latent,
                           n_components=s.n_components, kmax=s.kmax, seed=s.seed,
                           reg_covar=s.reg_covar, tol=s.tol, max_iter=s.max_iter, gesture=label,
                           reg_fraction=s.reg_fraction, n_init=s.n_init)
    except GestureError as exc:
        raise _in_context(exc, f"{where}, model 1 from {sources[0]}") from None
    t_model1 = time.perf_counter() - t0
    if progress:
        progress(f"{label}: model 1")
    completed = []
    for name, d in zip(sources, demos):
        try:
            completed.append(complete_demonstration(model1, d))
        except DataError as exc:
            raise _in_context(exc, f"{where}, {name}") from None
    data = tuple(demonstration_data(model1, d) for d in completed)
    filled = tuple(unrecorded_joints(model1, d) for d in demos)

    models: dict[str, tuple[GestureModel, ...]] = {}
    nll: dict[str, np.ndarray] = {}
    recognised: dict[str, tuple[bool | None, ...]] = {}
    seconds: dict[str, np.ndarray] = {}
    for method in methods:
        chain = [model1]
        times = [t_model1]
        recog: list[bool | None] = [None]
        for k in range(1, n):
            prev = chain[-1]
            try:
                t = time.perf_counter()
                if method == "batch":
                    new = fit_model_in_latent(
                        completed[: k + 1], model1.latent, model1.n_components, steps=s.steps,
                        seed=s.seed, reg_covar=model1.reg_covar, tol=s.tol, max_iter=s.max_iter,
                        gesture=label, n_init=s.n_init)
                    dt = time.perf_counter() - t
                    before = average_log_likelihood(prev.gmm, data[k])
                    threshold = recognition_threshold(prev)
                else:
                    new, report = update_model(prev, completed[k], method, n_samples=s.n_samples,
                                               sample_covariance=s.sample_covariance,
                                               seed=update_seed(s.seed, k), force=True)
                    dt = time.perf_counter() - t
                    before, threshold = report.log_likelihood_before, report.threshold
            except GestureError as exc:
                raise _in_context(exc, f"{where}, {method} model {k + 1}") from None
            chain.append(new)
            times.append(dt)
            recog.append(is_recognised(before, threshold))
            if progress:
                progress(f"{label}: {method} model {k + 1}")
        models[method] = tuple(chain)
        seconds[method] = np.asarray(times)
        recognised[method] = tuple(recog)
        nll[method] = np.array([[-average_log_likelihood(m.gmm, x) for x in data] for m in chain])
    return ProtocolResult(
        gesture=label, sources=sources, methods=methods, settings=s, models=models, data=data,
        nll=nll, recognised=recognised, seconds=seconds, filled_joints=filled,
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

    def long_table(self) -> Table:
        """Every -L in one tidy table (the CSV output): one row per gesture, method, model and data."""
        rows = []
        for g, r in self.results.items():
            for m in self.methods:
                for k in range(r.n_demonstrations):
                    for j in range(r.n_demonstrations):
                        rows.append([g, m, k + 1, j + 1, j <= k, float(r.nll[m][k, j]),
                                     r.latent_dims, r.n_components, r.recognised[m][k],
                                     float(r.seconds[m][k])])
        return Table(
            title="-L of model k on demonstration j",
            columns=["gesture", "method", "model", "data", "observed", "neg_log_likelihood",
                     "latent_dims", "n_components", "new_demo_recognised", "model_seconds"],
            rows=rows,
        )

    def tables(self) -> list[Table]:
        """The human tables: Table 1, -L matrices (Fig. 4), final models (Fig. 5), timings."""
        n = self.n_demonstrations
        data_cols = [f"data {j + 1}" for j in range(n)]
        several = len(self.results) > 1
        out = [Table(
            title="Table 1: latent dimension and number of components, chosen on the first "
                  "demonstration",
            columns=["gesture", "demonstrations", "latent dims (D-1)", "retained variance [%]", "K"],
            rows=[[g, r.n_demonstrations, r.latent_dims,
                   100.0 * r.first_model.latent.retained_variance, r.n_components]
                  for g, r in self.results.items()],
        )]
        for g, r in self.results.items():
            for m in self.methods:
                rows = [[f"model {k + 1}", *map(float, r.nll[m][k]), r.recognised[m][k],
                         float(r.seconds[m][k])] for k in range(n)]
                out.append(Table(
                    title=f"-L of model k (rows) on demonstration j (columns): gesture '{g}', "
                          f"{m} ({PAPER_LABELS[m]})",
                    columns=["", *data_cols, "new demo recognised", "time [s]"],
                    rows=rows,
                    note="-L in nats per datapoint, lower is better; model k has seen data 1..k; "
                         "'new demo recognised': model k-1 recognised demonstration k before the "
                         "(forced) update",
                ))
        if several:
            for m in self.methods:
                mean, var = self.mean(m), self.variance(m)
                out.append(Table(
                    title=f"mean -L over {len(self.results)} gestures (Fig. 4): {m} ({PAPER_LABELS[m]})",
                    columns=["", *data_cols],
                    rows=[[f"model {k + 1}", *map(float, mean[k])] for k in range(n)],
                ))
                out.append(Table(
                    title=f"variance of -L over {len(self.results)} gestures (Fig. 4): {m} "
                          f"({PAPER_LABELS[m]})",
                    columns=["", *data_cols],
                    rows=[[f"model {k + 1}", *map(float, var[k])] for k in range(n)],
                ))
        final_rows = []
        for g, r in self.results.items():
            for m in self.methods:
                f = r.final(m)
                final_rows.append([g, PAPER_LABELS[m], *map(float, f), float(np.mean(f))])
        if several:
            for m in self.methods:
                f = self.final_mean(m)
                final_rows.append(["mean over gestures", PAPER_LABELS[m], *map(float, f),
                                   float(np.mean(f))])
            for m in self.methods:
                v = self.final_variance(m)
                final_rows.append(["variance over gestures", PAPER_LABELS[m], *map(float, v), None])
        out.append(Table(
            title=f"-L of the final models (model {n}) on each demonstration (Fig. 5)",
            columns=["gesture", "method", *data_cols, "mean"],
            rows=final_rows,
            note="B batch, IA direct update, IB generative; -L in nats per datapoint",
        ))
        timings = self.timings()
        batch_update = timings.get("batch", {}).get("update_seconds")
        out.append(Table(
            title="timings (wall clock, summed over gestures)",
            columns=["method", "model 1 fits [s]", "updates [s]", "per update [ms]",
                     "batch time / method time"],
            rows=[[m, t["model1_seconds"], t["update_seconds"], 1000.0 * t["seconds_per_update"],
                   (batch_update / t["update_seconds"]) if batch_update and t["update_seconds"] > 0
                   else None]
                  for m, t in timings.items()],
            note=f"{timings[self.methods[0]]['n_updates']} updates per method; batch retrains on "
                 "all k demonstrations at each step",
        ))
        return out


def run_protocols(
    groups: dict[str, Sequence[Demonstration]] | Sequence[tuple[str, Sequence[Demonstration]]],
    methods: Sequence[str] = METHODS,
    settings: ProtocolSettings | None = None,
    *,
    seed: int | None = None,
    names: dict[str, Sequence[str]] | None = None,
    progress: ProgressCallback | None = None,
) -> ProtocolSummary:
    """Run :func:`run_protocol` per gesture; the summary averages over gestures.

    Parameters
    ----------
    groups : dict of gesture name to demonstrations (or list of pairs)
        The same number n >= 2 of demonstrations per gesture.
    methods, settings, seed, progress
        As in :func:`run_protocol`.
    names : dict of gesture name to demonstration labels, optional

    Returns
    -------
    ProtocolSummary
    """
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
    s = _settings(settings, seed)
    methods = parse_methods(methods)
    results = {
        g: run_protocol(d, methods, s, gesture=g, names=(names or {}).get(g), progress=progress)
        for g, d in items
    }
    return ProtocolSummary(results=results, methods=methods, settings=s)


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
    """One recognition decision: a demonstration's L under a model and the model's threshold."""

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
    threshold: Callable[[GestureModel], float] | None = None,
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
        The threshold of a model; default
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
                ll = average_log_likelihood(model.gmm, demonstration_data(model, demo))
                genuine[method].append(RecognitionCheck(g, model.n_demonstrations, g,
                                                        demo.source or f"demo {i}", ll, thr_of(model)))
                model, _ = update_model(model, demo, method, seed=i, force=True)
            finals[g] = (model, thr_of(model))
        others[method] = [
            RecognitionCheck(g, model.n_demonstrations, g2, d.source or g2,
                             average_log_likelihood(model.gmm, demonstration_data(model, d)), thr)
            for g, (model, thr) in finals.items()
            for g2, demos in groups.items() if g2 != g
            for d in [*demos, *([held[g2]] if g2 in held else [])]
        ]
        ranks[method] = []
        for g, d in held.items():
            lls = {g2: average_log_likelihood(m.gmm, demonstration_data(m, d)) for g2, (m, _) in finals.items()}
            best = max(lls, key=lambda k: lls[k])
            ranks[method].append((g, best, g in finals and is_recognised(lls[g], finals[g][1])))
    return RecognitionStudy(
        genuine={m: tuple(v) for m, v in genuine.items()},
        others={m: tuple(v) for m, v in others.items()},
        heldback={m: tuple(v) for m, v in ranks.items()},
    )
