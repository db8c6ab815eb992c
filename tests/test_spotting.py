"""Spotting gestures in a long recording (gesturecli/spotting.py, ``gesturecli spot``; issue 27, part 3)."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from spotting_helpers import as_demonstration, gesture_models, iou, long_recording

from gesturecli import spotting, storage
from gesturecli.demonstration import excerpt, select_joints
from gesturecli.errors import DataError
from gesturecli.joints import ARM_JOINTS
from gesturecli.model import demonstration_log_likelihood
from gesturecli.recognition import recognition_threshold

from conftest import assert_clean_error, run_cli


@pytest.fixture(scope="module")
def models():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return gesture_models()


@pytest.fixture(scope="module")
def recording():
    return long_recording()


def test_window_scores_are_classify_scores(models):
    """L of a window is demonstration_log_likelihood (classify's L) of the same frames cut out."""
    rec, truth, _ = long_recording(noise=1e-2)
    name, model = models[3]
    frames, steps = spotting.latent_recording(model, rec)
    starts = np.array([0, 17, truth[3][1], 1000])
    for width in (57, 230, 301):
        ll = spotting.window_log_likelihoods(model, frames, steps, width, starts)
        ref = [demonstration_log_likelihood(model, excerpt(rec, a, a + width + 1)) for a in starts]
        np.testing.assert_allclose(ll, ref, rtol=1e-10, atol=1e-9)


def test_window_scores_of_a_plain_pca_model_are_classify_scores():
    """A model without the residual term (as written before issue 26): no residual columns, L as classify's."""
    from spotting_helpers import motion

    from gesturecli.model import fit_model
    from gesturecli.sampledata.gestures import GESTURES

    g = GESTURES[3]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = fit_model([as_demonstration(motion(g, s), g.name) for s in (1, 2, 3)], seed=1, residual=False)
    rec, truth, _ = long_recording(noise=1e-2)
    frames, steps = spotting.latent_recording(model, rec)
    assert frames.shape[1] == steps.shape[1] == model.latent.n_latent
    starts = np.array([0, truth[3][1], 1000])
    ll = spotting.window_log_likelihoods(model, frames, steps, 230, starts)
    ref = [demonstration_log_likelihood(model, excerpt(rec, a, a + 231)) for a in starts]
    np.testing.assert_allclose(ll, ref, rtol=1e-10, atol=1e-9)


def test_window_scores_count_the_residual_off_the_latent_space(models):
    """The residual columns of a PPCA model: |b|^2 is each frame's squared distance off the latent space."""
    from gesturecli.latent import residual_energy

    rec, _, _ = long_recording(noise=1e-2)
    name, model = models[3]
    frames, _ = spotting.latent_recording(model, rec)
    q, k = model.latent.n_latent, model.latent.n_residual
    assert k > 0 and frames.shape[1] == q + k
    energy = residual_energy(model.latent, rec.angles)
    np.testing.assert_allclose(np.sum(frames[:, q:] ** 2, axis=1), energy, rtol=1e-9, atol=1e-14)
    assert energy.max() > 1e-3  # the noise leaves the latent space: the term is not trivially zero


def test_window_scores_of_a_partial_recording_fill_its_joints_as_classify_does(models):
    rec, _, _ = long_recording()
    arms = select_joints(rec, [j for j in ARM_JOINTS if not j.endswith("_hand")])  # a kinesthetic log
    name, model = models[1]
    frames, steps = spotting.latent_recording(model, arms)
    assert np.any(steps != 0)  # the head, torso and hands come from the model's reproduction
    starts = np.array([5, 400, 2000])
    ll = spotting.window_log_likelihoods(model, frames, steps, 200, starts)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = [demonstration_log_likelihood(model, excerpt(arms, a, a + 201)) for a in starts]
    np.testing.assert_allclose(ll, ref, rtol=1e-10, atol=1e-9)


def test_a_model_aligned_by_dtw_is_spotted_without_alignment_with_a_warning(models):
    from dataclasses import replace

    from spotting_helpers import motion

    from gesturecli.sampledata.gestures import GESTURES

    name, model = models[1]
    x = np.vstack([np.zeros((150, 16)), motion(GESTURES[1], 7)])
    with pytest.warns(UserWarning, match="without that alignment"):
        spotting.spot(as_demonstration(x), [(name, replace(model, alignment="dtw"))])


def test_window_starts_cover_the_recording_to_its_last_frame():
    assert spotting.window_starts(100, 40, 0.05).tolist() == [*range(0, 60, 2), 59]
    assert spotting.window_starts(100, 40, 0.1).tolist() == list(range(0, 60, 4)) + [59]
    assert spotting.window_starts(41, 40).tolist() == [0]


def test_a_gesture_at_the_very_end_is_found(models):
    from spotting_helpers import motion

    from gesturecli.sampledata.gestures import GESTURES

    x = np.vstack([np.zeros((150, 16)), motion(GESTURES[1], 7)])
    found, _ = spotting.spot(as_demonstration(x), models)
    assert [d.gesture for d in found] == [GESTURES[1].name]
    assert iou((found[0].start, found[0].end), (150, len(x) - 1)) >= 0.9


def test_non_maximum_suppression_keeps_the_best_of_overlapping_spans():
    start = np.array([0, 10, 95, 100, 300])
    end = np.array([100, 110, 200, 190, 400])
    score = np.array([5.0, 7.0, 1.0, 3.0, 0.5])
    # 10-110 (the best) overlaps 0-100 by 90 frames, 95-200 by 15, 100-190 by 10; 100-190 overlaps
    # 95-200 by 90; 300-400 overlaps nothing. Overlaps count beyond a share of the shorter span:
    assert spotting.non_maximum_suppression(start, end, score).tolist() == [1, 3, 4]  # 0.3
    assert spotting.non_maximum_suppression(start, end, score, overlap=0.0).tolist() == [1, 4]
    assert spotting.non_maximum_suppression(start, end, score, overlap=0.9).tolist() == [1, 0, 3, 4]


def test_every_held_back_gesture_is_found_with_its_label_and_nothing_else(models, recording):
    """The ten sample gestures' held-back demonstrations, with rest and unrelated motion between
    them, against the ten models: each found once, right label, IoU >= 0.5; no detection in the
    rests and the unrelated motions."""
    rec, truth, elsewhere = recording
    found, windows = spotting.spot(rec, models)
    assert windows > 10_000
    ious = []
    for name, a, b in truth:
        best = max(found, key=lambda d: iou((d.start, d.end), (a, b)))
        ious.append(iou((best.start, best.end), (a, b)))
        assert best.gesture == name and ious[-1] >= 0.5, (name, best, ious[-1])
        assert best.log_likelihood >= recognition_threshold(dict(models)[name])
    assert len(found) == len(truth)
    for d in found:
        assert all(iou((d.start, d.end), span) < 0.5 for span in elsewhere)
        assert d.start_s == pytest.approx(rec.time[d.start]) and d.margin > 0
    assert min(ious) > 0.85, ious  # measured 0.93 .. 0.98


def test_a_recording_of_rest_and_unrelated_motion_holds_no_gesture(models):
    rng = np.random.default_rng(3)
    from spotting_helpers import unrelated

    x = np.vstack([np.zeros((200, 16)), unrelated(900, rng), np.zeros((300, 16)), unrelated(600, rng)])
    found, _ = spotting.spot(as_demonstration(x + rng.normal(0, 1e-3, x.shape)), models)
    assert found == []


def test_spot_refuses_a_recording_too_short_or_without_the_models_joints(models):
    with pytest.raises(DataError, match="shorter than the shortest window"):
        spotting.spot(as_demonstration(np.zeros((50, 16))), models[:2])
    from gesturecli.demonstration import Demonstration

    other = Demonstration(np.arange(500) / 100.0, np.zeros((500, 2)), ("q0", "q1"), np.ones(2, bool))
    with pytest.raises(DataError, match="no model has the recording's joints"):
        spotting.spot(other, models[:2])


def test_an_uneven_clock_is_resampled_with_a_warning(models):
    rec = as_demonstration(np.zeros((600, 16)))
    t = rec.time.copy()
    t[1:] += 0.003 * np.sin(np.arange(1, t.size))  # jitter below half a step
    from dataclasses import replace

    with pytest.warns(UserWarning, match="not evenly spaced"):
        spotting.spot(replace(rec, time=t), models[:1])


def test_spot_command_table_json_and_exit_codes(models, tmp_path):
    from gesturecli.sampledata.gestures import GESTURES

    rec, truth, _ = long_recording(gestures=GESTURES[:3])
    storage.write_demonstration(rec, tmp_path / "session.h5")
    folder = tmp_path / "models"
    folder.mkdir()
    for name, m in models[:5]:
        storage.write_model(m, folder / f"{name}.h5")
    proc = run_cli("spot", tmp_path / "session.h5", folder, "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["models"] == 5 and [d["gesture"] for d in out["detections"]] == [n for n, _, _ in truth]
    for d, (_, a, b) in zip(out["detections"], truth):
        assert iou((d["start_frame"], d["end_frame"]), (a, b)) >= 0.5
        assert d["margin"] == pytest.approx(d["log_likelihood"] - d["threshold"])
    assert "s of recording per second" in proc.stderr
    table = run_cli("spot", tmp_path / "session.h5", folder)
    assert table.returncode == 0 and "3 gesture(s) found" in table.stdout and "cancel-score" in table.stdout
    still = tmp_path / "still.h5"
    storage.write_demonstration(as_demonstration(np.zeros((600, 16)) + 1e-3), still)
    none = run_cli("spot", still, folder, "--json")
    assert none.returncode == 6 and json.loads(none.stdout)["detections"] == []
    assert_clean_error(run_cli("spot", tmp_path / "missing.h5", folder), 3)
    assert_clean_error(run_cli("spot", still, tmp_path / "session.h5"), 3)  # a demonstration is no model
