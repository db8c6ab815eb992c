"""evaluate.recognition_study: the update chains of ``make demo`` and the recognition check on them."""

from __future__ import annotations

import numpy as np
import pytest
from synthetic import synthetic_demonstration

from gesturecli import evaluate, recognition
from gesturecli.gmm import average_log_likelihood
from gesturecli.incremental import update_model
from gesturecli.latent import residual_log_density
from gesturecli.model import demonstration_data, fit_model, prepare_demonstration
from gesturecli.recognition import recognition_threshold, threshold_for

pytestmark = pytest.mark.filterwarnings("ignore:component", "ignore:BIC")

FIT = {"n_components": 3}


def _groups():
    groups = {g: [synthetic_demonstration(n, seed=s, n_samples=120) for s in range(3)]
              for g, n in (("a", 0), ("b", 3))}
    held = {"a": synthetic_demonstration(0, seed=10, n_samples=120),
            "b": synthetic_demonstration(3, seed=11, n_samples=120)}
    return groups, held


def _plain_ll(model, demo) -> float:
    """L written out: eq. (3) of the demonstration's datapoints plus the residual term of its postures."""
    postures = prepare_demonstration(model, demo).angles
    return average_log_likelihood(model.gmm, demonstration_data(model, demo)) + float(
        np.mean(residual_log_density(model.latent, postures)))


def test_recognition_study_takes_every_l_from_demonstration_log_likelihood(monkeypatch):
    groups, held = _groups()
    calls = []
    real = recognition.demonstration_log_likelihood_parts

    def spy(model, demo, alignment=None):
        calls.append(demo.source)
        return real(model, demo, alignment)

    monkeypatch.setattr(recognition, "demonstration_log_likelihood_parts", spy)  # recognition.score's L
    study = evaluate.recognition_study(groups, held, fit_options=FIT)
    # Per method: 2 x 2 genuine checks, 2 final models x 4 other-gesture demonstrations, 2 x 2 ranks.
    assert len(calls) == 2 * (4 + 8 + 4)
    for method in ("direct", "generative"):
        assert len(study.genuine[method]) == 4 and len(study.others[method]) == 8
        finals = {}
        for g, demos in groups.items():  # the chains rebuilt by hand, L computed the former way
            model = fit_model([demos[0]], seed=1, gesture=g, **FIT)
            checks = [c for c in study.genuine[method] if c.model_gesture == g]
            assert len(checks) == 2
            for i, (demo, check) in enumerate(zip(demos[1:], checks), start=2):
                assert check.log_likelihood == _plain_ll(model, demo)
                assert check.threshold == threshold_for(recognition_threshold(model), real(model, demo))
                model, _ = update_model(model, demo, method, seed=i, force=True)
            finals[g] = model
        want = [_plain_ll(finals[g], d) for g in finals for g2, demos in groups.items() if g2 != g
                for d in [*demos, held[g2]]]
        assert [c.log_likelihood for c in study.others[method]] == want
        for g, best, _ in study.heldback[method]:
            assert best == max(finals, key=lambda m: _plain_ll(finals[m], held[g]))
