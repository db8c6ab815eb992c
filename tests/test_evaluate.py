"""The evaluation protocol of paper 3.3 (Fig. 4, 5, Table 1) and the output tables."""

from __future__ import annotations

import csv
import io
import json
import warnings

import numpy as np
import pytest
from scipy.stats import multivariate_normal
from synthetic import synthetic_demonstration

from gesturecli import display
from gesturecli import evaluate as ev
from gesturecli.demonstration import Demonstration
from gesturecli.errors import DataError, SettingError
from gesturecli.gmm import ConvergenceWarning, average_log_likelihood
from gesturecli.model import (
    demonstration_data,
    demonstration_log_likelihood,
    fit_model,
    fit_model_in_latent,
)

pytestmark = pytest.mark.filterwarnings("ignore:component")

N_DEMOS = 4


def _demos(gesture: int, n: int = N_DEMOS, first_seed: int = 10):
    return [synthetic_demonstration(gesture, seed=first_seed + s, n_samples=100) for s in range(n)]


@pytest.fixture(scope="module")
def demos():
    return _demos(0)


@pytest.fixture(scope="module")
def result(demos):
    return ev.run_protocol(demos, seed=3, gesture="g0")


@pytest.fixture(scope="module")
def summary():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ev.run_protocols({"g0": _demos(0), "g2": _demos(2), "g3": _demos(3)}, seed=0)


# ----------------------------------------------------------------------------- fit_model_in_latent


def test_fit_model_in_latent_keeps_latent_space_and_k(demos):
    # A tiny absolute regulariser: model 1 then fits its one demonstration tightly (as in the
    # paper's Fig. 4), so what more data is worth is large and the last check discriminates.
    m1 = fit_model([demos[0]], seed=2, reg_covar=1e-6)
    m = fit_model_in_latent(demos[:3], m1.latent, m1.n_components, seed=2, reg_covar=1e-6)
    assert m.latent is m1.latent
    assert m.n_components == m1.n_components
    assert m.n_points == 3 * 100 and m.n_demonstrations == 3
    assert m.bic is None
    np.testing.assert_allclose(m.gmm.cumulated_posteriors.sum(), 300.0, rtol=1e-12)
    # More data in the same space: the model explains the new demonstrations better than model 1.
    for d in demos[1:3]:
        assert demonstration_log_likelihood(m, d) > demonstration_log_likelihood(m1, d) + 1.0


def test_fit_model_in_latent_reproduces_fit_model(demos):
    """Given fit_model's own latent space and K, the GMM is the same (same seed, same data)."""
    full = fit_model(demos[:2], seed=4)
    again = fit_model_in_latent(demos[:2], full.latent, full.n_components, seed=4)
    np.testing.assert_allclose(again.gmm.means, full.gmm.means, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(again.gmm.covariances, full.gmm.covariances, rtol=1e-10, atol=1e-12)
    bic = fit_model_in_latent(demos[:2], full.latent, None, seed=4)
    assert bic.bic is not None and bic.n_components == full.n_components


def test_fit_model_in_latent_refuses_other_joints(demos):
    m1 = fit_model([demos[0]])
    other = synthetic_demonstration(0, joint_names=tuple(f"j{i}" for i in range(5)))
    with pytest.raises(DataError, match="5 joints"):
        fit_model_in_latent([other], m1.latent, 2)


# ----------------------------------------------------------------------------- one gesture


def test_protocol_shapes_and_table1(result, demos):
    n = len(demos)
    assert result.methods == ev.METHODS
    assert result.n_demonstrations == n
    for m in ev.METHODS:
        assert result.nll[m].shape == (n, n)
        assert np.all(np.isfinite(result.nll[m]))
        assert len(result.models[m]) == n
        assert result.final(m).shape == (n,)
        assert result.seconds[m].shape == (n,) and np.all(result.seconds[m] >= 0)
        assert result.recognised[m][0] is None and len(result.recognised[m]) == n
        assert all(isinstance(r, bool) for r in result.recognised[m][1:])
        assert [mod.n_demonstrations for mod in result.models[m]] == list(range(1, n + 1))
    m1 = fit_model([demos[0]], seed=3)
    assert (result.latent_dims, result.n_components) == (m1.n_latent, m1.n_components)
    assert all(x.shape == (100, 1 + m1.n_latent) for x in result.data)


def test_model_one_is_shared_and_fits_its_demonstration_best(result):
    rows = [result.nll[m][0] for m in ev.METHODS]
    for row in rows[1:]:
        np.testing.assert_array_equal(row, rows[0])
    # Model 1 has seen only data 1: every unseen demonstration is explained worse (Fig. 4, model 1).
    assert rows[0][0] < rows[0][1:].min()


def _gmm_nll(model, demo) -> float:
    """-L (eq. 3) of a demonstration's datapoints under the model's GMM: the protocol's tables
    compare the GMMs of the methods, without the latent space's residual term (docs/evaluation.md)."""
    return -average_log_likelihood(model.gmm, demonstration_data(model, demo))


def test_batch_rows_match_separate_fits(result, demos):
    """Row k of the batch table is -L of a separate batch fit on demos 1..k (fixed latent space and K)."""
    m1 = fit_model([demos[0]], seed=3)
    np.testing.assert_allclose(
        result.nll["batch"][0], [_gmm_nll(m1, d) for d in demos], rtol=1e-12)
    for k in range(2, len(demos) + 1):
        # The protocol's batch models use model 1's regulariser, so that every method shares it.
        separate = fit_model_in_latent(demos[:k], m1.latent, m1.n_components, seed=3,
                                       reg_covar=m1.reg_covar)
        assert np.array_equal(result.models["batch"][k - 1].reg_covar, m1.reg_covar)
        expected = [_gmm_nll(separate, d) for d in demos]
        np.testing.assert_allclose(result.nll["batch"][k - 1], expected, rtol=1e-10, atol=1e-10)


def test_incremental_rows_are_the_updated_models_scores(result, demos):
    for m in ("direct", "generative"):
        for k, model in enumerate(result.models[m]):
            expected = [_gmm_nll(model, d) for d in demos]
            np.testing.assert_allclose(result.nll[m][k], expected, rtol=1e-12)


def test_incremental_stays_close_to_batch():
    """Final models' mean -L on the 4 demonstrations, incremental vs batch, on three gestures.

    With a tiny absolute regulariser (``reg_covar=1e-6``, the setting before the scale-aware
    default) model 1 fits its one demonstration tightly, so the gain from more data is large and the
    shares below discriminate; the default regulariser is checked on the sample gestures
    (tests/test_learning_quality.py).
    Tolerance: the batch refit improves the mean -L over model 1 by about 19 to 27 nats per datapoint on
    these gestures (model 1 has seen one demonstration and explains the others badly). The direct
    update must stay within 1 nat per datapoint of batch and recover at least 90% of that
    improvement; the generative method, which relearns from n = 5 trajectories of which most are
    drawn from the GMR (so its covariances are looser), within 2.5 nats and 85%. Measured: direct
    within 0.6 nats (97-100% recovered), generative within 1.7 nats (>= 91%).
    """
    for g in (0, 1, 4):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            r = ev.run_protocol(_demos(g), settings=ev.ProtocolSettings(reg_covar=1e-6, n_init=1), seed=0)
        model1 = r.nll["batch"][0].mean()
        batch = r.final("batch").mean()
        assert model1 - batch > 10.0, "the protocol should show a large gain from more data"
        for m, tol, share in (("direct", 1.0, 0.90), ("generative", 2.5, 0.85)):
            final = r.final(m).mean()
            assert abs(final - batch) < tol, (g, m, final, batch)
            assert (model1 - final) / (model1 - batch) > share, (g, m)


def test_protocol_is_reproducible_with_seed(demos, result):
    again = ev.run_protocol(demos, seed=3, gesture="g0")
    for m in ev.METHODS:
        np.testing.assert_array_equal(again.nll[m], result.nll[m])
    other = ev.run_protocol(demos, methods=["generative"], seed=4, gesture="g0")
    assert not np.allclose(other.nll["generative"][1:], result.nll["generative"][1:])


def test_update_seeds_differ_per_update():
    seeds = {ev.update_seed(0, k) for k in range(1, 6)} | {ev.update_seed(1, 1)}
    assert len(seeds) == 6
    assert ev.update_seed(0, 1) == ev.update_seed(0, 1)


def test_methods_subset_and_order(demos):
    r = ev.run_protocol(demos[:2], methods="generative, direct,direct")
    assert r.methods == ("generative", "direct")
    assert set(r.nll) == {"generative", "direct"}


@pytest.mark.parametrize("text", ["", "batch,foo", ","])
def test_bad_methods(text):
    with pytest.raises(SettingError, match="^methods '.*': (unknown method|give at least one)"):
        ev.parse_methods(text)


def test_protocol_needs_two_demonstrations(demos):
    with pytest.raises(DataError, match="at least 2 demonstrations of gesture 'wave'"):
        ev.run_protocol(demos[:1], gesture="wave")


def test_protocol_error_names_the_step(demos):
    """A K too large for one demonstration fails on model 1, and the message says where."""
    with pytest.raises(DataError, match="gesture 'g0', model 1 from .*parameters"):
        ev.run_protocol(demos[:2], ev.METHODS, ev.ProtocolSettings(n_components=40), gesture="g0")


def test_partial_demonstrations_are_completed_once_from_model_one(demos):
    mask = np.ones(16, dtype=bool)
    mask[:4] = False
    partial = synthetic_demonstration(0, seed=30, n_samples=100, recorded=mask)
    r = ev.run_protocol([demos[0], partial, demos[1]], seed=1)
    assert r.filled_joints[1] == partial.joint_names[:4] and r.filled_joints[0] == ()
    m1 = r.first_model
    np.testing.assert_allclose(r.data[1], demonstration_data(m1, partial), rtol=1e-12)
    # Every model is scored on that same completed demonstration.
    for m in ev.METHODS:
        for k, model in enumerate(r.models[m]):
            assert r.nll[m][k, 1] == pytest.approx(-average_log_likelihood(model.gmm, r.data[1]), rel=1e-12)


# ----------------------------------------------------------------------------- several gestures


def test_summary_means_and_variances(summary):
    stack = {m: np.stack([summary.results[g].nll[m] for g in ("g0", "g2", "g3")]) for m in summary.methods}
    for m in summary.methods:
        np.testing.assert_allclose(summary.mean(m), stack[m].mean(axis=0), rtol=1e-12)
        np.testing.assert_allclose(summary.variance(m), stack[m].var(axis=0), rtol=1e-12)
        np.testing.assert_allclose(summary.final_mean(m), stack[m][:, -1].mean(axis=0), rtol=1e-12)
        assert np.all(summary.variance(m) > 0)
    t = summary.timings()
    assert set(t) == set(ev.METHODS)
    for m in ev.METHODS:
        assert t[m]["n_updates"] == 3 * (N_DEMOS - 1)
        assert t[m]["update_seconds"] == pytest.approx(
            sum(summary.results[g].update_seconds(m) for g in summary.gestures))


def test_table1_differs_between_gestures(summary):
    dims = {g: (r.latent_dims, r.n_components) for g, r in summary.results.items()}
    for g in summary.results:
        m = fit_model([_demos(int(g[1]))[0]], seed=0)
        assert dims[g] == (m.n_latent, m.n_components)
    assert len(set(dims.values())) > 1


def test_unequal_gesture_sizes_are_refused():
    with pytest.raises(DataError, match="different numbers of demonstrations .a: 2, b: 3."):
        ev.run_protocols({"a": _demos(0, 2), "b": _demos(1, 3)})


def test_group_by_gesture_keeps_order():
    a1, b1, a2 = (synthetic_demonstration(g, seed=s) for g, s in ((0, 1), (1, 2), (0, 3)))
    blank = synthetic_demonstration(2)
    blank = type(blank)(**{**blank.__dict__, "gesture": ""})
    groups = ev.group_by_gesture([("a1", a1), ("b1", b1), ("a2", a2), ("x", blank)])
    assert list(groups) == ["synthetic-0", "synthetic-1", "unnamed"]
    assert [label for label, _ in groups["synthetic-0"]] == ["a1", "a2"]


# ----------------------------------------------------------------------------- outputs


def _markdown_tables(text: str) -> dict[str, list[list[str]]]:
    """Parse the Markdown output: heading -> rows of cells (header first)."""
    out, title = {}, None
    for line in text.splitlines():
        if line.startswith("### "):
            title = line[4:]
            out[title] = []
        elif line.startswith("|") and not line.startswith("|---"):
            out[title].append([c.strip() for c in line.strip("|").split(" | ")])
    return out


def test_json_output_parses_back(summary):
    data = json.loads(display.render(display.protocol_tables(summary), "json", data=summary.to_dict()))
    assert data["methods"] == list(ev.METHODS)
    for g, r in summary.results.items():
        got = data["gestures"][g]
        assert got["latent_dims"] == r.latent_dims and got["n_components"] == r.n_components
        for m in ev.METHODS:
            np.testing.assert_array_equal(np.array(got["nll"][m]), r.nll[m])
            assert got["recognised"][m][0] is None
    np.testing.assert_array_equal(np.array(data["variance"]["direct"]), summary.variance("direct"))


def test_csv_output_parses_back(summary):
    text = display.render(display.protocol_tables(summary), "csv",
                          csv_table=display.protocol_long_table(summary))
    rows = list(csv.DictReader(io.StringIO(text)))
    assert len(rows) == 3 * 3 * N_DEMOS * N_DEMOS
    for row in rows:
        r = summary.results[row["gesture"]]
        k, j = int(row["model"]) - 1, int(row["data"]) - 1
        assert float(row["neg_log_likelihood"]) == r.nll[row["method"]][k, j]  # exact round trip
        assert row["observed"] == ("true" if j <= k else "false")
        assert int(row["latent_dims"]) == r.latent_dims
        assert row["new_demo_recognised"] in (("",) if k == 0 else ("true", "false"))


def test_markdown_output_parses_back(summary):
    parsed = _markdown_tables(display.render(display.protocol_tables(summary), "markdown"))
    t1 = parsed["Table 1: latent dimension and number of components, chosen on the first demonstration"]
    assert t1[0] == ["gesture", "demonstrations", "latent dims (D-1)", "retained variance [%]", "K"]
    assert [row[0] for row in t1[1:]] == ["g0", "g2", "g3"]
    key = "-L of model k (rows) on demonstration j (columns): gesture 'g2', direct (IA)"
    rows = parsed[key]
    assert rows[0][1:N_DEMOS + 1] == [f"data {j}" for j in range(1, N_DEMOS + 1)]
    values = np.array([[float(c) for c in row[1:N_DEMOS + 1]] for row in rows[1:]])
    np.testing.assert_allclose(values, summary.results["g2"].nll["direct"], atol=5e-4)
    mean_rows = parsed["mean -L over 3 gestures (Fig. 4): batch (B)"][1:]
    np.testing.assert_allclose([[float(c) for c in r[1:]] for r in mean_rows], summary.mean("batch"), atol=5e-4)
    final = parsed[f"-L of the final models (model {N_DEMOS}) on each demonstration (Fig. 5)"]
    assert ["mean over gestures", "IB"] in [r[:2] for r in final]


def test_text_output_shows_every_table(summary):
    text = display.render(display.protocol_tables(summary), "table")
    for t in display.protocol_tables(summary):
        assert t.title.split(":")[0] in text
    assert "time [s]" in text  # brackets are not swallowed as rich markup
    assert "\x1b[" not in text


def test_table_checks_row_width():
    with pytest.raises(ValueError, match="row 0"):
        display.Table("t", ["a", "b"], [[1]])


def test_cells_format():
    assert display.human_cell(1.23456) == "1.235"
    assert display.human_cell(True) == "yes" and display.human_cell(None) == "-"
    assert float(display.machine_cell(0.1 + 0.2)) == 0.1 + 0.2
    md = display.to_markdown([display.Table("t", ["a|b"], [["x|y"]])])
    assert "a\\|b" in md and "x\\|y" in md


# ----------------------------------------------------------------------------- evaluate MODEL DEMO...


def test_evaluate_demonstrations(demos):
    model = fit_model(demos[:2], seed=1)
    res = ev.evaluate_demonstrations(model, demos, names=["a", "b", "c", "d"])
    lls = [demonstration_log_likelihood(model, d) for d in demos]
    assert [s.log_likelihood for s in res.scores] == pytest.approx(lls, rel=1e-12)
    assert res.mean_log_likelihood == pytest.approx(np.mean(lls))
    table = display.evaluation_table(res)
    assert [r[0] for r in table.rows] == ["a", "b", "c", "d", "mean"]
    strict = ev.evaluate_demonstrations(model, demos, min_log_likelihood=max(lls[:2]) - 1e-9)
    assert [s.recognised for s in strict.scores] == [ll >= max(lls[:2]) - 1e-9 for ll in lls]
    data = json.loads(display.to_json(res.to_dict()))
    assert data["demonstrations"][2]["log_likelihood"] == lls[2]


def test_evaluate_demonstrations_names_the_bad_file(demos):
    model = fit_model(demos[:1])
    other = synthetic_demonstration(0, joint_names=tuple(f"j{i}" for i in range(16)))
    with pytest.raises(DataError, match="^b: .* recorded none of the model.s joints"):
        ev.evaluate_demonstrations(model, [demos[0], other], names=["a", "b"])


# ----------------------------------------------------------------------------- an independent check


def _two_joint_demo(a: np.ndarray, b: np.ndarray, name: str) -> Demonstration:
    """Joints ('a', 'b') at T = len(a) samples equally spaced over 1 s (resampling keeps them)."""
    return Demonstration(time=np.linspace(0.0, 1.0, a.size), angles=np.column_stack([a, b]),
                         joint_names=("a", "b"), recorded=np.ones(2, dtype=bool), source=name)


def _gaussian_nll(x: np.ndarray, mean: np.ndarray, cov: np.ndarray) -> float:
    """-L (eq. 3) of points ``x`` (T, D) under one Gaussian, by scipy."""
    return -float(np.mean(multivariate_normal(mean, cov).logpdf(x)))


def test_incremental_rows_against_closed_forms():
    """A hand-built two-demonstration case whose -L table is known in closed form.

    Two joints, T = 20 steps, latent dimension 1, K = 1, absolute regulariser r = 0.01.
    Demonstration 1 moves along the direction u = (1, 2) / sqrt(5) only, so the latent space
    is u through demonstration 1's mean posture m: the datapoints are x_t = (t, u . (theta_t - m)),
    t = 1..T (the -L below do not depend on the sign of u). With one component:

    * model 1 is N(mean of demonstration 1's points, their covariance (ddof 0) + r I);
    * the direct update (2.5.1, E_k^(0) = N held) of a one-component model is the pooled
      Gaussian of both demonstrations' points, + r I (the regulariser is kept at r in total);
    * the generative update with n = 1 (alpha = 1/2, n_1 = [1 alpha] = 1 copy and no
      trajectory drawn from the GMR) is EM on demonstration 2 alone: its points' Gaussian + r I;
    * batch (K = 1) is the pooled Gaussian, like the direct update.

    -L is computed with scipy.stats.multivariate_normal on points built here, not by the
    package; the tolerance (1e-9 relative) is floating-point round-off of two ways of
    summing 20 to 40 points.
    """
    steps, reg = 20, 0.01
    s = np.linspace(0.0, 1.0, steps)
    wave = np.sin(np.pi * s) ** 2 + 0.3 * s
    demo1 = _two_joint_demo(0.1 + 0.8 * wave, 0.3 + 1.6 * wave, "one")
    # Further along u, slower, and a little off the line (the projection drops that part).
    demo2 = _two_joint_demo(0.9 + 0.6 * wave ** 2 + 0.05 * s, 1.8 + 1.3 * wave ** 2 - 0.02 * s, "two")
    settings = ev.ProtocolSettings(steps=steps, n_latent=1, n_components=1, reg_covar=reg, n_samples=1)
    result = ev.run_protocol([demo1, demo2], settings=settings, seed=0, gesture="hand")

    u = np.array([1.0, 2.0]) / np.sqrt(5.0)
    m = demo1.angles.mean(axis=0)
    t = np.arange(1.0, steps + 1.0)
    points = [np.column_stack([t, (d.angles - m) @ u]) for d in (demo1, demo2)]
    ridge = reg * np.eye(2)

    def gaussian(x):
        return x.mean(axis=0), np.cov(x, rowvar=False, ddof=0) + ridge

    model1 = gaussian(points[0])
    pooled = gaussian(np.vstack(points))
    second = gaussian(points[1])
    expected = {
        "batch": [model1, pooled],
        "direct": [model1, pooled],
        "generative": [model1, second],
    }
    # The case is not degenerate: model 1 fits demonstration 1 far better than demonstration 2.
    assert _gaussian_nll(points[1], *model1) > _gaussian_nll(points[0], *model1) + 1.0
    for method, rows in expected.items():
        want = [[_gaussian_nll(x, *params) for x in points] for params in rows]
        np.testing.assert_allclose(result.nll[method], want, rtol=1e-9, err_msg=method)
