"""Figures of the evaluation (Fig. 3 to 6 style): written, readable, not blank."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from PIL import Image
from synthetic import synthetic_demonstration

from gesturecli import evaluate as ev
from gesturecli import fileio, plots
from gesturecli.errors import DataError, OutputError
from gesturecli.model import fit_model

pytestmark = pytest.mark.filterwarnings("ignore:component")


@pytest.fixture(scope="module")
def summary():
    groups = {f"g{g}": [synthetic_demonstration(g, seed=10 + s, n_samples=100) for s in range(3)]
              for g in (0, 3)}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ev.run_protocols(groups, seed=0)


def _assert_png_not_blank(path, min_size=(300, 200)):
    img = np.asarray(Image.open(path).convert("RGB"), dtype=float)
    assert img.shape[1] >= min_size[0] and img.shape[0] >= min_size[1]
    # Mostly white background with drawn content: a blank figure has (almost) no spread.
    assert img.std() > 20.0
    dark = np.mean(img.mean(axis=2) < 128)
    assert 0.005 < dark < 0.5, dark
    return img


def _colour_fraction(img: np.ndarray, rgb, tol=40.0) -> float:
    return float(np.mean(np.linalg.norm(img - np.asarray(rgb, dtype=float), axis=2) < tol))


def test_fig3_gmm_updates(summary, tmp_path):
    r = summary.results["g0"]
    out = plots.plot_gmm_updates(r, tmp_path / "fig3.png", method="direct", dim=1)
    img = _assert_png_not_blank(out)
    # The ellipses are drawn in the direct method's colour (tab:orange = #ff7f0e).
    assert _colour_fraction(img, (255, 127, 14), tol=60) > 0.001
    with pytest.raises(DataError, match="latent dimension 9"):
        plots.plot_gmm_updates(r, tmp_path / "bad.png", dim=9)
    with pytest.raises(DataError, match="was not run"):
        plots.plot_gmm_updates(r, tmp_path / "bad.png", method="nope")
    assert not (tmp_path / "bad.png").exists()


def test_fig4_and_fig5(summary, tmp_path):
    img4 = _assert_png_not_blank(plots.plot_nll_matrix(summary, tmp_path / "fig4.png"))
    for colour in ((31, 119, 180), (255, 127, 14), (44, 160, 44)):  # one row of bars per method
        assert _colour_fraction(img4, colour, tol=30) > 0.002
    img5 = _assert_png_not_blank(plots.plot_final_nll(summary, tmp_path / "fig5.png", spread="std"))
    assert _colour_fraction(img5, (44, 160, 44), tol=30) > 0.002
    with pytest.raises(DataError, match="spread"):
        plots.plot_final_nll(summary, tmp_path / "x.png", spread="range")


def test_fig6_reproductions_svg_and_pdf(summary, tmp_path):
    r = summary.results["g0"]
    finals = {m: r.models[m][-1] for m in summary.methods}
    svg = plots.plot_reproductions(finals, r.data, tmp_path / "fig6.svg", title="t")
    text = svg.read_text()
    assert text.lstrip().startswith("<?xml") and "<svg" in text
    for label in ("batch (B)", "direct (IA)", "generative (IB)", "time step", "GMR mean",
                  *(f"latent dim {i} [rad]" for i in range(1, r.latent_dims + 1))):
        assert label in text, label
    assert f"latent dim {r.latent_dims + 1} " not in text
    pdf = plots.plot_reproductions(finals, r.data, tmp_path / "fig6.pdf")
    assert pdf.read_bytes()[:5] == b"%PDF-" and pdf.stat().st_size > 5000


def test_single_model_reproduction(tmp_path):
    demos = [synthetic_demonstration(1, seed=s, n_samples=100) for s in range(2)]
    model = fit_model(demos, seed=0)
    res = ev.evaluate_demonstrations(model, demos)
    _assert_png_not_blank(plots.plot_reproductions({"wave": model}, res.data, tmp_path / "m.png"))


def test_plot_protocol_writes_every_figure(tmp_path):
    demos = [synthetic_demonstration(2, seed=s, n_samples=100) for s in range(2)]
    small = ev.run_protocols({"wave/1": demos}, seed=0)
    written = plots.plot_protocol(small, tmp_path, fmt="png", fig3_method="generative")
    names = sorted(p.name for p in written)
    assert names == ["fig3-wave_1.png", "fig4.png", "fig5.png", "fig6-wave_1.png"]
    for p in written:
        _assert_png_not_blank(p)
    assert sorted(q.name for q in tmp_path.iterdir()) == names  # no temporary file left


def test_bad_figure_paths(summary, tmp_path):
    with pytest.raises(OutputError, match="png, .svg or .pdf"):
        plots.plot_final_nll(summary, tmp_path / "fig.jpg")
    with pytest.raises(OutputError, match="does not exist"):
        plots.plot_final_nll(summary, tmp_path / "missing" / "fig.png")
    assert list(tmp_path.iterdir()) == []


def test_covariance_ellipse():
    w, h, a = plots.covariance_ellipse(np.diag([4.0, 1.0]), n_std=2.0)
    assert (w, h) == pytest.approx((8.0, 4.0)) and a % 180 == pytest.approx(0.0)
    # Rotated by 30 degrees: the major axis follows.
    th = np.radians(30)
    rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    w, h, a = plots.covariance_ellipse(rot @ np.diag([9.0, 0.25]) @ rot.T)
    assert (w, h) == pytest.approx((6.0, 1.0))
    assert a % 180 == pytest.approx(30.0)


def test_choose_yscale():
    assert plots.choose_yscale(np.array([50.0, 3.0]), np.array([-3.0]))[0] == "symlog"
    scale, lin = plots.choose_yscale(np.array([5.0, 3.0]), np.array([-3.0, 2.0]))
    assert (scale, lin) == ("linear", 3.0)
    assert plots.choose_yscale(np.array([500.0]), np.array([0.1]), "linear") == ("linear", 1.0)


def test_safe_name():
    assert fileio.safe_name("wave/left arm") == "wave_left_arm"
    assert fileio.safe_name("../..") == "unnamed"


@pytest.mark.parametrize("linthresh", [1.0, 1.7, 3.2, 4.6, 5.0, 7.4, 12.0, 33.0, 99.0])
def test_symlog_ticks_do_not_collide(linthresh):
    top = 1000.0 * linthresh
    ticks = plots.symlog_ticks(linthresh, top)
    assert ticks == sorted(ticks) and ticks == [-t for t in reversed(ticks)]  # symmetric about 0
    positive = [t for t in ticks if t > 0]
    assert positive[0] == pytest.approx(linthresh, rel=0.5)  # the linear range's end is labelled
    assert positive[-1] >= top / 10.0 / 1.5  # powers of ten reach the top decade
    gaps = np.diff(np.log10(positive))
    assert np.all(gaps >= plots.MIN_TICK_DECADES - 1e-12), (ticks, gaps)


def test_symlog_ticks_of_the_collision_in_fig4():
    # Fig. 4 of the sample gestures: linear range +-4.6, bars up to about 400; 5 and 10 collided
    assert plots.symlog_ticks(4.6, 400.0) == [-100.0, -5.0, 0.0, 5.0, 100.0]


# ----------------------------------------------------------------------------- joint angles (plot)


def _svg_panels(path) -> int:
    """Axes drawn in a matplotlib SVG: one ``<g id="axes_N">`` group each."""
    import re

    return len(re.findall(r'<g id="axes_\d+"', path.read_text(encoding="utf-8")))


def test_joint_angle_figure_one_panel_per_joint(tmp_path):
    from gesturecli.model import reproduce

    demos = [synthetic_demonstration(2, seed=s, n_samples=120) for s in range(3)]
    joints = [demos[0].joint_names[k] for k in (3, 7, 11)]
    png = plots.plot_joint_angles(demos, tmp_path / "a.png", joints)
    _assert_png_not_blank(png)
    svg = plots.plot_joint_angles(demos, tmp_path / "a.svg", joints)
    assert _svg_panels(svg) == 3
    text = svg.read_text(encoding="utf-8")
    assert all(f"{j} [deg]" in text for j in joints) and "time [s]" in text and "demo 3" in text
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = fit_model(demos, seed=0)
    svg = plots.plot_joint_angles(demos, tmp_path / "m.svg", None, trajectory=reproduce(model))
    assert _svg_panels(svg) == 16  # every recorded joint; 16 in two columns, no spare panel
    assert "GMR mean" in svg.read_text(encoding="utf-8") and "GMR ± 1.96 sd" in svg.read_text(encoding="utf-8")
    odd = plots.plot_joint_angles(demos, tmp_path / "seven.svg", demos[0].joint_names[:7])
    assert _svg_panels(odd) == 7  # two columns, the spare cell removed


def test_joint_angle_figure_draws_degrees_of_each_demonstration(tmp_path, monkeypatch):
    """The lines drawn are the demonstrations' angles in degrees against their time, and the band
    is the GMR mean +- 1.96 sd of the joint (closed form from the trajectory's covariance)."""
    import matplotlib.axes

    from gesturecli.model import reproduce

    demos = [synthetic_demonstration(1, seed=s, n_samples=90) for s in range(2)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        traj = reproduce(fit_model(demos, seed=0))
    drawn, bands = [], []
    real_plot, real_fill = matplotlib.axes.Axes.plot, matplotlib.axes.Axes.fill_between

    def plot(ax, x, y, *a, **k):
        drawn.append((x, y))
        return real_plot(ax, x, y, *a, **k)

    def fill_between(ax, x, lo, hi, *a, **k):
        bands.append((x, lo, hi))
        return real_fill(ax, x, lo, hi, *a, **k)

    monkeypatch.setattr(matplotlib.axes.Axes, "plot", plot)
    monkeypatch.setattr(matplotlib.axes.Axes, "fill_between", fill_between)
    joint = demos[0].joint_names[5]
    plots.plot_joint_angles(demos, tmp_path / "one.png", [joint], trajectory=traj)
    (x, lo, hi), = bands
    sd = np.sqrt(traj.angle_covariances[:, 5, 5])
    np.testing.assert_allclose(x, traj.time)
    np.testing.assert_allclose(hi - lo, 2 * 1.96 * np.degrees(sd), rtol=1e-12)
    np.testing.assert_allclose(drawn[0][1], np.degrees(traj.angles[:, 5]), rtol=1e-12)
    for demo, (t, y) in zip(demos, drawn[1:]):
        np.testing.assert_array_equal(t, demo.time)
        np.testing.assert_allclose(y, np.degrees(demo.angles[:, 5]), rtol=1e-12)


def test_unrecorded_joints_are_not_drawn_and_unknown_ones_refused(tmp_path):
    recorded = np.ones(16, dtype=bool)
    recorded[4] = False
    demos = [synthetic_demonstration(0, seed=1, recorded=recorded), synthetic_demonstration(0, seed=2)]
    assert plots.plotted_joints(demos[:1])[4] != demos[0].joint_names[4]
    assert plots.plotted_joints(demos) == list(demos[1].joint_names)  # recorded by the second one
    with pytest.raises(DataError, match=r"--joints nope: not recorded by any demonstration \(they have "):
        plots.plot_joint_angles(demos, tmp_path / "x.png", ["nope"])
    with pytest.raises(OutputError, match="use a .png, .svg or .pdf"):
        plots.plot_joint_angles(demos, tmp_path / "x.gif")
    assert not list(tmp_path.iterdir())


def test_plot_command(tmp_path):
    from gesturecli import storage
    from gesturecli.errors import EXIT_DATA, EXIT_OUTPUT

    from conftest import assert_clean_error, run_cli

    paths = []
    for s in range(2):
        paths.append(tmp_path / f"d{s}.h5")
        storage.write_demonstration(synthetic_demonstration(3, seed=s), paths[-1])
    names = synthetic_demonstration(3).joint_names
    out = tmp_path / "fig.svg"
    proc = run_cli("plot", *paths, "--joints", f"{names[0]},{names[9]}", "-o", out)
    assert proc.returncode == 0, proc.stderr
    assert f"wrote {out}" in proc.stderr and _svg_panels(out) == 2 and "d1.h5" in out.read_text()
    proc = run_cli("plot", *paths, "-o", tmp_path / "fig.png")
    assert proc.returncode == 0, proc.stderr
    _assert_png_not_blank(tmp_path / "fig.png")
    proc = run_cli("plot", *paths, "--joints", "elbow", "-o", tmp_path / "bad.png")
    assert_clean_error(proc, EXIT_DATA)
    assert "--joints elbow: not recorded" in proc.stderr and not (tmp_path / "bad.png").exists()
    proc = run_cli("plot", *paths, "-o", tmp_path / "bad.txt")
    assert_clean_error(proc, EXIT_OUTPUT)
    proc = run_cli("plot", paths[0], "-o", paths[0].with_suffix(".png"), "--model", paths[1])
    assert proc.returncode != 0 and not paths[0].with_suffix(".png").exists()  # a demonstration is no model
