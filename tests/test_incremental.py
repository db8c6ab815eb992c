"""Direct and generative updates (paper 2.5), recognition and partial demonstrations."""

from __future__ import annotations

import numpy as np
import pytest
from synthetic import synthetic_demonstration

from gesturecli.errors import NotRecognisedError, SettingError
from gesturecli.gmm import average_log_likelihood, fit_gmm
from gesturecli.incremental import (
    direct_update_em,
    generative_counts,
    n_copies,
    next_alpha,
    sample_gmr_trajectories,
    update_model,
)
from gesturecli.model import (
    complete_demonstration,
    demonstration_data,
    demonstration_log_likelihood,
    fit_model,
    reproduce,
)
from gesturecli.recognition import classify

pytestmark = pytest.mark.filterwarnings("ignore:component")


def _demos(gesture=0, n=6, variation=0.08):
    return [synthetic_demonstration(gesture, seed=s, n_samples=150, variation=variation) for s in range(n)]


@pytest.fixture(scope="module")
def demos():
    return _demos()


@pytest.fixture(scope="module")
def model1(demos):
    # A tiny absolute regulariser: model 1 fits its one demonstration tightly (the paper's
    # Fig. 4), so these tests of the update mechanics see a large gain from more data.
    return fit_model(demos[:1], seed=0, reg_covar=1e-6)


def test_alpha_recursion_and_copies():
    alphas = [1.0]
    for _ in range(5):
        alphas.append(next_alpha(alphas[-1]))
    np.testing.assert_allclose(alphas, [1, 1 / 2, 1 / 3, 1 / 4, 1 / 5, 1 / 6], rtol=1e-15)
    # n = 5: round(5/2) = 3 (halves up), round(5/3) = 2, round(5/4) = 1, round(5/5) = 1, round(5/6) = 1.
    assert [n_copies(5, a) for a in alphas[1:]] == [3, 2, 1, 1, 1]
    assert n_copies(10, 0.25) == 3
    # (generated, copies, weight); from the 11th demonstration, 5 / 11 rounds to 0: n stays 5 and
    # one copy of weight w = alpha n / (1 - alpha) carries the share alpha (test_incremental_weighted.py).
    assert generative_counts(5, 1 / 6) == (4, 1, 1.0)
    assert generative_counts(5, 1 / 11)[:2] == (5, 1)
    assert generative_counts(5, 0.05)[2] == pytest.approx(0.05 * 5 / 0.95, rel=1e-12)
    with pytest.raises(SettingError, match="alpha 1.5: must be in"):
        n_copies(5, 1.5)


def test_direct_update_with_own_data_changes_little(model1, demos):
    x = demonstration_data(model1, demos[0])
    res = direct_update_em(model1.gmm, model1.n_points, x, reg_covar=model1.reg_covar,
                           tol=1e-8, max_iter=500)
    new = res.gmm
    # Same data again: the stored moments already describe it, so the parameters move by a
    # small fraction of their scale (the fixed-E_k assumption is exact only at a fixed point).
    scale = np.sqrt(np.einsum("kii->ki", model1.gmm.covariances))
    assert np.max(np.abs(new.means - model1.gmm.means) / scale) < 0.05
    np.testing.assert_allclose(new.priors, model1.gmm.priors, atol=0.01)
    rel_cov = np.abs(new.covariances - model1.gmm.covariances).max() / np.abs(model1.gmm.covariances).max()
    assert rel_cov < 0.05
    assert abs(average_log_likelihood(new, x) - average_log_likelihood(model1.gmm, x)) < 0.05


def test_direct_update_bookkeeping(model1, demos):
    m = model1
    for i, demo in enumerate(demos[1:4], start=1):
        m, report = update_model(m, demo, "direct", force=True)
        assert m.n_points == 100 * (i + 1)
        assert m.n_demonstrations == i + 1
        # E_k are the cumulated totals: they sum to N, and the priors are E_k / N.
        assert m.gmm.cumulated_posteriors.sum() == pytest.approx(m.n_points, rel=1e-12)
        np.testing.assert_allclose(m.gmm.priors, m.gmm.cumulated_posteriors / m.n_points, rtol=1e-12)
        assert m.alpha == pytest.approx(1 / (i + 1))
        assert len(m.history) == i + 1 and m.history[-1].method == "direct"
        assert report.log_likelihood_after > report.log_likelihood_before


def test_direct_update_matches_hand_computed_m_step():
    # One component, E0 = 2 points at 0 and 2 (mean 1, variance 1), N = 2; new data {4}.
    # With a single component p = 1, so one M-step is exact: mean = (2*1 + 4)/3 = 2,
    # variance = (2*(1 + (1-2)^2) + (4-2)^2)/3 = 8/3, the pooled variance of {0, 2, 4}.
    from gesturecli.gmm import GMM

    gmm = GMM(np.array([1.0]), np.array([[1.0]]), np.array([[[1.0]]]), np.array([2.0]))
    res = direct_update_em(gmm, 2, np.array([[4.0]]), reg_covar=0.0, tol=1e-12, max_iter=10)
    assert res.gmm.means[0, 0] == pytest.approx(2.0)
    assert res.gmm.covariances[0, 0, 0] == pytest.approx(8 / 3)
    assert res.gmm.cumulated_posteriors[0] == pytest.approx(3.0)
    assert res.gmm.priors[0] == pytest.approx(1.0)


def _direct_m_step_per_component(step, x, resp):
    """DirectMStep.step as first written, one component at a time (the reference it must equal)."""
    e0, mu0, sigma0 = step.stored.cumulated_posteriors, step.stored.means, step.stored.covariances
    e_new = resp.sum(axis=0)
    total = e0 + e_new
    means = (e0[:, None] * mu0 + resp.T @ x) / total[:, None]
    d = x.shape[1]
    covs = np.empty_like(sigma0)
    for k in range(means.shape[0]):
        dm = mu0[k] - means[k]
        diff = x - means[k]
        covs[k] = (e0[k] * (sigma0[k] + np.outer(dm, dm)) + (resp[:, k, None] * diff).T @ diff) / total[k]
        covs[k].flat[:: d + 1] += step.reg_covar * (e_new[k] / total[k])
    return means, covs, total


def test_direct_m_step_equals_the_per_component_loop():
    """The stacked M-step of the direct update gives the loop's numbers, to rounding.

    The new points' scatter is the batch M-step's (``gmm.scatter``), whose sums run in another
    order than the loop's: 1e-13 relative is a few hundred units in the last place over 650 points.
    """
    from gesturecli.gmm import GMM
    from gesturecli.incremental import DirectMStep

    rng = np.random.default_rng(0)
    for k, d, n in [(1, 1, 1), (3, 2, 100), (6, 4, 100), (9, 5, 650)]:
        a = rng.normal(size=(k, d, d))
        priors = rng.random(k)
        gmm = GMM(priors / priors.sum(), rng.normal(size=(k, d)), a @ np.transpose(a, (0, 2, 1)) + np.eye(d),
                  rng.random(k) * 50 + 1)
        step = DirectMStep(gmm, 300, rng.random(d) * 1e-3)
        x = rng.normal(size=(n, d))
        resp = rng.random((n, k))
        resp /= resp.sum(axis=1, keepdims=True)
        got = step.step(x, resp)
        means, covs, total = _direct_m_step_per_component(step, x, resp)
        assert np.array_equal(got.means, means) and np.array_equal(got.cumulated_posteriors, total)
        np.testing.assert_allclose(got.covariances, covs, rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("method", ["direct", "generative"])
def test_incremental_close_to_batch(demos, model1, method):
    # Batch reference in the same latent space and with the same K as model 1, so that the
    # log-likelihoods compare (as in the paper's Fig. 5), and with model 1's regulariser.
    data = [demonstration_data(model1, d) for d in demos]
    batch = fit_gmm(np.vstack(data), model1.n_components, seed=0, reg_covar=model1.reg_covar).gmm
    m = model1
    for i, demo in enumerate(demos[1:]):
        m, _ = update_model(m, demo, method, seed=i, force=True)
    ll_batch = np.mean([average_log_likelihood(batch, x) for x in data])
    ll_inc = np.mean([average_log_likelihood(m.gmm, x) for x in data])
    ll_model1 = np.mean([average_log_likelihood(model1.gmm, x) for x in data])
    gap = ll_batch - ll_model1  # what learning the five new demonstrations is worth
    assert gap > 20  # the test is meaningful: model 1 explains the others poorly
    # The incremental model recovers at least 90% of that gain: the paper reports incremental
    # -L "only a little bit higher" than batch.
    assert ll_batch - ll_inc < 0.1 * gap, (ll_batch, ll_inc, ll_model1)


def test_generative_sampling_follows_gmr(model1):
    rng = np.random.default_rng(0)
    samples = sample_gmr_trajectories(model1.gmm, model1.steps, 400, rng)
    assert samples.shape == (400 * 100, model1.gmm.n_dims)
    traj = reproduce(model1)
    per_step = samples.reshape(400, 100, -1)
    np.testing.assert_array_equal(per_step[0, :, 0], np.arange(1, 101))
    # Mean of 400 draws: standard error sigma / 20.
    err = np.abs(per_step[:, :, 1:].mean(axis=0) - traj.latent_mean)
    sigma = np.sqrt(np.einsum("tii->ti", traj.latent_covariances))
    assert np.all(err <= 5 * sigma / 20 + 1e-12)


def test_generative_update_uses_recursive_alpha(model1, demos):
    m, rep = update_model(model1, demos[1], "generative", seed=1, force=True)
    assert rep.alpha == pytest.approx(0.5) and rep.n_copies == 3
    m, rep = update_model(m, demos[2], "generative", seed=2, force=True)
    assert rep.alpha == pytest.approx(1 / 3) and rep.n_copies == 2
    assert m.n_points == 300 and m.n_demonstrations == 3
    assert m.gmm.cumulated_posteriors.sum() == pytest.approx(300.0)
    m2, rep = update_model(m, demos[3], "generative", alpha=0.8, seed=3, force=True)
    assert rep.n_copies == 4
    assert m2.alpha == pytest.approx(1 / 4)  # the stored recursion goes on


def test_generative_update_is_seeded(model1, demos):
    a, _ = update_model(model1, demos[1], "generative", seed=7, force=True)
    b, _ = update_model(model1, demos[1], "generative", seed=7, force=True)
    c, _ = update_model(model1, demos[1], "generative", seed=8, force=True)
    np.testing.assert_array_equal(a.gmm.means, b.gmm.means)
    assert not np.array_equal(a.gmm.means, c.gmm.means)


def test_update_refuses_unrecognised_gesture(model1):
    other = synthetic_demonstration(2, seed=0)
    ll = demonstration_log_likelihood(model1, other)
    with pytest.raises(NotRecognisedError, match="does not recognise"):
        update_model(model1, other, "direct", min_log_likelihood=ll + 1)
    m, rep = update_model(model1, other, "direct", min_log_likelihood=ll + 1, force=True)
    assert rep.forced and m.n_demonstrations == 2


def test_partial_demonstration_fills_unrecorded_joints(model1):
    from gesturecli.demonstration import Demonstration

    before = reproduce(model1)
    # Kinesthetic demonstration: the robot played the model's reproduction on the head (not
    # recorded, NaN here) while the teacher moved the arms, pushing the arm joint that the
    # latent space carries most 0.1 rad further at mid-gesture. A control update with the
    # unshifted demonstration separates the teacher's correction from the update's own effect.
    arm = [j for j, n in enumerate(model1.joint_names) if n[:2] in ("l_", "r_")]
    moved = max(arm, key=lambda j: np.linalg.norm(model1.latent.projection[:, j]))
    mask = np.ones(16, dtype=bool)
    mask[1:4] = False
    results = {}
    for shift in (0.0, 0.1):
        angles = before.angles.copy()
        angles[:, moved] += shift * np.sin(np.linspace(0, np.pi, angles.shape[0]))
        angles[:, ~mask] = np.nan
        partial = Demonstration(before.time, angles, model1.joint_names, mask, modality="kinesthetic")
        m, rep = update_model(model1, partial, "direct", force=True)
        assert set(rep.filled_joints) == {"head_pan", "head_tilt", "head_roll"}
        results[shift] = reproduce(m).angles
        # The datapoints the update learns from carry the reproduction on the unrecorded joints
        # and the teacher's values on the recorded ones.
        completed = complete_demonstration(model1, partial)
        np.testing.assert_allclose(completed.angles[:, 1:4], before.angles[:, 1:4], atol=1e-12)
        np.testing.assert_allclose(completed.angles[:, moved], angles[:, moved], atol=1e-12)
    effect = results[0.1] - results[0.0]
    mid = slice(30, 70)
    # The recorded joint follows the teacher: it moves up at mid-gesture, by a share of the
    # 0.1 rad push (the new demonstration is one of two, and only the part of the push inside
    # the latent space, |A e_moved|^2 = 0.39 here, can be learned).
    assert effect[mid, moved].mean() > 0.01
    assert np.abs(effect[:, moved]).max() < 0.1


def test_classification_picks_the_right_gesture():
    models = [(f"g{g}", fit_model(_demos(g, n=2, variation=0.05)[:2], seed=0)) for g in range(4)]
    for g in range(4):
        probe = synthetic_demonstration(g, seed=50, n_samples=130, variation=0.05)
        scores = classify(probe, models)
        assert scores[0].name == f"g{g}", [(s.name, round(s.log_likelihood, 1)) for s in scores]
        assert scores[0].recognised
        assert [s.log_likelihood for s in scores] == sorted((s.log_likelihood for s in scores), reverse=True)


def test_generative_sampling_with_exact_covariance_is_wider(model1, demos):
    rng = np.random.default_rng(1)
    paper = sample_gmr_trajectories(model1.gmm, model1.steps, 300, rng).reshape(300, 100, -1)
    exact = sample_gmr_trajectories(model1.gmm, model1.steps, 300, np.random.default_rng(1),
                                    covariance="exact").reshape(300, 100, -1)
    # Same seed, same mean: the exact covariance is never smaller, so neither is the spread
    # (up to the sampling error of 300 draws, ~ 8% of a variance).
    v_paper = paper[:, :, 1:].var(axis=0).sum(axis=1)
    v_exact = exact[:, :, 1:].var(axis=0).sum(axis=1)
    assert np.all(v_exact >= 0.8 * v_paper)
    assert v_exact.mean() > v_paper.mean()
    m, rep = update_model(model1, demos[1], "generative", seed=1, force=True, sample_covariance="exact")
    assert rep.n_copies == 3 and m.n_demonstrations == 2


def test_direct_update_with_the_models_own_data_is_a_fixed_point():
    """A converged batch model updated directly with its own training data is unchanged (paper 2.5.1).

    At an EM fixed point the new data's responsibilities are the stored ones, so tilde E_k = E_k^(0),
    the pooled mean is mu_k^(0) and the pooled covariance Sigma_k^(0), the regulariser included
    (it enters with the new data's share only): only N and E_k double. The tolerance is what EM's
    own stop (1e-13 relative on L) leaves, not a fraction of the parameters' scale.
    """
    from gesturecli.gmm import scale_aware_reg_covar

    rng = np.random.default_rng(3)
    t = np.tile(np.arange(1.0, 101.0), 2)
    x = np.column_stack([t, np.sin(t / 15) + 0.1 * rng.standard_normal(200), np.cos(t / 20) * t / 50])
    reg = scale_aware_reg_covar(x, 0.003)
    batch = fit_gmm(x, 3, seed=0, reg_covar=reg, tol=1e-14, max_iter=20000).gmm
    new = direct_update_em(batch, 200, x, reg_covar=reg, tol=1e-14, max_iter=20000).gmm
    np.testing.assert_allclose(new.priors, batch.priors, rtol=1e-7)
    np.testing.assert_allclose(new.means, batch.means, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(new.covariances, batch.covariances, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(new.cumulated_posteriors, 2 * batch.cumulated_posteriors, rtol=1e-7)


def test_generative_sampling_has_the_gmr_covariance(model1):
    """The draws' per-step covariance is GMR's hat Sigma_j (2.5.2), not its square or its root."""
    from gesturecli.gmr import gmr

    samples = sample_gmr_trajectories(model1.gmm, model1.steps, 400, np.random.default_rng(1))
    per_step = samples.reshape(400, 100, -1)[:, :, 1:]
    cov = gmr(model1.gmm, np.arange(1.0, 101.0)).covariance
    dev = per_step - per_step.mean(axis=0)
    emp = np.einsum("ntq,ntr->tqr", dev, dev) / 399
    # Whitened by the model's covariance, the sample covariance of 400 draws is I up to a relative
    # sampling error of sqrt(2 / 400) = 7 % per entry; averaged over the 100 steps, 0.7 %: 5 % is 7 sigma.
    chol_inv = np.linalg.inv(np.linalg.cholesky(cov))
    white = np.einsum("tab,tbc,tdc->tad", chol_inv, emp, chol_inv)
    np.testing.assert_allclose(white.mean(axis=0), np.eye(cov.shape[1]), atol=0.05)


def test_a_grown_component_that_takes_no_new_point_is_named():
    """A component with no earlier data (E_k^(0) = 0) and no responsibility: a NumericalError naming it."""
    from gesturecli.errors import NumericalError
    from gesturecli.gmm import GMM

    gmm = GMM(np.array([1.0]), np.zeros((1, 2)), np.eye(2)[None], np.array([50.0]))
    init = GMM(np.array([0.5, 0.5]), np.array([[0.0, 0.0], [1e6, 0.0]]), np.stack([np.eye(2)] * 2),
               np.array([25.0, 25.0]))
    x = np.random.default_rng(0).standard_normal((20, 2))
    with pytest.raises(NumericalError, match="component 2 of 2 has no weight left in the direct update"):
        direct_update_em(gmm, 50, x, reg_covar=0.0, tol=1e-6, max_iter=10, init=init)
