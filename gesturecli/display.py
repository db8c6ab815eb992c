"""The command line's output layer: tables, JSON, summaries for people and a progress bar.

A :class:`Table` is a title, column names and rows of plain cells (str, int, float, bool or
None); :func:`render` writes tables as terminal text (rich), CSV or Markdown, or their JSON
document (:func:`to_json`, the one JSON writer). Floats keep full precision in CSV and JSON (they
parse back to the same value) and three decimals for people (terminal and Markdown). The
summaries of ``info``, ``classify``, ``robot`` and ``skeleton``, the tables of ``evaluate``
(:func:`evaluation_table`, :func:`protocol_tables`) and :class:`Progress`, the progress bar of
every long command, live here too. Only formatting: the library computes, the command line writes
the text (:func:`gesturecli.fileio.write_text`). rich is imported on first use.
"""

from __future__ import annotations

import io
import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from gesturecli.model import GestureModel

# ----------------------------------------------------------------------------- tables

#: Output formats of the evaluation commands.
FORMATS = ("table", "csv", "json", "markdown")

Cell = Any  # str | int | float | bool | None


@dataclass
class Table:
    """A titled table of plain cells.

    Attributes
    ----------
    title : str
    columns : list of str
    rows : list of list
        Each row has ``len(columns)`` cells.
    note : str
        A line printed under the table (units, conventions), may be empty.
    align : str
        One letter per column, ``l`` (left) or ``r`` (right); default (empty) the first column
        left and the others right.
    """

    title: str
    columns: list[str]
    rows: list[list[Cell]] = field(default_factory=list)
    note: str = ""
    align: str = ""

    def __post_init__(self) -> None:
        for i, row in enumerate(self.rows):
            if len(row) != len(self.columns):
                raise ValueError(f"row {i} of table {self.title!r} has {len(row)} cells "
                                 f"for {len(self.columns)} columns")
        if self.align and (len(self.align) != len(self.columns) or set(self.align) - {"l", "r"}):
            raise ValueError(f"align of table {self.title!r} must give l or r for each of its "
                             f"{len(self.columns)} columns, got {self.align!r}")

    def alignment(self) -> str:
        """``align``, or its default: the first column left, the others right."""
        return self.align or "l" + "r" * (len(self.columns) - 1)


def human_cell(value: Cell, decimals: int = 3) -> str:
    """A cell as people read it: floats to ``decimals`` places, booleans yes/no, None as '-'."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else f"{value:.{decimals}f}"
    return str(value)


def machine_cell(value: Cell) -> str:
    """A cell for CSV: floats in full precision (``repr``), booleans true/false, None empty."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def to_csv(table: Table) -> str:
    """One table as CSV text: a header line then one line per row (no title)."""
    import csv

    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(table.columns)
    for row in table.rows:
        writer.writerow([machine_cell(v) for v in row])
    return buf.getvalue()


def _md_escape(text: str) -> str:
    return text.replace("|", "\\|")


def to_markdown(tables: list[Table], decimals: int = 3) -> str:
    """Tables as GitHub-flavoured Markdown, each under a ``###`` heading."""
    out = []
    for t in tables:
        out.append(f"### {t.title}\n")
        out.append("| " + " | ".join(_md_escape(c) for c in t.columns) + " |")
        out.append("|" + "|".join("---" if a == "l" else "---:" for a in t.alignment()) + "|")
        for row in t.rows:
            out.append("| " + " | ".join(_md_escape(human_cell(v, decimals)) for v in row) + " |")
        if t.note:
            out.append(f"\n{t.note}")
        out.append("")
    return "\n".join(out)


def to_text(tables: list[Table], decimals: int = 3) -> str:
    """Tables drawn with rich for a terminal, as plain text (no colour codes)."""
    from rich.console import Console
    from rich.markup import escape

    buf = io.StringIO()
    con = Console(file=buf, width=1000, no_color=True, highlight=False, soft_wrap=False,
                  color_system=None)
    for t in tables:
        con.print(escape(t.title.translate(_PLAIN)))  # above the table, not wrapped to its width
        con.print(_rich_table(t, decimals, title=False))
        if t.note:
            con.print(escape(t.note.translate(_PLAIN)))
        con.print()
    return "\n".join(line.rstrip() for line in buf.getvalue().splitlines()) + "\n"


def _rich_table(t: Table, decimals: int = 3, title: bool = True):
    """``t`` as a rich table, its title (if ``title``) above it on the left."""
    from rich.markup import escape
    from rich.table import Table as RichTable

    rt = RichTable(title=escape(t.title.translate(_PLAIN)) if title and t.title else None, title_justify="left")
    for c, a in zip(t.columns, t.alignment()):
        rt.add_column(escape(c.translate(_PLAIN)), justify="left" if a == "l" else "right")
    for row in t.rows:  # a name from a file may hold terminal escapes: never printed raw
        rt.add_row(*(escape(human_cell(v, decimals).translate(_PLAIN)) for v in row))
    return rt


#: Control characters shown as "?" (line breaks and tabs as a space) in plain text, as rich does.
_PLAIN = {**{c: "?" for c in range(32)}, 9: " ", 10: " ", 13: " ", 127: "?"}


def to_plain(tables: list[Table], decimals: int = 3) -> str:
    """Tables as plain text: the title, then the header and rows in columns two spaces apart.

    No box drawing, no colour and no cell cut short, however wide: what the short commands
    print when standard output is not a terminal (:func:`print_blocks`), for files, pipes and
    ``grep``. Control characters in cells show as ``?``, line breaks and tabs as spaces.
    """
    out = []
    for t in tables:
        if t.title:
            out.append(t.title.translate(_PLAIN))
        cells = [[c.translate(_PLAIN) for c in t.columns]]
        cells += [[human_cell(v, decimals).translate(_PLAIN) for v in row] for row in t.rows]
        widths = [max(len(r[j]) for r in cells) for j in range(len(t.columns))]
        for r in cells:
            line = "  ".join(c.ljust(w) if a == "l" else c.rjust(w)
                             for c, w, a in zip(r, widths, t.alignment()))
            out.append(line.rstrip())
        if t.note:
            out.append(t.note.translate(_PLAIN))
    return "\n".join(out) + "\n" if out else ""


def print_blocks(blocks: list[str | Table]) -> None:
    """Print lines and tables on standard output, for people.

    At a terminal rich draws the tables (boxes, widths fitted to the window); otherwise (a pipe,
    a file, a Makefile's log) they are :func:`to_plain` text, never cut short, and rich is not
    imported, which keeps the short commands' start-up low (docs/cli.md#output).
    """
    import sys

    if not sys.stdout.isatty():
        sys.stdout.write("".join(to_plain([b]) if isinstance(b, Table) else b.translate(_PLAIN) + "\n"
                                 for b in blocks))
        return
    from rich.text import Text

    con = console()
    for b in blocks:
        con.print(_rich_table(b) if isinstance(b, Table) else Text(b.translate(_PLAIN)),
                  soft_wrap=not isinstance(b, Table))


def to_json(data: Any, default: Callable | None = None) -> str:
    """Strict JSON text of plain data (``null`` for NaN and infinities), indented, final newline."""
    import json

    return json.dumps(json_safe(data), indent=2, allow_nan=False, default=default) + "\n"


def json_safe(data):
    """``data`` with every NaN or infinite float replaced by None, so it is strict JSON (``null``)."""
    if isinstance(data, float):
        return data if math.isfinite(data) else None
    if isinstance(data, dict):
        return {k: json_safe(v) for k, v in data.items()}
    if isinstance(data, (list, tuple)):
        return [json_safe(v) for v in data]
    if hasattr(data, "tolist") and hasattr(data, "dtype"):  # numpy scalars and arrays
        return json_safe(data.tolist())
    return data


def render(tables: list[Table], fmt: str, *, data: Any = None, csv_table: Table | None = None) -> str:
    """Text of the results in one of :data:`FORMATS`.

    Parameters
    ----------
    tables : list of Table
        What ``table`` and ``markdown`` show.
    fmt : {"table", "csv", "json", "markdown"}
    data : any
        The JSON document (plain types), for ``json``.
    csv_table : Table, optional
        The one table ``csv`` writes; default the first of ``tables``.
    """
    if fmt == "table":
        return to_text(tables)
    if fmt == "markdown":
        return to_markdown(tables)
    if fmt == "csv":
        return to_csv(csv_table if csv_table is not None else tables[0])
    if fmt == "json":
        return to_json(data)
    raise ValueError(f"unknown format {fmt!r}, expected one of {', '.join(FORMATS)}")


def console(stderr: bool = False):
    """A rich console (imported on demand)."""
    from rich.console import Console

    return Console(stderr=stderr, highlight=False, soft_wrap=False)


# ----------------------------------------------------------------------------- progress


class Progress:
    """A progress bar on stderr, drawn only for people (not when quiet or stderr is no terminal).

    The long commands' library functions report progress as ``progress(done, total, what)``
    (:data:`gesturecli.defaults.ProgressCallback`): :meth:`report`. The bar appears at the first
    report and goes when the command ends (:func:`progress`).

    Parameters
    ----------
    quiet : bool
    total : int, optional
        Number of steps, when known before the first report.
    label : str, optional
        A fixed description; default the name of the last step.
    remaining : bool
        Show the estimated time left instead of the time elapsed.
    """

    def __init__(self, quiet: bool, total: int | None = None, label: str = "", remaining: bool = False):
        import sys

        self.shown = not quiet and sys.stderr.isatty()
        self._total, self._label, self._remaining = total, label, remaining
        self._bar = self._task = None

    def _start(self, total: int | None) -> None:
        from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn, TimeRemainingColumn
        from rich.progress import Progress as RichProgress

        clock = TimeRemainingColumn() if self._remaining else TimeElapsedColumn()
        self._bar = RichProgress(TextColumn(self._label or "{task.description}"), BarColumn(),
                                 MofNCompleteColumn(), clock, console=console(stderr=True), transient=True)
        self._task = self._bar.add_task(self._label or "", total=total)
        self._bar.start()

    def report(self, done: int, total: int, what: str = "") -> None:
        """``done`` of ``total`` steps are done, the last one ``what`` (shown unless the bar has a
        fixed label): :data:`gesturecli.defaults.ProgressCallback`."""
        if not self.shown:
            return
        if self._bar is None:
            self._start(total)
        self._bar.update(self._task, completed=done, total=total, description=what)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = None


@contextmanager
def progress(quiet: bool, total: int | None = None, label: str = "", remaining: bool = False) -> Iterator[Progress]:
    """A :class:`Progress` for the ``with`` block, removed at its end (even on an error)."""
    bar = Progress(quiet, total, label, remaining)
    if bar.shown and total is not None:
        bar._start(total)
    try:
        yield bar
    finally:
        bar.close()


# ----------------------------------------------------------------------------- evaluation tables


def evaluation_table(result) -> Table:
    """A :class:`gesturecli.evaluate.ModelEvaluation` as a table: a row per demonstration, then the mean."""
    rows = [[s.name, s.log_likelihood, -s.log_likelihood, s.recognised] for s in result.scores]
    rows.append(["mean", result.mean_log_likelihood, -result.mean_log_likelihood, None])
    from gesturecli.recognition import describe_thresholds

    return Table(
        title=f"L (eq. 3) under the model of '{result.gesture or 'unnamed'}'",
        columns=["demonstration", "L", "-L", "recognised"],
        rows=rows,
        note=f"L in nats per datapoint (higher is better); recognised: {describe_thresholds(result.threshold)}",
    )


def _paper_label(method: str) -> str:
    from gesturecli.evaluate import PAPER_LABELS

    return PAPER_LABELS[method]


def protocol_long_table(summary) -> Table:
    """Every -L in one tidy table (the CSV output): one row per gesture, method, model and data."""
    rows = []
    for g, r in summary.results.items():
        for m in summary.methods:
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


def protocol_tables(summary) -> list[Table]:
    """The human tables of a :class:`gesturecli.evaluate.ProtocolSummary`: Table 1, the -L
    matrices of every gesture and method, their means and variances over gestures (Fig. 4), the
    final models (Fig. 5) and the timings."""
    several = len(summary.results) > 1
    return [_table1(summary), *_nll_tables(summary), *(_spread_tables(summary) if several else []),
            _final_table(summary), _timings_table(summary)]


def _data_columns(n: int) -> list[str]:
    return [f"data {j + 1}" for j in range(n)]


def _table1(summary) -> Table:
    return Table(
        title="Table 1: latent dimension and number of components, chosen on the first "
              "demonstration",
        columns=["gesture", "demonstrations", "latent dims (D-1)", "retained variance [%]", "K"],
        rows=[[g, r.n_demonstrations, r.latent_dims,
               100.0 * r.retained_variance, r.n_components]
              for g, r in summary.results.items()],
    )


def _nll_tables(summary) -> list[Table]:
    """-L of model k on demonstration j, per gesture and method."""
    n = summary.n_demonstrations
    out = []
    for g, r in summary.results.items():
        for m in summary.methods:
            rows = [[f"model {k + 1}", *map(float, r.nll[m][k]), r.recognised[m][k],
                     float(r.seconds[m][k])] for k in range(n)]
            out.append(Table(
                title=f"-L of model k (rows) on demonstration j (columns): gesture '{g}', "
                      f"{m} ({_paper_label(m)})",
                columns=["", *_data_columns(n), "new demo recognised", "time [s]"],
                rows=rows,
                note="-L in nats per datapoint, lower is better; model k has seen data 1..k; "
                     "'new demo recognised': model k-1 recognised demonstration k before the "
                     "(forced) update",
            ))
    return out


def _spread_tables(summary) -> list[Table]:
    """Mean and variance of -L over gestures, per method (Fig. 4)."""
    n, g = summary.n_demonstrations, len(summary.results)
    out = []
    for m in summary.methods:
        mean, var = summary.mean(m), summary.variance(m)
        out.append(Table(
            title=f"mean -L over {g} gestures (Fig. 4): {m} ({_paper_label(m)})",
            columns=["", *_data_columns(n)],
            rows=[[f"model {k + 1}", *map(float, mean[k])] for k in range(n)],
        ))
        out.append(Table(
            title=f"variance of -L over {g} gestures (Fig. 4): {m} "
                  f"({_paper_label(m)})",
            columns=["", *_data_columns(n)],
            rows=[[f"model {k + 1}", *map(float, var[k])] for k in range(n)],
        ))
    return out


def _final_table(summary) -> Table:
    """-L of the final models, per gesture and method, then over gestures (Fig. 5)."""
    n = summary.n_demonstrations
    rows = []
    for g, r in summary.results.items():
        for m in summary.methods:
            f = r.final(m)
            rows.append([g, _paper_label(m), *map(float, f), float(np.mean(f))])
    if len(summary.results) > 1:
        for m in summary.methods:
            f = summary.final_mean(m)
            rows.append(["mean over gestures", _paper_label(m), *map(float, f), float(np.mean(f))])
        for m in summary.methods:
            v = summary.final_variance(m)
            rows.append(["variance over gestures", _paper_label(m), *map(float, v), None])
    return Table(
        title=f"-L of the final models (model {n}) on each demonstration (Fig. 5)",
        columns=["gesture", "method", *_data_columns(n), "mean"],
        rows=rows,
        note="B batch, IA direct update, IB generative; -L in nats per datapoint",
    )


def _timings_table(summary) -> Table:
    timings = summary.timings()
    batch_update = timings.get("batch", {}).get("update_seconds")
    return Table(
        title="timings (wall clock, summed over gestures)",
        columns=["method", "model 1 fits [s]", "updates [s]", "per update [ms]",
                 "batch time / method time"],
        rows=[[m, t["model1_seconds"], t["update_seconds"], 1000.0 * t["seconds_per_update"],
               (batch_update / t["update_seconds"]) if batch_update and t["update_seconds"] > 0
               else None]
              for m, t in timings.items()],
        note=f"{timings[summary.methods[0]]['n_updates']} updates per method; batch retrains on "
             "all k demonstrations at each step",
    )


# ----------------------------------------------------------------------------- summaries


def model_summary(model: GestureModel, path: str = "") -> dict[str, Any]:
    """A JSON-ready summary of a model (what ``gesturecli info --json`` prints)."""
    from gesturecli.recognition import recognition_threshold, thresholds_dict

    lat = model.latent
    total = float(np.sum(lat.eigenvalues))
    out: dict[str, Any] = {
        "path": path,
        "gesture": model.gesture,
        "joints": list(model.joint_names),
        "n_joints": len(model.joint_names),
        "units": "rad",
        "steps": model.steps,
        "time_variable": "step index 1..T",
        "mean_duration_s": model.mean_duration,
        "latent_dims": lat.n_latent,
        "retained_variance": lat.retained_variance,
        "variance_threshold": None if np.isnan(lat.variance_threshold) else lat.variance_threshold,
        "residual_variance": None if np.isnan(lat.residual_variance) else lat.residual_variance,
        "alignment": model.alignment,
        "explained_variance_ratio": [float(v / total) for v in lat.eigenvalues] if total > 0 else [],
        "n_components": model.n_components,
        "n_points": model.n_points,
        "n_demonstrations": model.n_demonstrations,
        "alpha": model.alpha,
        **{f"recognition_{k}": v for k, v in thresholds_dict(recognition_threshold(model)).items()},
        "reference_log_likelihoods": list(model.reference_log_likelihoods),
        "gmm": {
            "priors": model.gmm.priors.tolist(),
            "cumulated_posteriors": model.gmm.cumulated_posteriors.tolist(),
            "means": model.gmm.means.tolist(),
        },
        "bic": None if model.bic is None else _bic_summary(model.bic),
        "history": [_history_entry(e) for e in model.history],
        "settings": {"reg_covar": np.asarray(model.reg_covar).tolist(),
                     "reg_fraction": _finite_or_none(model.reg_fraction), "tol": model.tol,
                     "max_iter": model.max_iter, "seed": model.seed, "n_init": model.n_init},
    }
    return out


def _history_entry(e) -> dict[str, Any]:
    """One entry of a model's history, for :func:`model_summary`."""
    return {
        "timestamp": e.timestamp,
        "method": e.method,
        "source": e.source,
        "sha256": e.sha256,
        "n_points_added": e.n_points_added,
        "n_points": e.n_points,
        "n_demonstrations": e.n_demonstrations,
        "log_likelihood": e.log_likelihood,
        "log_likelihood_before": e.log_likelihood_before,
        "version": e.version,
        "n_components": e.n_components or None,
        "growth": e.growth or None,
    }


def _bic_summary(bic) -> dict[str, Any]:
    """A model's BIC table, for :func:`model_summary`."""
    return {
        "k": list(bic.ks),
        "bic": list(bic.bics),
        "log_likelihood": list(bic.log_likelihoods),
        "chosen": bic.chosen,
        "at_edge": bic.at_edge,
        "skipped": {str(k): v for k, v in bic.skipped.items()},
    }


def _finite_or_none(value: float) -> float | None:
    """A float for JSON, None where it is NaN (not recorded)."""
    return None if not np.isfinite(value) else float(value)


def _rule(s: dict[str, Any]) -> str:
    """The recognition rule of a :func:`model_summary`, in words."""
    from gesturecli.recognition import Thresholds, describe_thresholds

    r = s["recognition_residual_threshold"]
    return describe_thresholds(Thresholds(s["recognition_threshold"], -np.inf if r is None else r))


def print_model_info(model: GestureModel, path: str) -> None:
    """Print the human summary of ``gesturecli info`` (:func:`model_info_blocks`)."""
    print_blocks(model_info_blocks(model, path))


def model_info_blocks(model: GestureModel, path: str) -> list[str | Table]:
    """The lines and tables of ``gesturecli info``: settings, components, BIC, history."""
    s = model_summary(model, path)
    thr = "fixed" if s["variance_threshold"] is None else f"threshold {s['variance_threshold']:.2f}"
    reg = ", ".join(f"{v:.3g}" for v in np.asarray(model.reg_covar))
    how = "absolute" if not np.isfinite(model.reg_fraction) else \
        f"{model.reg_fraction:g} x variance of the first training data"
    blocks: list[str | Table] = [
        f"{path}  gesture: {model.gesture or '(unnamed)'}",
        f"  joints          {s['n_joints']} (rad): {', '.join(model.joint_names)}",
        f"  time            T = {model.steps} steps, mean duration {model.mean_duration:.3f} s; "
        f"time alignment {model.alignment}",
        f"  latent space    {s['latent_dims']} dims, {100 * s['retained_variance']:.2f}% "
        f"of the posture variance ({thr})" + ("" if s["residual_variance"] is None else
                                              f"; residual variance {s['residual_variance']:.4g} (PPCA)"),
        f"  GMM             K = {model.n_components} components over D = {model.gmm.n_dims} "
        "(time + latent)",
        f"  regulariser     diag [{reg}] ({how}); {model.n_init} k-means start(s)",
        f"  data learned    N = {model.n_points} points from {model.n_demonstrations} "
        f"demonstration(s); next generative alpha = {model.alpha / (model.alpha + 1):.4f}",
        f"  recognition     {_rule(s)} ("
        + (f"training data mean L = {np.mean(model.reference_log_likelihoods):.3f})"
           if model.reference_log_likelihoods else "no training data L recorded)"),
        Table("components", ["k", "prior", "E_k", "mean time (step)"], align="rrrr", rows=[
            [str(k + 1), f"{model.gmm.priors[k]:.4f}", f"{model.gmm.cumulated_posteriors[k]:.2f}",
             f"{model.gmm.means[k, 0]:.2f}"] for k in range(model.n_components)]),
    ]
    if model.bic is not None:
        blocks += _bic_blocks(model.bic)
    blocks.append(Table(
        "history", ["#", "when (UTC)", "method", "points +", "N", "demos", "K", "L before", "L new", "source"],
        align="rrlrrrrrrl", rows=[
            [str(i), e.timestamp, e.method, str(e.n_points_added), str(e.n_points), str(e.n_demonstrations),
             str(e.n_components) if e.n_components else "-",
             "-" if e.log_likelihood_before is None else f"{e.log_likelihood_before:.3f}",
             f"{e.log_likelihood:.3f}", e.source] for i, e in enumerate(model.history, start=1)]))
    return blocks


def _bic_blocks(bic) -> list[str | Table]:
    """``info``'s BIC table (K, BIC, L, the chosen and skipped K) and its warnings."""
    rows = [[str(k), f"{b:.2f}", f"{ll:.4f}", "<- chosen" if k == bic.chosen else ""]
            for k, b, ll in zip(bic.ks, bic.bics, bic.log_likelihoods)]
    rows += [[str(k), "-", "-", "skipped"] for k in sorted(bic.skipped)]
    blocks: list[str | Table] = [Table("BIC (lower is better)", ["K", "BIC", "L (eq. 3)", ""],
                                       align="rrrr", rows=rows)]
    if bic.at_edge:
        blocks.append(f"  warning: BIC is lowest at the largest K tried (K = {bic.chosen}): "
                      "the curve is still falling, K is a lower bound")
    if bic.skipped:
        k0 = min(bic.skipped)
        blocks.append(f"  skipped K = {k0}: {bic.skipped[k0]}")
    return blocks


def scores_summary(demo: str, scores, gestures: dict[str, str]) -> dict[str, Any]:
    """A JSON-ready view of ``classify``'s scores (:func:`gesturecli.incremental.classify`), best first."""
    best = scores[0]
    return {
        "demonstration": demo,
        "best": best.name if best.recognised else None,
        "best_gesture": gestures[best.name] if best.recognised else None,
        "scores": [
            {"model": s.name, "gesture": gestures[s.name], "log_likelihood": s.log_likelihood,
             "threshold": s.threshold, "margin": s.margin, "recognised": s.recognised}
            for s in scores
        ],
    }


def print_scores(demo: str, scores, gestures: dict[str, str]) -> None:
    """Print ``classify``'s table: rank, model, gesture, L, threshold, margin, recognised."""
    print_blocks([Table(
        demo, ["rank", "model", "gesture", "L (eq. 3)", "threshold", "margin", "recognised"],
        align="rllrrrr", rows=[
            [str(i), s.name, gestures[s.name], f"{s.log_likelihood:.3f}", f"{s.threshold:.3f}",
             f"{s.margin:+.3f}", "yes" if s.recognised else "no"] for i, s in enumerate(scores, start=1)])])


def segmentation_summary(take: str, seg, time, files: list[str]) -> dict[str, Any]:
    """``segment --json``: the method, its confidence and figures, each repetition's file, span and confidence."""
    return {"take": take, "method": seg.method, "confidence": seg.confidence, "detail": dict(seg.detail),
            "repetitions": [{"file": f, "start_s": float(time[r.start]), "end_s": float(time[r.end]),
                             "start_frame": r.start, "end_frame": r.end, "confidence": r.confidence}
                            for f, r in zip(files, seg.repetitions)]}


def print_segmentation(summary: dict[str, Any]) -> None:
    """Print ``segment``'s table: each repetition's file, start, end, duration and confidence."""
    detail = ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in summary["detail"].items())
    print_blocks([Table(
        f"{summary['take']}: {len(summary['repetitions'])} repetition(s) by {summary['method']} "
        f"(confidence {summary['confidence']:.2f}; {detail})",
        ["#", "file", "start (s)", "end (s)", "duration (s)", "confidence"], align="rlrrrr", rows=[
            [str(i), r["file"], f"{r['start_s']:.3f}", f"{r['end_s']:.3f}", f"{r['end_s'] - r['start_s']:.3f}",
             f"{r['confidence']:.2f}"] for i, r in enumerate(summary["repetitions"], start=1)])])


def detections_summary(recording: str, duration: float, detections, n_models: int, windows: int) -> dict[str, Any]:
    """``spot --json``: the recording, what was scored, and each detection (time order)."""
    return {"recording": recording, "duration_s": duration, "models": n_models, "windows": windows,
            "detections": [{"start_s": d.start_s, "end_s": d.end_s, "gesture": d.gesture, "model": d.name,
                            "log_likelihood": d.log_likelihood, "threshold": d.threshold, "margin": d.margin,
                            "start_frame": d.start, "end_frame": d.end} for d in detections]}


def print_detections(summary: dict[str, Any]) -> None:
    """Print ``spot``'s table: start, end, gesture, L, margin, model, one row per detection."""
    print_blocks([Table(
        f"{summary['recording']}: {len(summary['detections'])} gesture(s) found",
        ["start (s)", "end (s)", "gesture", "L (eq. 3)", "margin", "model"], align="rrlrrl", rows=[
            [f"{d['start_s']:.3f}", f"{d['end_s']:.3f}", d["gesture"], f"{d['log_likelihood']:.3f}",
             f"{d['margin']:+.3f}", d["model"]] for d in summary["detections"]])])


def inspect_tables(report: dict) -> list[Table]:
    """The human tables of one ``gesturecli inspect`` report (:func:`gesturecli.ingest.inspect.inspect_file`)."""
    title = f"{report['path']} ({report['format']})"
    if "topics" in report:
        return [Table(title=title, columns=["topic", "type", "messages", "rate (Hz)", "duration (s)", "ingest"],
                      rows=[[t["topic"], t["type"], t["count"], t["rate_hz"], t["duration_s"], t["ingest"]]
                            for t in report["topics"]])]
    if "sensors" in report:
        rows = [[s["sensor"], s["body"]] for s in report["sensors"]]
        return [Table(title=title, columns=["sensor", "body"], rows=rows,
                      note=f"trial prefix: {report['trial_prefix'] or '(none)'}")]
    cols = report["columns"]
    note = [f"cannot be ingested: {report['error']}"] if "error" in report else []
    note += [f"calibration: {report['calibration']}"] if report["calibration"] else []
    if cols:
        note.append(f"columns ({len(cols)}): " + ", ".join(cols[:12]) + (" ..." if len(cols) > 12 else ""))
    note += [f"warning: {w}" for w in report["warnings"]]
    return [Table(title=title, columns=["stream", "samples", "rate (Hz)", "duration (s)", "time"],
                  rows=[[s["name"], s["samples"], s["rate_hz"], s["duration_s"], s["time_source"]]
                        for s in report["streams"]], note="\n".join(note))]


def skeleton_lines(skel) -> list[str]:
    """``gesturecli skeleton``'s text: segments, sensor mapping, how each joint becomes robot joints."""
    lines = [f"skeleton {skel.name} ({skel.source}): {skel.description}",
             f"calibration heading: {skel.heading}",
             "joints (robot joint = sign x Cardan angle + offset):"]
    for j in skel.joints:
        kept = ", ".join(f"{d.axis} -> {d.robot_joint} ({d.sign:+.0f}"
                         + (f", {math.degrees(d.offset):+g} deg)" if d.offset else ")") for d in j.dofs)
        lines.append(f"  {j.name:<16} {j.proximal + ' -> ' + j.distal:<36} {j.sequence}  {kept}")
    lines.append("segments (aliases matched in stream names; explicit [sensors] entries):")
    for s, aliases in skel.segments.items():
        mapped = [k for k, v in skel.sensors.items() if v == s]
        lines.append(f"  {s:<16} {', '.join(aliases)}" + (f"; sensors: {', '.join(mapped)}" if mapped else ""))
    spec = getattr(skel, "retarget", None)
    for robot, drive in (spec.robots.items() if spec else ()):
        lines.append(f"ingest retargets through robot {robot}'s chain (root link {drive.root}), not the "
                     "Cardan table above: segment -> the links it drives")
        lines += [f"  {seg:<16} {', '.join(links)}" for seg, links in drive.links.items()]
    return lines


def _limit(value: float, kind: str) -> float | None:
    """A joint limit in degrees (metres for prismatic joints), ``None`` when infinite."""
    if not np.isfinite(value):
        return None
    return float(value) if kind == "prismatic" else float(np.degrees(value))


def robot_summary(report, model: str | None = None) -> dict[str, Any]:
    """A JSON-ready view of a :class:`gesturecli.robot.urdf.RobotReport` (``gesturecli robot --json``)."""
    return {
        "robot": report.robot.name,
        "urdf": report.robot.path,
        "model": model,
        "joints": [
            {"name": m.joint.name, "type": m.joint.kind,
             "units": "m" if m.joint.kind == "prismatic" else "deg",
             "lower": _limit(m.joint.lower, m.joint.kind), "upper": _limit(m.joint.upper, m.joint.kind),
             "driven_by": m.source, "sign": m.sign, "offset_rad": m.offset}
            for m in report.matches
        ],
        "unmatched_model_joints": list(report.ignored),
        "undriven_robot_joints": list(report.undriven),
    }


def print_robot_report(report, model: str | None = None) -> None:
    """Print the human view of ``gesturecli robot``: joints, limits, mapping, unmatched joints."""
    print_blocks(robot_report_blocks(report, model))


def robot_report_blocks(report, model: str | None = None) -> list[str | Table]:
    """The lines and joint table of ``gesturecli robot`` (see :func:`print_robot_report`)."""
    desc = report.robot

    def fmt(v: float | None, kind: str) -> str:
        if v is None:
            return "-"
        return f"{v:.3f} m" if kind == "prismatic" else f"{v:.1f} deg"

    rows = []
    for m in report.matches:
        j = m.joint
        driven = ""
        if m.source is not None:
            driven = m.source + ("" if (m.sign, m.offset) == (1.0, 0.0)
                                 else f" (x {m.sign:+g}, {np.degrees(m.offset):+.1f} deg)")
        rows.append([j.name, j.kind, fmt(_limit(j.lower, j.kind), j.kind),
                     fmt(_limit(j.upper, j.kind), j.kind), *((driven,) if model else ())])
    columns = ["joint", "type", "lower", "upper", *(("driven by",) if model else ())]
    blocks: list[str | Table] = [
        f"robot {desc.name or '(unnamed)'}: {len(desc.joints)} movable joints ({desc.path})",
        Table("", columns, rows=rows, align="llrr" + ("l" if model else ""))]
    if model is None:
        return blocks
    if report.ignored:
        blocks.append(f"model joints the robot does not receive: {', '.join(report.ignored)}")
        blocks.append("a joint map to start from (--joint-map, docs/robot.md; the free robot joints "
                      "are paired in order: check each, add sign and offset where the axes differ):")
        free = list(report.undriven)
        blocks.append("  [joints]")
        for k, name in enumerate(report.ignored):
            guess = f'"{free[k]}"' if k < len(free) else "false"
            blocks.append(f"  {name} = {guess}")
    else:
        blocks.append(f"every joint of {model} drives a robot joint")
    if report.undriven:
        blocks.append(f"robot joints no model joint drives (held at zero): {', '.join(report.undriven)}")
    return blocks
