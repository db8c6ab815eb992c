"""The demo pipeline, reduced to two gestures, end to end through the command line.

The same commands as ``mk/demo.mk`` (sample-data, ingest, fit, update direct and generative,
evaluate protocol, classify, render, the report), run in this process through
``gesturecli.cli.main`` to keep the test fast; ``make -n`` checks the Makefile's plan.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from helpers import gcli

from gesturecli import storage
from gesturecli.demo_report import write_report
from gesturecli.sampledata.generate import SLOTS, XSENS_SKELETON

from conftest import ROOT, run_cli

GESTURES = ("01-cancel-score", "03-time-in")


def _ingest(src: Path, out: Path, label: str, sensors: bool, skeleton: Path | None = None) -> None:
    args = ["ingest", src, "-o", out, "--gesture", label, "--trim-still", "--quiet"]
    if sensors:  # as mk/demo.mk: the simulated demonstrator faces the world's x axis
        args += ["--calibration-frames", "40", "--heading", "world"]
    if skeleton is not None:
        args += ["--skeleton", skeleton]
    assert gcli(*args) == 0


@pytest.fixture(scope="module")
def pipeline(tmp_path_factory):
    root = tmp_path_factory.mktemp("demo")
    sd, held, out = root / "sd", root / "held", root / "out"
    numbers = ",".join(g[:2] for g in GESTURES)
    assert gcli("sample-data", sd, "--gestures", numbers, "--quiet") == 0
    assert gcli("sample-data", held, "--gestures", numbers, "--held-back", "--quiet") == 0
    for g in GESTURES:
        (out / g).mkdir(parents=True)
        for slot in SLOTS[:6]:
            skel = sd / XSENS_SKELETON if slot.fmt == "xsens" else None
            _ingest(sd / g / slot.name, out / g / f"demo-{slot.index}.h5", g, slot.modality == "sensors", skel)
        _ingest(held / g / SLOTS[6].name, out / g / "heldback.h5", g, True)
        assert gcli("fit", out / g / "demo-1.h5", "-o", out / g / "model-1.h5", "--seed", "1", "--quiet") == 0
        for method in ("direct", "generative"):
            model = out / g / f"{method}.h5"
            shutil.copy(out / g / "model-1.h5", model)
            for i in range(2, 7):
                force = ["--force"] if i == 2 else []  # as mk/demo.mk: see docs/sample-data.md
                assert gcli("update", model, out / g / f"demo-{i}.h5", "--method", method, "--seed", i,
                            "--quiet", *force) == 0, (g, method, i)
    demos = [out / g / f"demo-{i}.h5" for g in GESTURES for i in range(1, 7)]
    (out / "protocol").mkdir()
    assert gcli("evaluate", "protocol", *demos, "--seed", "1", "--quiet", "--format", "json",
                "-o", out / "protocol" / "results.json") == 0
    for method in ("direct", "generative"):  # as mk/demo.mk: each held-back demo among the final models
        models = [out / g / f"{method}.h5" for g in GESTURES]
        for g in GESTURES:
            proc = run_cli("classify", out / g / "heldback.h5", *models, "--json")
            assert proc.returncode in (0, 6), proc.stderr
            (out / g / f"classify-{method}.json").write_text(proc.stdout)
    return out


def test_demonstrations_are_ingested_with_their_modality(pipeline):
    for g in GESTURES:
        demos = [storage.read_demonstration(pipeline / g / f"demo-{i}.h5") for i in range(1, 7)]
        assert [d.modality for d in demos] == ["sensors"] * 3 + ["kinesthetic"] * 3
        assert all(d.gesture == g and d.n_samples == 100 for d in demos)
        assert all(d.recorded.all() for d in demos[:3])
        assert all(d.recorded.sum() in (5, 10) for d in demos[3:])  # one or both arms, no hands
        # trimmed to the motion: the rest before the gesture (0.4-0.5 s) is gone
        manifest = json.loads((pipeline.parent / "sd" / "manifest.json").read_text())["demonstrations"]
        motion = {e["slot"]: e["motion_duration"] for e in manifest if e["path"].startswith(g)}
        for i, d in enumerate(demos, start=1):
            assert motion[i] - 0.45 < d.duration < motion[i] + 0.1, (g, i, d.duration, motion[i])


def test_final_models_learned_all_six_demonstrations(pipeline):
    results = json.loads((pipeline / "protocol" / "results.json").read_text())
    for g in GESTURES:
        r = results["gestures"][g]
        first = np.array(r["nll"]["batch"][0])  # model 1 on every demonstration
        for method in ("batch", "direct", "generative"):
            final = np.array(r["final"][method])
            # model 1 knows demonstration 1 only; the final models explain the kinesthetic ones too
            # (measured: model 1 scores them 11 to 38 nats per point, the final models 2.7 to 4.0)
            assert np.all(final[3:] < first[3:] - 5.0), (g, method, final, first)
            assert np.all(final < 10.0)
        # the incremental models are nearly as good as batch (paper Fig. 5)
        batch = np.mean(r["final"]["batch"])
        assert np.mean(r["final"]["direct"]) < batch + 2.0
        assert np.mean(r["final"]["generative"]) < batch + 3.0
        # updates 3 to 6 were recognised by the current model (the CLI refused none)
        assert all(r["recognised"]["direct"][2:])
    # the CLI's chains give the same kind of models as the protocol's
    for g in GESTURES:
        for method in ("direct", "generative"):
            m = storage.read_model(pipeline / g / f"{method}.h5")
            assert m.n_demonstrations == 6 and m.n_points == 600


def test_held_back_demonstrations_are_classified_right(pipeline):
    for method in ("direct", "generative"):
        for g in GESTURES:
            data = json.loads((pipeline / g / f"classify-{method}.json").read_text())
            assert data["best_gesture"] == g, (method, g, data["scores"])
            # Leads measured: 2.7 nats or more, but 0.12 for 01-cancel-score's generative model over
            # 03-time-in's (the scale-aware regulariser widens the generative models).
            assert data["scores"][0]["log_likelihood"] > data["scores"][1]["log_likelihood"] + 0.05


def test_render_and_report(pipeline):
    g = GESTURES[1]
    assert gcli("render", pipeline / g / "generative.h5", "-o", pipeline / g / "generative.gif",
                "--size", "64x48", "--frames", "3", "--hand-paths", "--quiet") == 0
    assert (pipeline / g / "generative-hand-paths.png").stat().st_size > 0
    demos = [pipeline / g / f"demo-{i}.h5" for i in range(1, 7)]
    assert gcli("plot", *demos, "--model", pipeline / g / "generative.h5", "-o", pipeline / g / "angles.png",
                "--quiet") == 0  # as mk/demo.mk
    md, html = (p.read_text() for p in reversed(write_report(pipeline, GESTURES)))
    assert 'src="03-time-in/angles.png"' in html
    assert "2 of 2 right" in md and "**wrong**" not in md
    results = json.loads((pipeline / "protocol" / "results.json").read_text())
    batch = np.mean([np.mean(results["gestures"][g]["final"]["batch"]) for g in GESTURES])
    assert f"B (batch) {batch:.2f}" in md
    assert "<table>" in html and 'src="03-time-in/generative.gif"' in html


def test_makefile_plans_the_pipeline(tmp_path):
    make = shutil.which("make")
    if make is None:
        pytest.skip("make is not installed")
    sd, stamp = tmp_path / "sd", tmp_path / "installed"
    assert gcli("sample-data", sd, "--gestures", "1", "--quiet") == 0
    stamp.touch()  # stands for the set-up (.venv/.installed), newer than pyproject.toml
    proc = subprocess.run([make, "-n", "demo", f"SD={sd}", f"OUT={tmp_path / 'out'}", f"STAMP={stamp}"],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    plan = proc.stdout
    assert plan.count(" ingest ") == 7  # six demonstrations and the held-back one
    assert plan.count(" update ") == 4 and plan.count("--force") == 0  # two chains, no update forced
    assert " evaluate protocol " in plan and " classify " in plan and " render " in plan
    assert plan.count(" plot ") == 1 and "angles.png" in plan  # one figure per gesture
    assert "gesturecli.demo_report" in plan
