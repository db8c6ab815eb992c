"""Learning quality (issue 13): scale-aware regulariser, k-means starts, honest BIC, recognition."""

from __future__ import annotations

import warnings
from dataclasses import replace

import h5py
import numpy as np
import pytest
from helpers import gcli
from synthetic import synthetic_demonstration

from gesturecli import evaluate, storage
from gesturecli.gmm import (
    GMM,
    average_log_likelihood,
    em,
    fit_gmm,
    kmeans_init,
    log_gaussian,
    max_supported_components,
    n_parameters,
    scale_aware_reg_covar,
    select_by_bic,
)
from gesturecli.incremental import direct_update_em, update_model
from gesturecli.model import demonstration_data, fit_model
from gesturecli.recognition import recognition_threshold

pytestmark = pytest.mark.filterwarnings("ignore:BIC is lowest", "ignore:EM did not converge")


def _blobs(n_blobs: int, per_blob: int = 40, seed: int = 0, spread: float = 0.05) -> np.ndarray:
    """Time-ordered clusters in (time, 2 positions in metres): one blob per time slot."""
    rng = np.random.default_rng(seed)
    rows = []
    for b in range(n_blobs):
        t = rng.uniform(b, b + 0.3, per_blob) * 10.0
        centre = rng.uniform(-1.0, 1.0, 2)
        rows.append(np.column_stack([t, centre + spread * rng.standard_normal((per_blob, 2))]))
    return np.vstack(rows)


# ----------------------------------------------------------------------------- regulariser


def test_regulariser_is_the_stored_fraction_of_the_variance(tmp_path):
    demo = synthetic_demonstration(1, seed=3, n_samples=120)
    model = fit_model([demo], seed=0, reg_fraction=2e-3, n_init=2)
    data = demonstration_data(model, demo)
    assert model.reg_fraction == 2e-3 and model.reg_covar.shape == (model.gmm.n_dims,)
    # The fraction of the variance of model 1's datapoints in each dimension, time included
    # (the step index 1..100 has variance (100^2 - 1) / 12).
    np.testing.assert_allclose(model.reg_covar, 2e-3 * data.var(axis=0), rtol=1e-12)
    assert model.reg_covar[0] == pytest.approx(2e-3 * (100**2 - 1) / 12, rel=1e-12)
    # Stored, read back and carried by every update unchanged.
    storage.write_model(model, tmp_path / "m.h5")
    back = storage.read_model(tmp_path / "m.h5")
    np.testing.assert_array_equal(back.reg_covar, model.reg_covar)
    assert back.reg_fraction == 2e-3 and back.n_init == 2
    for method in ("direct", "generative"):
        new, _ = update_model(back, synthetic_demonstration(1, seed=4, n_samples=120), method, force=True)
        np.testing.assert_array_equal(new.reg_covar, model.reg_covar)
    # An absolute value is stored as given, with no fraction.
    absolute = fit_model([demo], seed=0, reg_covar=1e-5, n_init=1)
    np.testing.assert_array_equal(absolute.reg_covar, np.full(absolute.gmm.n_dims, 1e-5))
    assert np.isnan(absolute.reg_fraction)


def test_millimetres_and_metres_give_the_same_model_up_to_the_unit():
    """The same data in mm and in m: -L differs by exactly (D - 1) log 1000, K is the same."""
    x_m = _blobs(4, seed=1)
    x_mm = x_m * np.array([1.0, 1000.0, 1000.0])
    fits = {}
    for name, x in (("m", x_m), ("mm", x_mm)):
        reg = scale_aware_reg_covar(x, 3e-3)
        fits[name] = (select_by_bic(x, 6, seed=2, reg_covar=reg, n_init=3, tol=1e-10), x)
    (sel_m, _), (sel_mm, _) = fits["m"], fits["mm"]
    assert sel_m.chosen == sel_mm.chosen
    ll_m = average_log_likelihood(sel_m.result.gmm, x_m)
    ll_mm = average_log_likelihood(sel_mm.result.gmm, x_mm)
    # Densities in mm^-2 are 10^-6 of those in m^-2: L_mm = L_m - 2 log 1000 (to EM's tolerance).
    assert ll_mm == pytest.approx(ll_m - 2.0 * np.log(1000.0), abs=1e-6)
    # The absolute regulariser of before is not scale-aware: 1e-6 m^2 is a lot, 1e-6 mm^2 is nothing.
    a_m = fit_gmm(x_m, 4, seed=2, reg_covar=1e-2, n_init=1).log_likelihoods[-1]
    a_mm = fit_gmm(x_mm, 4, seed=2, reg_covar=1e-2, n_init=1).log_likelihoods[-1]
    assert abs((a_m - 2.0 * np.log(1000.0)) - a_mm) > 0.1


def _paper_direct_update(gmm: GMM, n_points: int, x: np.ndarray, n_iter: int) -> GMM:
    """The paper's direct update (2.5.1) written out independently, no regulariser."""
    e0, mu0, s0 = gmm.cumulated_posteriors, gmm.means, gmm.covariances
    pi, mu, sigma = gmm.priors, mu0, s0
    for _ in range(n_iter):
        w = pi * np.exp(log_gaussian(x, mu, sigma))
        p = w / w.sum(axis=1, keepdims=True)
        e_new = p.sum(axis=0)
        pi = (e0 + e_new) / (n_points + x.shape[0])
        mu = (e0[:, None] * mu0 + p.T @ x) / (e0 + e_new)[:, None]
        sigma = np.stack([
            (e0[k] * (s0[k] + np.outer(mu0[k] - mu[k], mu0[k] - mu[k]))
             + (p[:, k, None] * (x - mu[k])).T @ (x - mu[k])) / (e0[k] + e_new[k])
            for k in range(len(pi))
        ])
    return GMM(pi, mu, sigma, e0 + e_new)


@pytest.mark.filterwarnings("ignore:direct update did not converge")
@pytest.mark.parametrize("zero", [0.0, np.zeros(3)])
def test_direct_update_without_regulariser_is_the_papers(zero):
    # Overlapping components, so that the responsibilities change from step to step.
    x = np.random.default_rng(4).standard_normal((300, 3)) * np.array([10.0, 0.5, 0.2])
    start = fit_gmm(x[::2], 3, seed=0, reg_covar=1e-3, n_init=1).gmm
    new = x[1::2] + np.array([0.5, 0.02, -0.01])
    res = direct_update_em(start, x[::2].shape[0], new, reg_covar=zero, tol=1e-14, max_iter=7)
    assert res.n_iter >= 3
    ref = _paper_direct_update(start, x[::2].shape[0], new, res.n_iter)
    for name in ("priors", "means", "covariances", "cumulated_posteriors"):
        np.testing.assert_allclose(getattr(res.gmm, name), getattr(ref, name), rtol=1e-10, atol=1e-10)


# ----------------------------------------------------------------------------- k-means starts


def test_n_init_keeps_the_best_start_and_is_deterministic():
    x = _blobs(6, per_blob=25, seed=7, spread=0.2)
    reg = scale_aware_reg_covar(x, 1e-3)
    res = fit_gmm(x, 6, seed=5, reg_covar=reg, n_init=8, tol=1e-8)
    # Each start by hand, from one generator seeded with the seed, in order.
    rng = np.random.default_rng(5)
    by_hand = [em(x, kmeans_init(x, 6, rng, reg), reg_covar=reg, tol=1e-8).log_likelihoods[-1]
               for _ in range(8)]
    np.testing.assert_allclose(res.start_log_likelihoods, by_hand, rtol=0, atol=1e-12)
    assert len(set(np.round(by_hand, 6))) > 1, "the starts should differ for the test to mean something"
    assert res.log_likelihoods[-1] == max(by_hand)
    assert res.log_likelihoods[-1] == pytest.approx(average_log_likelihood(res.gmm, x), abs=1e-9)
    again = fit_gmm(x, 6, seed=5, reg_covar=reg, n_init=8, tol=1e-8)
    np.testing.assert_array_equal(again.gmm.means, res.gmm.means)
    # One start is the first of them.
    one = fit_gmm(x, 6, seed=5, reg_covar=reg, n_init=1, tol=1e-8)
    assert one.log_likelihoods[-1] == by_hand[0]


# ----------------------------------------------------------------------------- BIC


def test_bic_widens_the_range_when_the_best_k_is_the_largest():
    x = _blobs(8, per_blob=40, seed=3, spread=0.03)  # 8 clear clusters, 320 points
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # widened to a minimum: no warning
        sel = select_by_bic(x, 4, seed=0, reg_covar=scale_aware_reg_covar(x, 1e-3), n_init=3)
    assert sel.widened and sel.kmax == 4
    assert sel.chosen == 8 and not sel.at_edge
    assert max(sel.ks) == 9  # one past the minimum shows it is one
    assert sel.bics[sel.ks.index(9)] > sel.bics[sel.ks.index(8)]


def test_bic_warns_with_the_curve_when_the_minimum_is_not_reached():
    x = _blobs(8, per_blob=40, seed=3, spread=0.03)
    with pytest.warns(UserWarning, match=r"BIC is lowest at the largest K tried \(K = 4.*K=1: "):
        sel = select_by_bic(x, 4, seed=0, reg_covar=scale_aware_reg_covar(x, 1e-3), n_init=2,
                            widen=False)
    assert sel.at_edge and sel.chosen == 4 and sel.ks == [1, 2, 3, 4]
    # Widening stops at what the points support: fewer parameters than points.
    small = x[::8]  # 40 points in 3 dimensions: 10 parameters per component
    assert max_supported_components(40, 3) == 4
    assert n_parameters(4, 3) < 40 <= n_parameters(5, 3)
    with pytest.warns(UserWarning, match="40 points support no more components"):
        sel = select_by_bic(small, 2, seed=0, reg_covar=scale_aware_reg_covar(small, 1e-3), n_init=2)
    assert max(sel.ks) <= 4


# ----------------------------------------------------------------------------- model files


def test_version_1_model_files_keep_their_absolute_regulariser(tmp_path):
    model = fit_model([synthetic_demonstration(0, seed=1)], seed=0, n_init=1)
    path = tmp_path / "old.h5"
    storage.write_model(model, path)
    with h5py.File(path, "r+") as f:  # what gesturecli wrote before the schema bump
        f.attrs["format_version"] = 1
        f.attrs["reg_covar"] = 1e-6
        del f.attrs["reg_fraction"], f.attrs["n_init"]
        del f["history/log_likelihood_before"]
    old = storage.read_model(path)
    np.testing.assert_array_equal(old.reg_covar, np.full(model.gmm.n_dims, 1e-6))
    assert np.isnan(old.reg_fraction) and old.n_init == 1
    assert old.history[0].log_likelihood_before is None
    new, _ = update_model(old, synthetic_demonstration(0, seed=2), "direct", force=True)
    np.testing.assert_array_equal(new.reg_covar, old.reg_covar)
    assert new.history[-1].log_likelihood_before is not None


# ----------------------------------------------------------------------------- recognition


def test_threshold_is_deterministic_and_tightens_with_demonstrations():
    demos = [synthetic_demonstration(2, seed=s, n_samples=100) for s in range(4)]
    m = fit_model(demos[:1], seed=1, n_init=2)
    t1 = recognition_threshold(m)
    assert recognition_threshold(replace(m)) == t1  # a copy holds no remembered value: computed again
    assert t1 < np.mean(m.reference_log_likelihoods)
    for d in demos[1:]:
        m, report = update_model(m, d, "direct")  # recognised: no force needed
        assert report.log_likelihood_before >= report.threshold
        assert m.history[-1].log_likelihood_before == pytest.approx(report.log_likelihood_before)
    # Four demonstrations: the unseen variation is half that of one, the threshold closer to L_ref.
    assert np.mean(m.reference_log_likelihoods) - recognition_threshold(m) < \
        np.mean(m.reference_log_likelihoods[:1]) - t1


@pytest.fixture(scope="module")
def sample_gestures(tmp_path_factory):
    """Three sample gestures ingested as ``make demo`` does (the two hardest for recognition)."""
    from gesturecli.sampledata.generate import SLOTS, XSENS_SKELETON

    names = ("03-time-in", "06-carrying-ball", "07-ball-returned-backcourt")
    root = tmp_path_factory.mktemp("recognition")
    sd, held = root / "sd", root / "held"
    numbers = ",".join(g[:2] for g in names)
    assert gcli("sample-data", sd, "--gestures", numbers, "--quiet") == 0
    assert gcli("sample-data", held, "--gestures", numbers, "--held-back", "--quiet") == 0
    groups, heldback = {}, {}
    for g in names:
        out = []
        for slot in [*SLOTS[:6], SLOTS[6]]:
            src = (held if slot.index == 7 else sd) / g / slot.name
            dst = root / f"{g}-{slot.index}.h5"
            args = ["ingest", src, "-o", dst, "--gesture", g, "--trim-still", "--quiet"]
            if slot.modality == "sensors":  # as mk/demo.mk
                args += ["--calibration-frames", "40", "--heading", "world"]
            if slot.fmt == "xsens":
                args += ["--skeleton", sd / XSENS_SKELETON]
            assert gcli(*args) == 0, args
            out.append(storage.read_demonstration(dst))
        groups[g], heldback[g] = out[:6], out[6]
    return groups, heldback


def test_recognition_discriminates_on_sample_gestures(sample_gestures):
    """make demo's chains on three sample gestures, with stated tolerances.

    Targets of issue 13: genuine next demonstrations accepted >= 95 %, other gestures refused
    >= 90 % by the final models, held-back top-1 100 %. Measured on these three (the ten are in
    benchmarks/bench_recognition.py): every update accepted (smallest margin 3.0 nats direct, 0.7
    generative), 39 of the 42 other-gesture checks refused (92.9 %) by each method; the old
    threshold accepted all 42.
    """
    groups, heldback = sample_gestures
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        study = evaluate.recognition_study(groups, heldback)
    for m in ("direct", "generative"):
        assert len(study.genuine[m]) == 15 and len(study.others[m]) == 3 * 2 * 7
        assert study.acceptance(m) >= 0.95, [c for c in study.genuine[m] if not c.recognised]
        assert study.refusal(m) >= 0.90, m
        assert study.top1(m) == 1.0 and study.heldback_accepted(m) == 1.0


def test_a_recording_given_twice_to_a_batch_fit_is_named_in_a_warning():
    a, b = (synthetic_demonstration(0, seed=s, n_samples=150, variation=0.08) for s in (0, 1))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fit_model([a, b], seed=0, n_components=3, n_init=1)
    assert not [w for w in caught if "same joint angles" in str(w.message)]
    with pytest.warns(UserWarning, match=r"demonstrations 1 \(.*\) and 3 \(.*\) have the same joint angles"):
        fit_model([a, b, a], seed=0, n_components=3, n_init=1)
