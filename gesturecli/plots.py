"""Figures in the style of the paper's Fig. 3 to 6, with matplotlib (headless).

Each function takes result objects from :mod:`gesturecli.evaluate` (never
files) and writes one figure to ``path``, PNG, SVG or PDF by its extension,
atomically (through :func:`gesturecli.storage.atomic_path`). matplotlib is
imported inside the functions, with the non-interactive Agg backend, so
importing this module costs nothing and no display is needed.

Units: the model's time variable is the step index 1..T ("time step"); the
latent coordinates ``A (theta - m)`` are in radians (A has orthonormal rows);
-L is in nats per datapoint.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gesturecli import fileio
from gesturecli.errors import DataError, OutputError, SettingError
from gesturecli.evaluate import PAPER_LABELS, ProtocolResult, ProtocolSummary
from gesturecli.model import GestureModel

#: File types the figures can be written as.
FIGURE_FORMATS = ("png", "svg", "pdf")
#: One colour per method, the same in every figure.
METHOD_COLOURS = {"batch": "tab:blue", "direct": "tab:orange", "generative": "tab:green"}
#: Spreads over gestures Fig. 4 and 5 can draw.
SPREADS = ("variance", "std")


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def figure_format(path: str | Path) -> str:
    """The figure type of an output path from its extension; OutputError if unsupported."""
    ext = Path(path).suffix.lower().lstrip(".")
    if ext not in FIGURE_FORMATS:
        raise OutputError(f"cannot write figure {path}: use a .png, .svg or .pdf file name")
    return ext


def _save(fig, path: str | Path) -> Path:
    """Write a figure atomically and close it."""
    import matplotlib

    from gesturecli import storage

    plt = _pyplot()
    fmt = figure_format(path)
    try:
        # SVG keeps its text as text (searchable, editable) rather than outlines.
        with storage.atomic_path(path) as tmp, matplotlib.rc_context({"svg.fonttype": "none"}):
            fig.savefig(tmp, format=fmt, dpi=120, bbox_inches="tight")
    finally:
        plt.close(fig)
    return Path(path)


def _method_label(method: str) -> str:
    return f"{method} ({PAPER_LABELS.get(method, method)})"


def covariance_ellipse(cov: np.ndarray, n_std: float = 1.0) -> tuple[float, float, float]:
    """Width, height and angle (degrees) of the ``n_std`` contour of a 2-D Gaussian.

    Parameters
    ----------
    cov : ndarray, shape (2, 2)
        Symmetric positive semi-definite.
    n_std : float
        Number of standard deviations along each principal axis.

    Returns
    -------
    width, height : float
        Full axis lengths ``2 n_std sqrt(lambda)`` along the first and second
        eigenvector.
    angle : float
        Angle of the first eigenvector from the x axis, degrees.
    """
    w, v = np.linalg.eigh(0.5 * (cov + cov.T))
    w = np.clip(w, 0.0, None)
    order = np.argsort(w)[::-1]
    w, v = w[order], v[:, order]
    angle = float(np.degrees(np.arctan2(v[1, 0], v[0, 0])))
    return 2.0 * n_std * float(np.sqrt(w[0])), 2.0 * n_std * float(np.sqrt(w[1])), angle


def _grid(plt, n_panels: int, ncols: int, panel_size=(3.6, 2.8), **kwargs):
    ncols = max(1, min(ncols, n_panels))
    nrows = int(np.ceil(n_panels / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(panel_size[0] * ncols, panel_size[1] * nrows),
                             squeeze=False, **kwargs)
    flat = axes.ravel()
    for ax in flat[n_panels:]:
        ax.set_visible(False)
    return fig, flat[:n_panels]


def plot_gmm_updates(
    result: ProtocolResult,
    path: str | Path,
    method: str = "direct",
    dim: int = 1,
    n_std: float = 1.0,
    ncols: int | None = None,
) -> Path:
    """Fig. 3 style: the GMM after each update over the data, one latent dimension against time.

    Panel k shows model k of ``method`` as the ellipses of the (time,
    latent ``dim``) blocks of its covariances, over demonstrations 1..k in
    model 1's latent space; the newest (k) in black, the earlier ones in grey.

    Parameters
    ----------
    result : ProtocolResult
    path : str or Path
    method : str
        One of ``result.methods``.
    dim : int
        Latent dimension to show, 1-based.
    n_std : float
        Ellipse size in standard deviations.
    ncols : int, optional
        Panels per row; default 2 for 4 models, else up to 3.
    """
    from matplotlib.colors import to_rgb
    from matplotlib.lines import Line2D
    from matplotlib.patches import Ellipse, Patch

    if method not in result.models:
        raise DataError(f"method {method!r} was not run (ran: {', '.join(result.methods)})")
    n_lat = result.latent_dims
    if not 1 <= dim <= n_lat:
        raise DataError(f"latent dimension {dim} out of range 1..{n_lat} for gesture '{result.gesture}'")
    plt = _pyplot()
    models = result.models[method]
    if ncols is None:
        ncols = len(models) if len(models) <= 3 else (2 if len(models) == 4 else 3)
    ncols = max(1, min(ncols, len(models)))
    fig, axes = _grid(plt, len(models), ncols, sharex=True, sharey=True)
    colour = METHOD_COLOURS.get(method, "tab:red")
    for k, (ax, model) in enumerate(zip(axes, models)):
        for j in range(k):
            x = result.data[j]
            ax.plot(x[:, 0], x[:, dim], ".", ms=2.5, color="0.65", zorder=1)
        x = result.data[k]
        ax.plot(x[:, 0], x[:, dim], ".", ms=3.5, color="black", zorder=3)
        gmm = model.gmm
        idx = [0, dim]
        for c in range(gmm.n_components):
            cov = gmm.covariances[c][np.ix_(idx, idx)]
            width, height, angle = covariance_ellipse(cov, n_std)
            centre = (gmm.means[c, 0], gmm.means[c, dim])
            ax.add_patch(Ellipse(centre, width, height, angle=angle, facecolor=colour, alpha=0.35,
                                 lw=0, zorder=2))
            ax.add_patch(Ellipse(centre, width, height, angle=angle, fill=False, edgecolor=colour,
                                 lw=1.3, zorder=4))
        ax.set_title(f"model {k + 1}: after demonstration {k + 1}", fontsize=10)
        ax.grid(alpha=0.3)
        if k + ncols >= len(models):  # nothing below: label the time axis
            ax.set_xlabel("time step")
            ax.xaxis.set_tick_params(labelbottom=True)
        if k % ncols == 0:
            ax.set_ylabel(f"latent dim {dim} [rad]")
    handles = [
        Line2D([], [], ls="", marker=".", color="0.65", label="earlier demonstrations"),
        Line2D([], [], ls="", marker=".", color="black", label="newest demonstration"),
        Patch(facecolor=(*to_rgb(colour), 0.35), edgecolor=colour, label=f"GMM components ({n_std:g} sd)"),
    ]
    fig.legend(handles=handles, loc="lower center", ncol=3, bbox_to_anchor=(0.5, -0.02), frameon=False)
    fig.suptitle(f"Gesture '{result.gesture}': {_method_label(method)} updates, "
                 f"latent dim {dim} against time", fontsize=12)
    fig.tight_layout(rect=(0, 0.05, 1, 0.96))
    return _save(fig, path)


def _spread(values_var: np.ndarray, spread: str) -> np.ndarray:
    if spread not in SPREADS:
        raise DataError(f"spread must be one of {', '.join(SPREADS)}, got {spread!r}")
    return values_var if spread == "variance" else np.sqrt(values_var)


def _spread_label(spread: str) -> str:
    return "variance over gestures (as in the paper)" if spread == "variance" else \
        "standard deviation over gestures"


def choose_yscale(values: np.ndarray, typical: np.ndarray, yscale: str = "auto") -> tuple[str, float]:
    """Linear or symmetric-log y axis for bars of -L, and the symlog linear range.

    -L of a model on data it has not seen can be tens of times larger than
    on its training data; on a linear axis those bars flatten all others.
    ``"auto"`` switches to ``symlog`` (linear within ``+-linthresh``,
    logarithmic beyond) when the largest magnitude in ``values`` exceeds ten
    times ``linthresh = max(1, max |typical|)``.

    Returns
    -------
    scale : {"linear", "symlog"}
    linthresh : float
    """
    if yscale not in ("auto", "linear", "symlog"):
        raise DataError(f"yscale must be auto, linear or symlog, got {yscale!r}")
    linthresh = max(1.0, float(np.max(np.abs(typical))))
    if yscale == "auto":
        yscale = "symlog" if float(np.max(np.abs(values))) > 10.0 * linthresh else "linear"
    return yscale, linthresh


#: Smallest gap, in decades, between a +-linthresh tick and the first power of ten beyond it on a
#: symmetric-log axis: closer labels print on top of each other (``5`` and ``10``).
MIN_TICK_DECADES = 0.5


def symlog_ticks(linthresh: float, top: float) -> list[float]:
    """Ticks of a symmetric-log axis: 0, +-linthresh (rounded) and +-powers of ten up to ``top``.

    A power of ten closer than :data:`MIN_TICK_DECADES` to the rounded
    ``linthresh`` is left out, so that no two labels collide.

    Parameters
    ----------
    linthresh : float
        Half-width of the linear range, > 0.
    top : float
        Largest magnitude to show.

    Returns
    -------
    list of float, sorted
    """
    step = float(f"{linthresh:.1g}")
    ticks = [0.0, step, -step]
    power = 10.0 ** np.ceil(np.log10(step * 10.0**MIN_TICK_DECADES))
    while power <= 1.5 * top:
        ticks += [power, -power]
        power *= 10.0
    return sorted(ticks)


def _symlog_axis(ax, linthresh: float, top: float) -> None:
    """Symmetric-log y axis with plain-number ticks from :func:`symlog_ticks`."""
    from matplotlib.ticker import FixedLocator, FuncFormatter

    ax.set_yscale("symlog", linthresh=linthresh, linscale=2.0)
    ax.yaxis.set_major_locator(FixedLocator(symlog_ticks(linthresh, top)))
    ax.yaxis.set_minor_locator(FixedLocator([]))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))


def plot_nll_matrix(summary: ProtocolSummary, path: str | Path, spread: str = "variance",
                    yscale: str = "auto") -> Path:
    """Fig. 4 style: -L of model k on demonstration j, mean over gestures, per method.

    One row of panels per method, one panel per model k; in each, a bar per
    demonstration j (dark: already observed by model k, light: not yet),
    with vertical lines of ± the variance over gestures (``spread="std"``
    for standard deviations). The y axis is shared; see
    :func:`choose_yscale` for ``yscale``.
    """
    from matplotlib.patches import Patch

    plt = _pyplot()
    n = summary.n_demonstrations
    methods = summary.methods
    fig, axes = plt.subplots(len(methods), n, figsize=(2.2 * n + 1.0, 2.4 * len(methods) + 0.8),
                             squeeze=False, sharex=True, sharey=True)
    x = np.arange(1, n + 1)
    tops = np.concatenate([np.abs(summary.mean(m)) + _spread(summary.variance(m), spread) for m in methods])
    scale, linthresh = choose_yscale(tops, np.concatenate([summary.final_mean(m) for m in methods]), yscale)
    for r, m in enumerate(methods):
        mean, err = summary.mean(m), _spread(summary.variance(m), spread)
        colour = METHOD_COLOURS.get(m, "tab:red")
        for k in range(n):
            ax = axes[r, k]
            observed = x <= k + 1
            ax.bar(x[observed], mean[k, observed], color=colour, edgecolor="black", lw=0.5)
            ax.bar(x[~observed], mean[k, ~observed], color=colour, alpha=0.35, edgecolor="black", lw=0.5)
            ax.errorbar(x, mean[k], yerr=err[k], fmt="none", ecolor="black", elinewidth=1, capsize=2)
            ax.axhline(0.0, color="black", lw=0.5)
            ax.set_xticks(x)
            ax.grid(axis="y", alpha=0.3)
            if scale == "symlog":
                _symlog_axis(ax, linthresh, float(np.max(tops)))
            if r == 0:
                ax.set_title(f"model {k + 1}", fontsize=10)
            if r == len(methods) - 1:
                ax.set_xlabel("data j")
            if k == 0:
                ax.set_ylabel(f"{_method_label(m)}\n-L [nats/point]")
    handles = [Patch(facecolor="0.3", label="data already observed"),
               Patch(facecolor="0.3", alpha=0.35, label="data not yet observed")]
    fig.legend(handles=handles, loc="lower center", ncol=2, bbox_to_anchor=(0.5, -0.01), frameon=False)
    g = len(summary.results)
    axis_note = f"; symmetric-log y axis, linear within ±{linthresh:.3g}" if scale == "symlog" else ""
    fig.suptitle(f"-L of model k on demonstration j: bars mean over {g} gesture{'s' if g > 1 else ''}, "
                 f"lines ± {_spread_label(spread)}{axis_note}", fontsize=12)
    fig.tight_layout(rect=(0, 0.04, 1, 0.96))
    return _save(fig, path)


def _grouped_bars(ax, values: dict[str, np.ndarray], errors: dict[str, np.ndarray] | None = None):
    methods = list(values)
    n = len(next(iter(values.values())))
    x = np.arange(1, n + 1)
    width = 0.8 / len(methods)
    for i, m in enumerate(methods):
        pos = x - 0.4 + width * (i + 0.5)
        ax.bar(pos, values[m], width, color=METHOD_COLOURS.get(m, "tab:red"), edgecolor="black", lw=0.5,
               label=PAPER_LABELS.get(m, m))
        if errors is not None:
            ax.errorbar(pos, values[m], yerr=errors[m], fmt="none", ecolor="black", elinewidth=1, capsize=2)
    ax.axhline(0.0, color="black", lw=0.5)
    ax.set_xticks(x)
    ax.grid(axis="y", alpha=0.3)


def plot_final_nll(summary: ProtocolSummary, path: str | Path, spread: str = "variance",
                   ncols: int = 4) -> Path:
    """Fig. 5 style: -L of the final models on each demonstration, per gesture and method.

    One panel per gesture with a group of bars (B, IA, IB) per
    demonstration; with several gestures a last panel shows the mean over
    gestures with lines of ± the variance (or standard deviation).
    """
    plt = _pyplot()
    gestures = summary.gestures
    several = len(gestures) > 1
    fig, axes = _grid(plt, len(gestures) + int(several), ncols, panel_size=(3.8, 3.0), sharey=True)
    for ax, g in zip(axes, gestures):
        r = summary.results[g]
        _grouped_bars(ax, {m: r.final(m) for m in summary.methods})
        ax.set_title(f"gesture '{g}'", fontsize=10)
    if several:
        ax = axes[-1]
        _grouped_bars(ax, {m: summary.final_mean(m) for m in summary.methods},
                      {m: _spread(summary.final_variance(m), spread) for m in summary.methods})
        ax.set_title(f"mean over {len(gestures)} gestures (± {spread})", fontsize=10)
    for ax in axes:
        ax.set_xlabel("data j")
        ax.set_ylabel("-L [nats/point]")
    handles, labels = axes[0].get_legend_handles_labels()
    labels = [_method_label(m) for m in summary.methods]
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), bbox_to_anchor=(0.5, -0.02),
               frameon=False)
    fig.suptitle(f"-L of the final models (model {summary.n_demonstrations}) on each demonstration",
                 fontsize=12)
    fig.tight_layout(rect=(0, 0.05, 1, 0.95))
    return _save(fig, path)


def plot_reproductions(
    models: dict[str, GestureModel],
    data: Sequence[np.ndarray],
    path: str | Path,
    title: str = "",
    covariance: str = "paper",
) -> Path:
    """Fig. 6 style: GMR reproduction (mean, ± 1 sd envelope) over the demonstrations.

    One row per latent dimension, one column per model (a method's final
    model, or a single model); the demonstrations in grey.

    Parameters
    ----------
    models : dict of label to GestureModel
        Method names as labels get the method's colour; same latent space.
    data : sequence of ndarray, each shape (T, D)
        Demonstrations as (time step, latent posture) datapoints.
    path : str or Path
    title : str
    covariance : {"paper", "exact"}
        GMR covariance (see :func:`gesturecli.gmr.gmr`).
    """
    from gesturecli.gmr import gmr

    plt = _pyplot()
    labels = list(models)
    n_lat = next(iter(models.values())).n_latent
    fig, axes = plt.subplots(n_lat, len(labels), figsize=(3.8 * len(labels) + 0.5, 2.3 * n_lat + 0.8),
                             squeeze=False, sharex=True, sharey="row")
    for c, label in enumerate(labels):
        model = models[label]
        t = model.time_steps
        reg = gmr(model.gmm, t, covariance=covariance)
        std = np.sqrt(np.clip(np.einsum("tii->ti", reg.covariance), 0.0, None))
        colour = METHOD_COLOURS.get(label, "tab:red")
        for i in range(n_lat):
            ax = axes[i, c]
            for j, x in enumerate(data):
                ax.plot(x[:, 0], x[:, i + 1], color="0.6", lw=0.8,
                        label="demonstrations" if j == 0 else None)
            ax.fill_between(t, reg.mean[:, i] - std[:, i], reg.mean[:, i] + std[:, i], color=colour,
                            alpha=0.3, lw=0, label="GMR ± 1 sd")
            ax.plot(t, reg.mean[:, i], color=colour, lw=2, label="GMR mean")
            ax.grid(alpha=0.3)
            if i == 0:
                ax.set_title(_method_label(label) if label in PAPER_LABELS else label, fontsize=10)
            if i == n_lat - 1:
                ax.set_xlabel("time step")
            if c == 0:
                ax.set_ylabel(f"latent dim {i + 1} [rad]")
    handles, names = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, names, loc="lower center", ncol=3, bbox_to_anchor=(0.5, -0.01), frameon=False)
    if title:
        fig.suptitle(title, fontsize=12)
    fig.tight_layout(rect=(0, 0.04, 1, 0.96 if title else 1))
    return _save(fig, path)


def plot_over_gestures(summary: ProtocolSummary, folder: str | Path, fmt: str = "png",
                       spread: str = "variance") -> list[Path]:
    """The figures over all the gestures of a protocol run: ``fig4.<fmt>`` and ``fig5.<fmt>``.

    They need only the -L tables, so merged results (``evaluate merge``) draw them too.

    Returns
    -------
    list of Path
        The files written.
    """
    folder = Path(folder)
    return [plot_nll_matrix(summary, folder / f"fig4.{fmt}", spread=spread),
            plot_final_nll(summary, folder / f"fig5.{fmt}", spread=spread)]


def plot_protocol(
    summary: ProtocolSummary,
    folder: str | Path,
    fmt: str = "png",
    fig3_method: str = "direct",
    dim: int = 1,
    spread: str = "variance",
) -> list[Path]:
    """Every figure of a protocol run into ``folder``.

    Writes ``fig3-<gesture>.<fmt>`` (GMM after each update of
    ``fig3_method``), ``fig4.<fmt>``, ``fig5.<fmt>`` and
    ``fig6-<gesture>.<fmt>`` (final models' GMR per method).

    Returns
    -------
    list of Path
        The files written.
    """
    if fmt not in FIGURE_FORMATS:
        raise OutputError(f"figure format must be one of {', '.join(FIGURE_FORMATS)}, got {fmt!r}")
    if fig3_method not in summary.methods:
        raise SettingError("fig3_method", fig3_method, f"was not run (ran: {', '.join(summary.methods)})")
    folder = Path(folder)
    written = []
    for g, r in summary.results.items():
        name = fileio.safe_name(g)
        written.append(plot_gmm_updates(r, folder / f"fig3-{name}.{fmt}", method=fig3_method,
                                        dim=min(dim, r.latent_dims)))
    written += plot_over_gestures(summary, folder, fmt=fmt, spread=spread)
    for g, r in summary.results.items():
        finals = {m: r.models[m][-1] for m in summary.methods}
        written.append(plot_reproductions(
            finals, r.data, folder / f"fig6-{fileio.safe_name(g)}.{fmt}",
            title=f"Gesture '{g}': GMR of the final models (model {r.n_demonstrations}) in the latent space"))
    return written


#: Joint-angle panels of :func:`plot_joint_angles` side by side from this many joints on.
TWO_COLUMNS_FROM = 7
#: The GMR band of :func:`plot_joint_angles`: mean +- this many standard deviations (95%).
BAND_STD = 1.96


def plotted_joints(demos: Sequence, joints: Sequence[str] | None = None) -> list[str]:
    """The joints :func:`plot_joint_angles` draws: ``joints``, else those any demonstration recorded.

    Raises
    ------
    DataError
        A joint no demonstration recorded, naming the ones they have.
    """
    some = {n for d in demos for n, r in zip(d.joint_names, d.recorded) if r}
    recorded = [n for n in dict.fromkeys(n for d in demos for n in d.joint_names) if n in some]
    if not joints:
        if not recorded:
            raise DataError("the demonstrations record no joint")
        return recorded
    missing = [j for j in joints if j not in recorded]
    if missing:
        raise DataError(f"--joints {','.join(missing)}: not recorded by any demonstration (they have "
                        f"{', '.join(recorded[:20])}{' ...' if len(recorded) > 20 else ''})")
    return list(dict.fromkeys(joints))


def plot_joint_angles(demos: Sequence, path: str | Path, joints: Sequence[str] | None = None,
                      labels: Sequence[str] | None = None, trajectory=None, title: str = "") -> Path:
    """The joint angles of demonstrations over time, one panel per joint, in degrees.

    Each demonstration is one line in every panel of a joint it recorded (its time in seconds,
    angles ``degrees(radians)``); with ``trajectory`` (a model's GMR reproduction,
    :func:`gesturecli.model.reproduce`), its mean in black and the band mean +- 1.96 sd of the
    joint's variance ``(A^T Sigma_ss A)_jj`` (eq. 5, 6) in grey, for the joints the model has.

    Parameters
    ----------
    demos : sequence of Demonstration
        Time (T,) in seconds, angles (T, n_joints) in radians.
    path : str or Path
        ``.png``, ``.svg`` or ``.pdf``.
    joints : sequence of str, optional
        Joints to draw (:func:`plotted_joints`); default every recorded one.
    labels : sequence of str, optional
        One legend label per demonstration (default ``demo 1``, ...).
    trajectory : Trajectory, optional
        Time (n,) in seconds, angles (n, J) and angle_covariances (n, J, J).
    title : str

    Returns
    -------
    Path
    """
    figure_format(path)
    names = plotted_joints(demos, joints)
    labels = list(labels) if labels is not None else [f"demo {k + 1}" for k in range(len(demos))]
    plt = _pyplot()
    ncols = 1 if len(names) < TWO_COLUMNS_FROM else 2
    fig, axes = _grid(plt, len(names), ncols, panel_size=(6.0, 1.9), sharex=True)
    for ax in fig.axes[len(names):]:  # one panel per joint: the grid's spare cell goes
        fig.delaxes(ax)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, joint in zip(axes, names):
        if trajectory is not None and joint in trajectory.joint_names:
            k = list(trajectory.joint_names).index(joint)
            mean = np.degrees(trajectory.angles[:, k])
            half = BAND_STD * np.degrees(np.sqrt(np.clip(trajectory.angle_covariances[:, k, k], 0.0, None)))
            ax.fill_between(trajectory.time, mean - half, mean + half, color="0.75", lw=0,
                            label=f"GMR ± {BAND_STD:g} sd")
            ax.plot(trajectory.time, mean, color="black", lw=2, label="GMR mean")
        for n, (demo, label) in enumerate(zip(demos, labels)):
            if joint in demo.joint_names and demo.recorded[demo.joint_names.index(joint)]:
                values = np.degrees(demo.angles[:, demo.joint_names.index(joint)])
                ax.plot(demo.time, values, color=colours[n % len(colours)], lw=1.2, label=label)
        ax.set_ylabel(f"{joint} [deg]", fontsize=9)
        ax.grid(alpha=0.3)
    for ax in axes[-ncols:]:
        ax.set_xlabel("time [s]")
        ax.xaxis.set_tick_params(labelbottom=True)
    handles: dict = {}
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lab, h)
    fig.legend(list(handles.values()), list(handles), loc="lower center", ncol=min(4, len(handles)),
               bbox_to_anchor=(0.5, -0.01), frameon=False, fontsize=9)
    if title:
        fig.suptitle(title, fontsize=11)
    rows = int(np.ceil(len(names) / ncols))
    fig.tight_layout(rect=(0, 0.35 / (1.9 * rows + 0.5), 1, 0.97 if title else 1))
    return _save(fig, path)
