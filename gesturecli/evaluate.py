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

The protocol, its settings and results are in :mod:`gesturecli.evaluate_protocol`; saved
results read back and merged in :mod:`gesturecli.evaluate_merge`. Both are re-exported here,
the one name to import; this module scores demonstrations under one model and holds the
recognition study.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from gesturecli.demonstration import Demonstration
from gesturecli.errors import DataError
from gesturecli.evaluate_merge import (  # noqa: F401 - re-exported: gesturecli.evaluate is the evaluation's public name
    group_by_gesture,
    merge_summaries,
    result_from_dict,
    summary_from_dict,
    summary_from_results,
)
from gesturecli.evaluate_protocol import (  # noqa: F401 - re-exported
    METHODS,
    PAPER_LABELS,
    FirstModelChoice,
    ProtocolResult,
    ProtocolSettings,
    ProtocolSummary,
    parse_methods,
    protocol_steps,
    run_protocol,
    run_protocols,
    update_seed,
)
from gesturecli.incremental import update_model
from gesturecli.model import (
    GestureModel,
    demonstration_data,
    fit_model,
    unrecorded_joints,
)
from gesturecli.recognition import Thresholds, is_recognised, recognition_threshold, score, thresholds_dict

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
