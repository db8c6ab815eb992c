"""`gesturecli evaluate` end to end: real processes on CSV demonstrations written by the tests."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from synthetic import synthetic_demonstration

from gesturecli import evaluate as ev
from gesturecli import storage
from gesturecli.errors import EXIT_DATA, EXIT_INPUT, EXIT_OUTPUT, EXIT_USAGE
from gesturecli.gmm import average_log_likelihood
from gesturecli.model import demonstration_data, demonstration_log_likelihood, fit_model

from conftest import assert_clean_error, run_cli

N = 3


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("evaluate")
    for name, g in (("wave", 0), ("stop", 3)):
        (root / name).mkdir()
        for s in range(N):
            storage.write_demonstration(synthetic_demonstration(g, seed=20 + s, n_samples=100),
                                        root / name / f"{name}-{s + 1}.csv")
    return root


def _files(data: Path, name: str) -> list[str]:
    return [str(data / name / f"{name}-{s + 1}.csv") for s in range(N)]


@pytest.fixture(scope="module")
def protocol_json(data):
    proc = run_cli("evaluate", "protocol", "wave", "stop", "--seed", "2", "-f", "json", cwd=data)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_protocol_json_matches_the_library(protocol_json, data):
    assert list(protocol_json["gestures"]) == ["wave", "stop"]  # folders, in the order given
    groups = {g: [storage.read_demonstration(p) for p in _files(data, g)] for g in ("wave", "stop")}
    summary = ev.run_protocols(groups, seed=2)
    for g in groups:
        got = protocol_json["gestures"][g]
        assert got["demonstrations"] == [f"{g}/{g}-{s + 1}.csv" for s in range(N)]
        for m in ev.METHODS:
            np.testing.assert_allclose(got["nll"][m], summary.results[g].nll[m], rtol=1e-12)
    np.testing.assert_allclose(protocol_json["mean"]["generative"], summary.mean("generative"), rtol=1e-12)
    assert protocol_json["settings"]["seed"] == 2


def test_protocol_csv_and_markdown_parse_back(protocol_json, data, tmp_path):
    out = tmp_path / "nll.csv"
    proc = run_cli("evaluate", "protocol", str(data / "wave"), str(data / "stop"), "--seed", "2",
                   "-f", "csv", "-o", str(out))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == "" and f"wrote {out}" in proc.stderr
    rows = list(csv.DictReader(io.StringIO(out.read_text())))
    assert len(rows) == 2 * 3 * N * N
    for row in rows:
        expected = protocol_json["gestures"][row["gesture"]]["nll"][row["method"]]
        assert float(row["neg_log_likelihood"]) == expected[int(row["model"]) - 1][int(row["data"]) - 1]

    proc = run_cli("evaluate", "protocol", "wave", "stop", "--seed", "2", "-f", "markdown", "-q", cwd=data)
    # --quiet leaves only warnings (here: BIC lowest at the most components 100 points support).
    assert proc.returncode == 0
    assert all(ln.startswith("warning: ") for ln in proc.stderr.splitlines()), proc.stderr
    lines = proc.stdout.splitlines()
    title = "### -L of model k (rows) on demonstration j (columns): gesture 'stop', batch (B)"
    start = lines.index(title)
    body = [ln for ln in lines[start + 1:start + 8] if ln.startswith("| model")]
    values = [[float(c) for c in ln.strip("|").split("|")[1:N + 1]] for ln in body]
    np.testing.assert_allclose(values, protocol_json["gestures"]["stop"]["nll"]["batch"], atol=5e-4)


def test_protocol_table_plots_and_saved_models(data, tmp_path):
    figs, models = tmp_path / "figs", tmp_path / "models"
    proc = run_cli("evaluate", "protocol", str(data / "wave"), "--methods", "batch,direct",
                   "--plot", str(figs), "--plot-format", "png", "--save-models", str(models))
    assert proc.returncode == 0, proc.stderr
    assert "Table 1" in proc.stdout and "timings" in proc.stdout
    assert "batch:" in proc.stderr and "direct:" in proc.stderr  # timings summary
    assert sorted(p.name for p in figs.iterdir()) == ["fig3-wave.png", "fig4.png", "fig5.png", "fig6-wave.png"]
    for p in figs.iterdir():
        assert np.asarray(Image.open(p).convert("L"), dtype=float).std() > 20
    saved = sorted(p.name for p in (models / "wave").iterdir())
    assert saved == sorted(f"{m}-{k}.h5" for m in ("batch", "direct") for k in range(1, N + 1))
    # A saved model is the protocol's model: its scores are the table's row.
    demos = [storage.read_demonstration(p) for p in _files(data, "wave")]
    direct = ev.run_protocol(demos, methods=["direct"], seed=0)
    m3 = storage.read_model(models / "wave" / f"direct-{N}.h5")
    # (the tables compare the GMMs: L of the datapoints, without the latent space's residual term)
    np.testing.assert_allclose([-average_log_likelihood(m3.gmm, demonstration_data(m3, d)) for d in demos],
                               direct.final("direct"), rtol=1e-10)


def test_protocol_grouping_options(data):
    wave, stop = _files(data, "wave"), _files(data, "stop")
    proc = run_cli("evaluate", "protocol", *wave, *stop, "-f", "json", "--methods", "direct")
    assert proc.returncode == 0, proc.stderr
    assert list(json.loads(proc.stdout)["gestures"]) == ["synthetic-0", "synthetic-3"]  # by file label
    proc = run_cli("evaluate", "protocol", *wave, "--gesture", "hello", "--gesture",
                   "bye=" + ",".join(stop), "-f", "json", "--methods", "direct")
    assert proc.returncode == 0, proc.stderr
    assert list(json.loads(proc.stdout)["gestures"]) == ["bye", "hello"]


def test_evaluate_model_shorthand_and_formats(data, tmp_path):
    demos = _files(data, "wave")
    model = fit_model([storage.read_demonstration(demos[0])], seed=0)
    path = tmp_path / "wave.h5"
    storage.write_model(model, path)
    short = run_cli("evaluate", str(path), *demos, "-f", "csv")
    long = run_cli("evaluate", "model", str(path), *demos, "-f", "csv")
    assert short.returncode == 0 and long.returncode == 0, short.stderr
    assert short.stdout == long.stdout
    rows = list(csv.DictReader(io.StringIO(short.stdout)))
    assert [r["demonstration"] for r in rows] == [*demos, "mean"]
    lls = [demonstration_log_likelihood(model, storage.read_demonstration(p)) for p in demos]
    assert [float(r["L"]) for r in rows[:-1]] == pytest.approx(lls, rel=1e-12)
    assert float(rows[-1]["L"]) == pytest.approx(np.mean(lls), rel=1e-12)
    plot = tmp_path / "repro.png"
    proc = run_cli("evaluate", str(path), *demos, "-f", "json", "--plot", str(plot))
    assert proc.returncode == 0, proc.stderr
    data_json = json.loads(proc.stdout)
    assert data_json["model"] == str(path) and data_json["mean_log_likelihood"] == pytest.approx(np.mean(lls))
    assert np.asarray(Image.open(plot).convert("L"), dtype=float).std() > 20


def test_clean_errors(data, tmp_path):
    wave = _files(data, "wave")
    assert_clean_error(run_cli("evaluate", "protocol", wave[0]), EXIT_DATA)
    proc = run_cli("evaluate", "protocol", *wave, "--methods", "batch,magic")
    assert_clean_error(proc, EXIT_USAGE)  # an invalid option value (issue 29)
    assert "magic" in proc.stderr
    proc = run_cli("evaluate", "protocol", *wave, "-o", str(tmp_path / "nowhere" / "x.csv"))
    assert_clean_error(proc, EXIT_OUTPUT)
    proc = run_cli("evaluate", "protocol", "--gesture", f"a={wave[0]},{wave[1]}", str(data / "stop"))
    assert_clean_error(proc, EXIT_DATA)
    assert "different numbers" in proc.stderr
    proc = run_cli("evaluate", str(tmp_path / "missing.h5"), wave[0])
    assert_clean_error(proc, EXIT_INPUT)
    assert list(tmp_path.iterdir()) == []
