"""The output of ``classify --batch`` and ``spot --batch``: one table for every recording, or one JSON line each.

A JSON line is the document ``classify --json`` or ``spot --json`` prints for one recording
(:func:`gesturecli.display.scores_summary`, :func:`gesturecli.display.detections_summary`) on
one line, so that the lines of the shards of a job array put one after the other are the lines
of the whole run (JSON Lines: one ``json.loads`` per line).
"""

from __future__ import annotations

import json
from typing import Any

from gesturecli.display import Table, json_safe, to_plain


def json_lines(documents: list[dict[str, Any]]) -> str:
    """One strict JSON document per line (``null`` for NaN and infinities), each line ended."""
    return "".join(json.dumps(json_safe(d), allow_nan=False) + "\n" for d in documents)


def classify_batch_text(summaries: list[dict[str, Any]]) -> str:
    """``classify --batch``'s table: one row per demonstration, its best model (recognised or not).

    ``summaries`` are :func:`gesturecli.display.scores_summary` documents, in the recordings' order.
    """
    rows = []
    for s in summaries:
        best = s["scores"][0]
        rows.append([s["demonstration"], best["model"], best["gesture"], f"{best['log_likelihood']:.3f}",
                     f"{best['threshold']:.3f}", f"{best['margin']:+.3f}", "yes" if best["recognised"] else "no"])
    recognised = sum(1 for s in summaries if s["best"] is not None)
    return to_plain([Table(f"{len(summaries)} demonstration(s), {recognised} recognised",
                          ["demonstration", "best model", "gesture", "L (eq. 3)", "threshold", "margin",
                           "recognised"], rows=rows, align="lllrrrr")])


def spot_batch_text(summaries: list[dict[str, Any]]) -> str:
    """``spot --batch``'s table: one row per detection, by recording then time.

    ``summaries`` are :func:`gesturecli.display.detections_summary` documents, in the recordings' order.
    """
    rows = [[s["recording"], f"{d['start_s']:.3f}", f"{d['end_s']:.3f}", d["gesture"], f"{d['log_likelihood']:.3f}",
             f"{d['margin']:+.3f}", d["model"]] for s in summaries for d in s["detections"]]
    with_any = sum(1 for s in summaries if s["detections"])
    return to_plain([Table(f"{len(rows)} gesture(s) found in {with_any} of {len(summaries)} recording(s)",
                          ["recording", "start (s)", "end (s)", "gesture", "L (eq. 3)", "margin", "model"],
                          rows=rows, align="lrrlrrl")])
