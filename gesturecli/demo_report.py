"""The ``make demo`` report: every table, figure and animation of the run on one page.

``python -m gesturecli.demo_report OUT GESTURE_DIR...`` reads what the
pipeline of ``mk/demo.mk`` wrote under ``OUT`` -- the evaluation protocol's
JSON (``protocol/results.json``) and figures, the final models, the
held-back classifications (``GESTURE/classify-METHOD.json``), the GIFs and
hand paths -- and writes ``OUT/REPORT.md`` and ``OUT/index.html``, the same
content in Markdown and HTML, with the figures the paper reports: Table 1
(latent dimension and K, beside the paper's), Fig. 5 (-L of the final models
per gesture and method, with the averages), Fig. 3 to 7 and the recognition
of the held-back demonstrations.

The report is built as a list of blocks (:class:`Block`) by
:func:`build_report` and rendered by :func:`to_markdown` and :func:`to_html`.
"""

from __future__ import annotations

import html
import json
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from gesturecli.errors import GestureError, InputError

#: The paper's Table 1 (gestures 1 to 10): latent dimension (D - 1) and K.
PAPER_TABLE1 = {"latent_dims": (4, 2, 3, 3, 4, 3, 4, 2, 2, 3), "K": (4, 4, 5, 4, 3, 4, 4, 4, 4, 5)}
METHOD_LABELS = {"batch": "B (batch)", "direct": "IA (direct update)", "generative": "IB (generative)"}
CLASSIFY_METHODS = ("generative", "direct")


@dataclass
class Block:
    """One piece of the report.

    Attributes
    ----------
    kind : str
        ``"h1"``, ``"h2"``, ``"h3"``, ``"p"`` (text with ``code`` and
        [links](href)), ``"list"`` (items), ``"table"`` (``header`` and
        ``rows``), ``"images"`` (``(path, caption)`` pairs, shown side by side).
    text : str
    items : list
    header : list of str
    rows : list of list of str
    """

    kind: str
    text: str = ""
    items: list = field(default_factory=list)
    header: list = field(default_factory=list)
    rows: list = field(default_factory=list)


def _read_json(path: Path) -> dict:
    if not path.exists():
        raise InputError(f"{path} does not exist: run the demo pipeline first (make demo)")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise InputError(f"{path} is not valid JSON: {exc}") from exc


def _mean(values: Sequence[float]) -> float:
    return sum(values) / len(values)


def _gesture_info(folder: str):
    """The sample-data gesture of a folder ``NN-name``, or None."""
    from gesturecli.sampledata.gestures import GESTURE_NAMES, get_gesture

    name = re.sub(r"^\d+-", "", folder)
    return get_gesture(name) if name in GESTURE_NAMES else None


def final_nll_table(results: dict, gestures: Sequence[str]) -> tuple[list[str], list[list[str]], dict]:
    """Fig. 5 as a table: mean -L of each method's final model on the gesture's demonstrations.

    Returns
    -------
    header, rows : the table (one row per gesture, then the average)
    means : dict of method -> average over gestures of the per-gesture means
    """
    methods = results["methods"]
    rows, per_method = [], {m: [] for m in methods}
    for g in gestures:
        final = results["gestures"][g]["final"]
        cells = [g]
        for m in methods:
            value = _mean(final[m])
            per_method[m].append(value)
            cells.append(f"{value:.2f}")
        cells += [f"{_mean(final[m]) - _mean(final['batch']):+.2f}" for m in methods if m != "batch"]
        rows.append(cells)
    means = {m: _mean(v) for m, v in per_method.items()}
    rows.append(["**average**"] + [f"**{means[m]:.2f}**" for m in methods]
                + [f"**{means[m] - means['batch']:+.2f}**" for m in methods if m != "batch"])
    header = ["gesture"] + [f"-L {METHOD_LABELS.get(m, m)}" for m in methods] \
        + [f"{m} - batch" for m in methods if m != "batch"]
    return header, rows, means


def classification_summary(out: Path, gestures: Sequence[str], method: str) -> tuple[int, list[list[str]]]:
    """How many held-back demonstrations the ``method`` models classify right, and one row per gesture."""
    right, rows = 0, []
    for g in gestures:
        data = _read_json(out / g / f"classify-{method}.json")
        scores = data["scores"]
        best, second = scores[0], scores[1] if len(scores) > 1 else None
        ok = best["gesture"] == g and best["recognised"]
        right += ok
        rows.append([g, best["gesture"], f"{best['log_likelihood']:.2f}",
                     f"{second['gesture']} ({second['log_likelihood']:.2f})" if second else "-",
                     "yes" if best["recognised"] else "no", "right" if ok else "**wrong**"])
    return right, rows


def _update_recognition(results: dict, gestures: Sequence[str]) -> list[list[str]]:
    rows = []
    for m in results["methods"]:
        flags = [(g, k + 1) for g in gestures
                 for k, r in enumerate(results["gestures"][g]["recognised"][m]) if r is False]
        total = sum(1 for g in gestures for r in results["gestures"][g]["recognised"][m] if r is not None)
        where = ", ".join(f"{g} demo {k}" for g, k in flags) or "-"
        rows.append([METHOD_LABELS.get(m, m), f"{total - len(flags)} / {total}", where])
    return rows


def build_report(out: str | Path, gestures: Sequence[str]) -> list[Block]:
    """The report's blocks from the pipeline's outputs under ``out``.

    Parameters
    ----------
    out : str or Path
        The demo's output folder.
    gestures : sequence of str
        Gesture folders (labels), in order.

    Returns
    -------
    list of Block

    Raises
    ------
    InputError
        When an output of the pipeline is missing or unreadable.
    """
    out = Path(out)
    results = _read_json(out / "protocol" / "results.json")
    missing = [g for g in gestures if g not in results["gestures"]]
    if missing:
        raise InputError(f"{out / 'protocol' / 'results.json'} has no gesture {missing}")
    header, rows, means = final_nll_table(results, gestures)
    blocks = _summary_blocks(out, results, gestures, means)
    blocks += [Block("h3", "Fig. 5: -L of the final models on the demonstrations they were trained on"),
               Block("table", header=header, rows=rows),
               Block("images", items=[("protocol/figures/fig5.png", "Fig. 5")])]
    blocks += _table1_blocks(out, results, gestures)
    blocks += [Block("h3", "Recognition of each new demonstration by the current model (before its update)"),
               Block("table", header=["method", "recognised", "not recognised"],
                     rows=_update_recognition(results, gestures)),
               Block("p", "The threshold is each model's own, as `gesturecli update` checks it "
                          "(docs/method.md#recognition); the pipeline's updates are not forced.")]
    for method in CLASSIFY_METHODS:
        _, crows = classification_summary(out, gestures, method)
        blocks += [Block("h3", f"Held-back demonstrations among the final {method} models"),
                   Block("table", header=["held-back demonstration of", "best model", "L", "runner-up (L)",
                                          "recognised", "result"], rows=crows)]
    blocks += [Block("h2", "Fig. 4: -L of every model on every demonstration, averaged over gestures"),
               Block("images", items=[("protocol/figures/fig4.png", "Fig. 4")])]
    blocks.append(Block("h2", "Gestures"))
    for g in gestures:
        blocks += _gesture_blocks(results, g)
    return blocks


def _summary_blocks(out: Path, results: dict, gestures: Sequence[str], means: dict) -> list[Block]:
    """The title, the introduction and the list of headline results."""
    n_demos = len(results["gestures"][gestures[0]]["demonstrations"])
    gap = {m: means[m] - means["batch"] for m in means if m != "batch"}
    items = [
        f"Final models (model {n_demos}) on their {n_demos} demonstrations, -L averaged over the "
        f"{len(gestures)} gestures (lower is better; paper Fig. 5): "
        + ", ".join(f"{METHOD_LABELS.get(m, m)} {v:.2f}" for m, v in means.items()) + " nats per "
        "datapoint; the incremental models are "
        + " and ".join(f"{v:+.2f} ({m})" for m, v in gap.items()) + " from batch.",
    ]
    for method in CLASSIFY_METHODS:
        right, _ = classification_summary(out, gestures, method)
        items.append(
            f"Held-back demonstrations (a 7th per gesture, not used for training) classified among the "
            f"{len(gestures)} final {method} models: {right} of {len(gestures)} right.")
    items.append(
        "Full tables: [protocol/tables.md](protocol/tables.md), [protocol/tables.csv](protocol/tables.csv), "
        "[protocol/results.json](protocol/results.json).")
    return [
        Block("h1", "gesturecli demo: incremental learning of ten basketball officials' signals"),
        Block("p", "The experiment of Calinon & Billard (HRI 2007), sections 3.1 to 3.3, on the simulated "
                   "recordings of `sample_data/` ([how they are made](../docs/sample-data.md)). For each "
                   f"gesture, {n_demos} demonstrations in order, 3 from the motion sensors (ROS 2 bag, Xsens "
                   "MT Manager exports, ROS 1 bag) then 3 by kinesthetic teaching (ROS 1 and ROS 2 bags "
                   "of sensor_msgs/JointState at 1000 Hz, arms only), each read by `gesturecli ingest`. "
                   "Model 1 is fitted on the first demonstration; the direct update (IA) and the "
                   "generative method (IB) refine it with each new one, without the old data; batch "
                   "training (B) on all the demonstrations so far is the reference."),
        Block("h2", "Results"),
        Block("list", items=items),
    ]


def _table1_blocks(out: Path, results: dict, gestures: Sequence[str]) -> list[Block]:
    """Table 1 beside the paper's, with the K of the final models read from ``out``."""
    from gesturecli import storage

    table1 = []
    for i, g in enumerate(gestures):
        r = results["gestures"][g]
        paper = (str(PAPER_TABLE1["latent_dims"][i]), str(PAPER_TABLE1["K"][i])) if i < 10 else ("-", "-")
        final_k = [str(storage.read_model(out / g / f"{m}.h5").n_components) for m in ("direct", "generative")]
        table1.append([g, str(r["latent_dims"]), f"{100 * r['retained_variance']:.1f}", str(r["n_components"]),
                       *final_k, *paper])
    return [Block("h3", "Table 1: latent dimension and K chosen on the first demonstration"),
            Block("table", header=["gesture", "D-1", "variance kept [%]", "K", "K final (IA)",
                                   "K final (IB)", "paper D-1", "paper K"], rows=table1),
            Block("p", "K final: components after the five updates (an update drops components "
                       "that no longer explain any datapoint, and grows some for a demonstration "
                       "its model does not recognise, docs/method.md#growing-components).")]


def _gesture_blocks(results: dict, g: str) -> list[Block]:
    """One gesture's section: its description, final -L, links, animation and figures."""
    info = _gesture_info(g)
    blocks = [Block("h3", f"{g}: {info.title}" if info else g)]
    if info:
        blocks.append(Block("p", f"{info.description[0].upper()}{info.description[1:]}."))
    final = results["gestures"][g]["final"]
    blocks.append(Block("p", "Final -L: " + ", ".join(
        f"{METHOD_LABELS.get(m, m)} {_mean(final[m]):.2f}" for m in results["methods"])
        + f". Models: [{g}/direct.h5]({g}/direct.h5), [{g}/generative.h5]({g}/generative.h5); "
        f"reproductions: [{g}/generative-trajectory.csv]({g}/generative-trajectory.csv)."))
    blocks.append(Block("images", items=[
        (f"{g}/generative.gif", "final generative model (right) beside demonstration 1 (left)"),
        (f"{g}/generative-hand-paths.png", "Fig. 7: hand paths of the robot"),
        (f"{g}/angles.png", "joint angles of the six demonstrations, GMR of the final generative model"),
    ]))
    blocks.append(Block("images", items=[
        (f"protocol/figures/fig3-{g}.png", "Fig. 3: GMM after each direct update"),
        (f"protocol/figures/fig6-{g}.png", "Fig. 6: GMR of the final models"),
    ]))
    return blocks


_INLINE_CODE = re.compile(r"`([^`]+)`")
_LINK = re.compile(r"\[([^\]]+)\]\(([^)]+)\)")
_BOLD = re.compile(r"\*\*([^*]+)\*\*")


def _inline_html(text: str) -> str:
    out = html.escape(text, quote=False)
    out = _INLINE_CODE.sub(r"<code>\1</code>", out)
    out = _LINK.sub(lambda m: f'<a href="{html.escape(m.group(2))}">{m.group(1)}</a>', out)
    return _BOLD.sub(r"<strong>\1</strong>", out)


def to_markdown(blocks: Sequence[Block]) -> str:
    """The blocks as GitHub-flavoured Markdown."""
    lines: list[str] = []
    for b in blocks:
        if b.kind in ("h1", "h2", "h3"):
            lines += ["#" * int(b.kind[1]) + " " + b.text, ""]
        elif b.kind == "p":
            lines += [b.text, ""]
        elif b.kind == "list":
            lines += [f"- {item}" for item in b.items] + [""]
        elif b.kind == "table":
            lines.append("| " + " | ".join(b.header) + " |")
            lines.append("|" + "|".join("---" if i == 0 else "---:" for i in range(len(b.header))) + "|")
            lines += ["| " + " | ".join(row) + " |" for row in b.rows]
            lines.append("")
        elif b.kind == "images":
            lines.append(" ".join(f'<img src="{p}" alt="{c}" title="{c}" width="420">' for p, c in b.items))
            lines += ["", " / ".join(f"*{c}*" for _, c in b.items), ""]
    return "\n".join(lines)


def to_html(blocks: Sequence[Block], title: str = "gesturecli demo") -> str:
    """The blocks as one self-contained HTML page (images referenced by relative path)."""
    body: list[str] = []
    for b in blocks:
        if b.kind in ("h1", "h2", "h3"):
            body.append(f"<{b.kind}>{_inline_html(b.text)}</{b.kind}>")
        elif b.kind == "p":
            body.append(f"<p>{_inline_html(b.text)}</p>")
        elif b.kind == "list":
            body.append("<ul>" + "".join(f"<li>{_inline_html(i)}</li>" for i in b.items) + "</ul>")
        elif b.kind == "table":
            head = "".join(f"<th>{_inline_html(h)}</th>" for h in b.header)
            rows = "".join("<tr>" + "".join(f"<td>{_inline_html(c)}</td>" for c in row) + "</tr>"
                           for row in b.rows)
            body.append(f"<table><thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>")
        elif b.kind == "images":
            figs = "".join(f'<figure><img src="{html.escape(p)}" alt="{html.escape(c)}">'
                           f"<figcaption>{_inline_html(c)}</figcaption></figure>" for p, c in b.items)
            body.append(f'<div class="row">{figs}</div>')
    style = ("body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}"
             "table{border-collapse:collapse;margin:0.5em 0 1em}td,th{border:1px solid #ccc;"
             "padding:2px 8px;text-align:right}td:first-child,th:first-child{text-align:left}"
             ".row{display:flex;flex-wrap:wrap;gap:1em}figure{margin:0}img{max-width:520px}"
             "figcaption{font-size:90%;color:#555}code{background:#f3f3f3;padding:0 2px}")
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{html.escape(title)}</title><style>{style}</style></head><body>\n"
            + "\n".join(body) + "\n</body></html>\n")


def write_report(out: str | Path, gestures: Sequence[str]) -> list[Path]:
    """Write ``OUT/REPORT.md`` and ``OUT/index.html``; return their paths.

    The HTML page is written first and REPORT.md last, so REPORT.md (the
    make target) exists only when both are complete.
    """
    from gesturecli.storage import atomic_path

    out = Path(out)
    blocks = build_report(out, gestures)
    written = []
    for name, text in (("index.html", to_html(blocks)), ("REPORT.md", to_markdown(blocks))):
        with atomic_path(out / name) as tmp:
            tmp.write_text(text, encoding="utf-8")
        written.append(out / name)
    return written


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m gesturecli.demo_report OUT GESTURE_DIR...``."""
    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) < 2 or args[0] in ("-h", "--help"):
        sys.stderr.write("usage: python -m gesturecli.demo_report OUT GESTURE_DIR...\n")
        return 2
    try:
        for path in write_report(args[0], args[1:]):
            sys.stderr.write(f"wrote {path}\n")
    except GestureError as exc:
        sys.stderr.write(f"error: {exc}\n")
        return exc.exit_code
    return 0


if __name__ == "__main__":
    sys.exit(main())
