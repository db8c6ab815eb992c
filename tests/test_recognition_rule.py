"""The recognition rule with a probabilistic PCA: each part of L held to its own threshold
(recognition.Thresholds, threshold_for, part_quantile; docs/method.md#recognition)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from spotting_helpers import as_demonstration, gesture_models

from gesturecli import storage
from gesturecli.defaults import DEFAULT_RECOGNITION_QUANTILE
from gesturecli.model import demonstration_log_likelihood, demonstration_log_likelihood_parts, fit_model
from gesturecli.recognition import (
    RepetitionSpread,
    Thresholds,
    calibrated,
    classify,
    part_quantile,
    predicted_repetition_log_likelihoods,
    predicted_repetition_parts,
    recognition_threshold,
    threshold_for,
)


@pytest.fixture(scope="module")
def models():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return gesture_models()


@pytest.mark.parametrize("parts", [(-3.0, 4.0), (-12.0, 4.0), (-3.0, -30.0), (-12.0, -30.0), (-10.0, -20.0)])
def test_threshold_on_l_is_reached_exactly_when_both_parts_pass(parts):
    t = Thresholds(-10.0, -20.0)
    g, r = parts
    thr = threshold_for(t, parts)
    assert (g + r >= thr) == (g >= -10.0 and r >= -20.0)
    assert g + r - thr == pytest.approx(min(g + 10.0, r + 20.0), abs=1e-12)  # the nearer part's margin


def test_threshold_for_arrays_a_plain_pca_and_a_number():
    g, r = np.array([-3.0, -12.0, -3.0]), np.array([4.0, 4.0, -30.0])
    np.testing.assert_array_equal(threshold_for(Thresholds(-10.0, -20.0), (g, r)), [-6.0, -6.0, -23.0])
    assert threshold_for(Thresholds(-10.0), (-3.0, 0.0)) == -10.0  # no residual term: t_g alone
    np.testing.assert_array_equal(threshold_for(-7.5, (g, r)), [-7.5] * 3)  # --min-loglik: on L itself
    assert float(Thresholds(-10.0, -20.0)) == -30.0 and float(Thresholds(-10.0)) == -10.0
    assert Thresholds(-10.0, -20.0) == (-10.0, -20.0) and Thresholds(-10.0, -20.0) != Thresholds(-20.0, -10.0)


def test_part_quantile_gives_the_joint_quantile_of_two_independent_parts():
    p = part_quantile(0.05, 14)
    assert (1 - p) ** 2 == pytest.approx(0.95, abs=1e-15)
    assert p == pytest.approx(0.025320566, abs=1e-9)
    assert part_quantile(0.05, 0) == 0.05


def test_thresholds_are_the_quantiles_of_the_predicted_parts(models):
    """Recomputed from the predicted repetitions with numpy; a plain PCA's threshold is the 5 %
    quantile of L, as before the residual term (its residual part is zero)."""
    _, fresh = models[0]
    s = RepetitionSpread().for_model(fresh.n_demonstrations)
    g, r = predicted_repetition_parts(fresh, 200, s, seed=fresh.seed)
    p = part_quantile(DEFAULT_RECOGNITION_QUANTILE, fresh.latent.n_residual)
    t = recognition_threshold(fresh)
    assert t.parts() == (float(np.quantile(g, p)), float(np.quantile(r, p)))
    np.testing.assert_array_equal(predicted_repetition_log_likelihoods(fresh, 200, s, seed=fresh.seed), g + r)


def test_plain_pca_threshold_is_the_5_percent_quantile_of_l():
    from synthetic import synthetic_demonstration

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = fit_model([synthetic_demonstration(0, seed=1, n_samples=120)], seed=1, residual=False)
    s = RepetitionSpread().for_model(1)
    lls = predicted_repetition_log_likelihoods(model, 200, s, seed=model.seed)
    assert recognition_threshold(model) == Thresholds(float(np.quantile(lls, 0.05)))


def test_new_repetitions_pass_both_thresholds_about_95_percent_of_the_time(models):
    """Repetitions drawn with five other seeds than the calibration's pass both thresholds about
    95 % of the time (each part's quantile 2.53 %: 1 - 0.0253 squared). The binomial error over
    10 000 draws is 0.002; what dominates is each threshold's own error, a 2.53 % quantile of 200
    draws (a standard error of 0.011 in its part's acceptance), shared by the models of one
    residual dimension for the residual part (its draws are the same chi-square ones). Within 0.03
    (about 2.7 such errors) of 0.95; quantiles of 5 % per part would give about 0.90."""
    passed = []
    for _, model in models:
        t = recognition_threshold(model)
        s = RepetitionSpread().for_model(model.n_demonstrations)
        for k in range(1, 6):
            g, r = predicted_repetition_parts(model, 200, s, seed=model.seed + 1000 * k)
            passed.append((g >= t.latent) & (r >= t.residual))
    share = float(np.mean(passed))
    assert abs(share - 0.95) < 0.03, share


def test_a_rest_is_refused_which_one_threshold_on_l_accepted(models):
    """The defect: a 1 s rest near the latent space scored above one threshold on L (its residual
    term's credit made up for its GMM part); each part's threshold refuses it, on its GMM part."""
    rest = as_demonstration(np.zeros((100, 16)))
    for name, model in models:
        g, r = demonstration_log_likelihood_parts(model, rest)
        t = recognition_threshold(model)
        assert g < t.latent and r >= t.residual, name
        sum_rule = np.quantile(predicted_repetition_log_likelihoods(
            model, 200, RepetitionSpread().for_model(model.n_demonstrations), seed=model.seed), 0.05)
        assert g + r >= sum_rule, name  # what the former rule did
    assert not any(s.recognised for s in classify(rest, models))


def test_a_model_file_keeps_both_thresholds(tmp_path, models):
    _, model = models[2]
    path = tmp_path / "m.h5"
    m = calibrated(model)
    storage.write_model(m, path)
    back = storage.read_model(path)
    assert back.threshold == recognition_threshold(model)
    demo = as_demonstration(model.latent.back_project(np.zeros((50, model.latent.n_latent))))
    assert [s.threshold for s in classify(demo, [("a", back)])] == [s.threshold for s in classify(demo, [("a", model)])]
    assert demonstration_log_likelihood(back, demo) == demonstration_log_likelihood(model, demo)


def test_an_update_refused_names_the_part_that_failed(models):
    from gesturecli.errors import NotRecognisedError
    from gesturecli.incremental import update_model
    from gesturecli.recognition import failed_part

    assert failed_part(Thresholds(-10.0, -20.0), (-12.0, -25.0)) == (
        "its GMM part -12.00 is below -10.00, along the latent space; "
        "its residual term -25.00 is below -20.00, off the latent space")
    assert failed_part(Thresholds(-10.0, -20.0), (-9.0, -19.0)) == "" and failed_part(-5.0, (-9.0, 0.0)) == ""
    _, model = models[0]
    with pytest.raises(NotRecognisedError, match=r"its GMM part -\d+\.\d+ is below .* along the latent space; is it"):
        update_model(model, as_demonstration(np.zeros((100, 16))), "direct")
