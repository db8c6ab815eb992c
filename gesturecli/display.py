"""Human and machine summaries of models and results, for the command line.

Turns library objects into dictionaries (for ``--json``) and rich tables or
plain text (for people). No computation beyond formatting.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gesturecli.model import GestureModel
from gesturecli.recognition import recognition_threshold


def model_summary(model: GestureModel, path: str = "") -> dict[str, Any]:
    """A JSON-ready summary of a model (what ``gesturecli info --json`` prints)."""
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
        "explained_variance_ratio": [float(v / total) for v in lat.eigenvalues] if total > 0 else [],
        "n_components": model.n_components,
        "n_points": model.n_points,
        "n_demonstrations": model.n_demonstrations,
        "alpha": model.alpha,
        "recognition_threshold": recognition_threshold(model),
        "reference_log_likelihoods": list(model.reference_log_likelihoods),
        "gmm": {
            "priors": model.gmm.priors.tolist(),
            "cumulated_posteriors": model.gmm.cumulated_posteriors.tolist(),
            "means": model.gmm.means.tolist(),
        },
        "bic": None,
        "history": [
            {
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
            }
            for e in model.history
        ],
        "settings": {"reg_covar": np.asarray(model.reg_covar).tolist(),
                     "reg_fraction": _finite_or_none(model.reg_fraction), "tol": model.tol,
                     "max_iter": model.max_iter, "seed": model.seed, "n_init": model.n_init},
    }
    if model.bic is not None:
        out["bic"] = {
            "k": list(model.bic.ks),
            "bic": list(model.bic.bics),
            "log_likelihood": list(model.bic.log_likelihoods),
            "chosen": model.bic.chosen,
            "at_edge": model.bic.at_edge,
            "skipped": {str(k): v for k, v in model.bic.skipped.items()},
        }
    return out


def _finite_or_none(value: float) -> float | None:
    """A float for JSON, None where it is NaN (not recorded)."""
    return None if not np.isfinite(value) else float(value)


def print_json(data: Any) -> None:
    """Print JSON to stdout."""
    from gesturecli.fileio import json_text, write_stdout

    write_stdout(json_text(data))


def console(stderr: bool = False):
    """A rich console (imported on demand)."""
    from rich.console import Console

    return Console(stderr=stderr, highlight=False, soft_wrap=False)


def print_model_info(model: GestureModel, path: str) -> None:
    """Print the human summary of ``gesturecli info``."""
    from rich.table import Table

    s = model_summary(model, path)
    con = console()
    con.print(f"[bold]{path}[/bold]  gesture: {model.gesture or '(unnamed)'}")
    con.print(f"  joints          {s['n_joints']} (rad): {', '.join(model.joint_names)}", soft_wrap=True)
    con.print(f"  time            T = {model.steps} steps, mean duration {model.mean_duration:.3f} s")
    thr = "fixed" if s["variance_threshold"] is None else f"threshold {s['variance_threshold']:.2f}"
    con.print(f"  latent space    {s['latent_dims']} dims, {100 * s['retained_variance']:.2f}% "
              f"of the posture variance ({thr})")
    con.print(f"  GMM             K = {model.n_components} components over D = {model.gmm.n_dims} "
              "(time + latent)")
    reg = ", ".join(f"{v:.3g}" for v in np.asarray(model.reg_covar))
    how = "absolute" if not np.isfinite(model.reg_fraction) else \
        f"{model.reg_fraction:g} x variance of the first training data"
    con.print(f"  regulariser     diag [{reg}] ({how}); {model.n_init} k-means start(s)", soft_wrap=True)
    con.print(f"  data learned    N = {model.n_points} points from {model.n_demonstrations} "
              f"demonstration(s); next generative alpha = "
              f"{model.alpha / (model.alpha + 1):.4f}")
    con.print(f"  recognition     L >= {s['recognition_threshold']:.3f} "
              f"(training data mean L = {np.mean(model.reference_log_likelihoods):.3f})")
    comp = Table(title="components", title_justify="left")
    for col in ("k", "prior", "E_k", "mean time (step)"):
        comp.add_column(col, justify="right")
    for k in range(model.n_components):
        comp.add_row(str(k + 1), f"{model.gmm.priors[k]:.4f}",
                     f"{model.gmm.cumulated_posteriors[k]:.2f}", f"{model.gmm.means[k, 0]:.2f}")
    con.print(comp)
    if model.bic is not None:
        bic = Table(title="BIC (lower is better)", title_justify="left")
        for col in ("K", "BIC", "L (eq. 3)", ""):
            bic.add_column(col, justify="right")
        for k, b, ll in zip(model.bic.ks, model.bic.bics, model.bic.log_likelihoods):
            bic.add_row(str(k), f"{b:.2f}", f"{ll:.4f}", "<- chosen" if k == model.bic.chosen else "")
        for k in sorted(model.bic.skipped):
            bic.add_row(str(k), "-", "-", "skipped")
        con.print(bic)
        if model.bic.at_edge:
            con.print(f"  warning: BIC is lowest at the largest K tried (K = {model.bic.chosen}): "
                      "the curve is still falling, K is a lower bound", soft_wrap=True)
        if model.bic.skipped:
            k0 = min(model.bic.skipped)
            con.print(f"  skipped K = {k0}: {model.bic.skipped[k0]}", soft_wrap=True)
    hist = Table(title="history", title_justify="left")
    for col in ("#", "when (UTC)", "method", "points +", "N", "demos", "L before", "L new", "source"):
        hist.add_column(col, justify="right" if col not in ("method", "source") else "left")
    for i, e in enumerate(model.history, start=1):
        hist.add_row(str(i), e.timestamp, e.method, str(e.n_points_added), str(e.n_points),
                     str(e.n_demonstrations),
                     "-" if e.log_likelihood_before is None else f"{e.log_likelihood_before:.3f}",
                     f"{e.log_likelihood:.3f}", e.source)
    con.print(hist)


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
    from rich.table import Table

    con = console()
    desc = report.robot
    con.print(f"robot {desc.name or '(unnamed)'}: {len(desc.joints)} movable joints ({desc.path})",
              soft_wrap=True)
    table = Table(title_justify="left")
    for col in ("joint", "type", "lower", "upper", *(("driven by",) if model else ())):
        table.add_column(col, justify="right" if col in ("lower", "upper") else "left")

    def fmt(v: float | None, kind: str) -> str:
        if v is None:
            return "-"
        return f"{v:.3f} m" if kind == "prismatic" else f"{v:.1f} deg"

    for m in report.matches:
        j = m.joint
        driven = ""
        if m.source is not None:
            driven = m.source + ("" if (m.sign, m.offset) == (1.0, 0.0)
                                 else f" (x {m.sign:+g}, {np.degrees(m.offset):+.1f} deg)")
        table.add_row(j.name, j.kind, fmt(_limit(j.lower, j.kind), j.kind),
                      fmt(_limit(j.upper, j.kind), j.kind), *((driven,) if model else ()))
    con.print(table)
    if model is None:
        return
    if report.ignored:
        con.print(f"model joints the robot does not receive: {', '.join(report.ignored)}", soft_wrap=True)
        con.print("a joint map to start from (--joint-map, docs/robot.md; the free robot joints "
                  "are paired in order: check each, add sign and offset where the axes differ):",
                  soft_wrap=True)
        free = list(report.undriven)
        con.print("  [joints]", markup=False)
        for k, name in enumerate(report.ignored):
            guess = f'"{free[k]}"' if k < len(free) else "false"
            con.print(f"  {name} = {guess}", markup=False)
    else:
        con.print(f"every joint of {model} drives a robot joint", soft_wrap=True)
    if report.undriven:
        con.print(f"robot joints no model joint drives (held at zero): {', '.join(report.undriven)}",
                  soft_wrap=True)
