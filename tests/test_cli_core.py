"""The core commands through the real command line: results and every error case."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace

import numpy as np
import pytest
from synthetic import synthetic_demonstration

from gesturecli import storage
from gesturecli.errors import (
    EXIT_DATA,
    EXIT_INPUT,
    EXIT_NOT_RECOGNISED,
    EXIT_OUTPUT,
    EXIT_USAGE,
)

from conftest import ROOT, assert_clean_error, run_cli


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    paths = []
    for s in range(3):
        demo = replace(synthetic_demonstration(1, seed=s, n_samples=120), gesture="wave")
        p = d / f"wave-{s}.{'csv' if s == 0 else 'h5'}"
        storage.write_demonstration(demo, p)
        paths.append(p)
    other = replace(synthetic_demonstration(3, seed=0), gesture="stop")
    storage.write_demonstration(other, d / "stop-0.h5")
    model = d / "wave.h5"
    proc = run_cli("fit", paths[0], "-o", model, "--seed", "1")
    assert proc.returncode == 0, proc.stderr
    return {"dir": d, "demos": paths, "other": d / "stop-0.h5", "model": model}


def test_version_and_help():
    from gesturecli import __version__

    proc = run_cli("--version")
    assert proc.returncode == 0 and proc.stdout.strip() == f"gesturecli {__version__}"
    main = run_cli()
    assert "fit" in main.stdout and "update" in main.stdout


def _all_commands():
    import typer.main

    from gesturecli.cli import app

    def walk(group, prefix):
        for name, cmd in sorted(group.commands.items()):
            if getattr(cmd, "hidden", False):
                continue
            if hasattr(cmd, "commands"):  # a group: its help lists its commands
                yield from walk(cmd, (*prefix, name))
            else:
                yield (*prefix, name)

    return list(walk(typer.main.get_command(app), ()))


@pytest.mark.parametrize("command", _all_commands(), ids=" ".join)
def test_every_command_has_help_with_an_example(command):
    proc = run_cli(*command, "--help")
    assert proc.returncode == 0, proc.stderr
    assert "Example" in proc.stdout and "gesturecli " + command[0] in proc.stdout, proc.stdout


def test_python_m_and_console_script_agree(files):
    script = os.path.join(os.path.dirname(sys.executable), "gesturecli")
    if not os.path.exists(script):
        pytest.skip("console script not installed (package not installed in this environment)")
    proc = subprocess.run([script, "info", str(files["model"]), "--json"], capture_output=True, text=True)
    assert proc.returncode == 0
    assert json.loads(proc.stdout) == json.loads(run_cli("info", files["model"], "--json").stdout)


def test_fit_info_json(files):
    proc = run_cli("info", files["model"], "--json")
    assert proc.returncode == 0, proc.stderr
    info = json.loads(proc.stdout)
    assert info["n_points"] == 100 and info["n_demonstrations"] == 1
    assert info["gesture"] == "wave"
    assert info["retained_variance"] >= 0.98
    assert info["bic"]["chosen"] == info["n_components"]
    assert len(info["history"]) == 1 and info["history"][0]["method"] == "batch"
    assert info["history"][0]["sha256"] == storage.file_sha256(files["demos"][0])
    human = run_cli("info", files["model"])
    assert human.returncode == 0 and "BIC" in human.stdout and "history" in human.stdout


def test_fit_fixed_components_and_latent(files, tmp_path):
    out = tmp_path / "m.h5"
    proc = run_cli("fit", *files["demos"][:2], "-o", out, "--components", "3", "--latent-dims", "2",
                   "--steps", "80")
    assert proc.returncode == 0, proc.stderr
    info = json.loads(run_cli("info", out, "--json").stdout)
    assert (info["n_components"], info["latent_dims"], info["steps"], info["n_points"]) == (3, 2, 80, 160)
    assert info["bic"] is None


def test_reproduce_csv_and_h5(files, tmp_path):
    for suffix, kind in ((".csv", "paper"), (".h5", "exact")):
        out = tmp_path / f"traj{suffix}"
        proc = run_cli("reproduce", files["model"], "-o", out, "--covariance", kind, "--steps", "50")
        assert proc.returncode == 0, proc.stderr
        time_s, names, angles, _ = storage.read_trajectory(out)
        assert angles.shape == (50, 16) and len(names) == 16
        assert time_s[0] == 0.0 and time_s[-1] > 1.0
    header = (tmp_path / "traj.csv").read_text().splitlines()[1].split(",")
    assert header[0] == "time" and header[32] == "r_hand_std" and len(header) == 1 + 4 * 16
    assert header[33] == "waist_yaw_vel" and header[-1] == "r_hand_acc"


def test_update_and_classify(files, tmp_path):
    model = tmp_path / "wave.h5"
    model.write_bytes(files["model"].read_bytes())
    proc = run_cli("update", model, files["demos"][1], "--method", "direct")
    assert proc.returncode == 0, proc.stderr
    proc = run_cli("update", model, files["demos"][2], "--method", "generative", "--seed", "2")
    assert proc.returncode == 0, proc.stderr
    assert "alpha = 0.3333, n1 = 2 of 5" in proc.stderr
    info = json.loads(run_cli("info", model, "--json").stdout)
    assert info["n_demonstrations"] == 3 and info["n_points"] == 300
    assert [h["method"] for h in info["history"]] == ["batch", "direct", "generative"]
    out = tmp_path / "copy.h5"
    before = model.read_bytes()
    proc = run_cli("update", model, files["demos"][1], "-o", out)
    assert proc.returncode == 0 and model.read_bytes() == before and out.exists()
    # Classification among two models, one per gesture.
    stop = tmp_path / "stop.h5"
    assert run_cli("fit", files["other"], "-o", stop).returncode == 0
    proc = run_cli("classify", files["demos"][1], model, stop, "--json")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result["best_gesture"] == "wave"
    assert result["scores"][0]["log_likelihood"] > result["scores"][1]["log_likelihood"]
    folder = run_cli("classify", files["demos"][1], tmp_path)
    assert folder.returncode == 0 and "wave" in folder.stdout
    # Nothing recognised: exit code 6.
    proc = run_cli("classify", files["demos"][1], stop, "--min-loglik", "1e6")
    assert proc.returncode == EXIT_NOT_RECOGNISED


def test_update_refuses_unrecognised(files, tmp_path):
    model = tmp_path / "wave.h5"
    model.write_bytes(files["model"].read_bytes())
    before = model.read_bytes()
    proc = run_cli("update", model, files["other"])
    assert_clean_error(proc, EXIT_NOT_RECOGNISED)
    assert "does not recognise" in proc.stderr and "--force" in proc.stderr
    assert model.read_bytes() == before
    assert run_cli("update", model, files["other"], "--force").returncode == 0


def _no_output(tmp_path, name="out.h5"):
    return not (tmp_path / name).exists() and not list(tmp_path.glob(".*.tmp"))


def test_error_missing_file(tmp_path):
    proc = run_cli("fit", tmp_path / "nope.csv", "-o", tmp_path / "out.h5")
    assert_clean_error(proc, EXIT_INPUT)
    assert "does not exist" in proc.stderr and _no_output(tmp_path)


def test_error_unreadable_file(tmp_path):
    bad = tmp_path / "bad.h5"
    bad.write_bytes(b"\x00\x01garbage")
    proc = run_cli("fit", bad, "-o", tmp_path / "out.h5")
    assert_clean_error(proc, EXIT_INPUT)
    assert _no_output(tmp_path)
    proc = run_cli("info", bad)
    assert_clean_error(proc, EXIT_INPUT)


def test_error_nan_in_data(tmp_path):
    demo = synthetic_demonstration(0)
    angles = demo.angles.copy()
    path = tmp_path / "nan.csv"
    storage.write_demonstration(demo, path)
    lines = path.read_text().splitlines()
    # Put a NaN in a recorded joint of data row 10 (header lines start with '#').
    first = next(i for i, ln in enumerate(lines) if ln.startswith("time"))
    cells = lines[first + 10].split(",")
    cells[3] = "nan"
    lines[first + 10] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    assert angles.shape[1] == 16
    proc = run_cli("fit", path, "-o", tmp_path / "out.h5")
    assert proc.returncode == EXIT_DATA or proc.returncode == EXIT_INPUT
    # An all-NaN column is "not recorded"; a single NaN in a recorded joint is an error.
    assert_clean_error(proc, proc.returncode)
    assert _no_output(tmp_path)
    inf = tmp_path / "inf.csv"
    inf.write_text("time,a,b\n0,0,1\n1,inf,2\n2,1,3\n")
    proc = run_cli("fit", inf, "-o", tmp_path / "out.h5")
    assert_clean_error(proc, EXIT_DATA)
    assert "NaN or Inf" in proc.stderr


def test_error_different_joints(files, tmp_path):
    other = tmp_path / "other.csv"
    other.write_text("time,a,b\n0,0,1\n1,1,2\n2,1,3\n")
    proc = run_cli("fit", files["demos"][0], other, "-o", tmp_path / "out.h5")
    assert_clean_error(proc, EXIT_DATA)
    assert "no recorded joint in common" in proc.stderr and _no_output(tmp_path)
    proc = run_cli("update", files["model"], other)
    assert_clean_error(proc, EXIT_DATA)
    assert "recorded none of the model's joints" in proc.stderr


def test_error_too_few_points(files, tmp_path):
    proc = run_cli("fit", files["demos"][0], "-o", tmp_path / "out.h5", "--components", "8",
                   "--steps", "20")
    assert_clean_error(proc, EXIT_DATA)
    assert "fewer than the" in proc.stderr and _no_output(tmp_path)


def test_error_output_in_missing_folder(files, tmp_path):
    proc = run_cli("fit", files["demos"][0], "-o", tmp_path / "missing" / "out.h5")
    assert_clean_error(proc, EXIT_OUTPUT)
    assert "does not exist" in proc.stderr
    proc = run_cli("reproduce", files["model"], "-o", tmp_path / "missing" / "t.csv")
    assert_clean_error(proc, EXIT_OUTPUT)


def test_error_constant_posture(tmp_path):
    flat = tmp_path / "flat.csv"
    flat.write_text("time,a,b\n" + "".join(f"{t},0.5,0.2\n" for t in range(20)))
    proc = run_cli("fit", flat, "-o", tmp_path / "out.h5")
    assert_clean_error(proc, EXIT_DATA)
    assert "do not vary" in proc.stderr


def test_usage_errors_exit_2(files):
    proc = run_cli("fit", files["demos"][0])  # no -o
    assert proc.returncode == EXIT_USAGE and "Traceback" not in proc.stderr
    proc = run_cli("reproduce", files["model"], "-o", "x.csv", "--covariance", "nope")
    assert proc.returncode == EXIT_USAGE
    proc = run_cli("fit", files["demos"][0], "-o", "x.h5", "--components", "many")
    assert_clean_error(proc, EXIT_USAGE)  # an invalid option value is a usage error


@pytest.mark.parametrize("args, said", [
    (["--reg-fraction", "-1"], "--reg-fraction -1.0: must be between 0 and 1e+06"),
    (["--n-init", "0"], "--n-init 0: must be between 1 and 10000"),
    (["--reg-covar", "-1"], "--reg-covar -1.0: must be between 0 and 1e+06"),
    (["--latent-dims", "0"], "--latent-dims 0: must be between 1 and 1000"),
    (["--components", "0"], "--components 0: must be between 1 and 100"),
    (["--tol", "nan"], "--tol nan: must be a finite number"),
])
def test_fit_settings_out_of_range_exit_2_naming_the_option(tmp_path, args, said):
    """One door: FitSettings refuses the value with its parameter's name, the command line says
    which option that is and exits 2 (usage), before reading any demonstration."""
    missing = tmp_path / "not-read.h5"  # would be exit 3 if the demonstrations were read first
    proc = run_cli("fit", missing, "-o", tmp_path / "m.h5", *args)
    assert_clean_error(proc, EXIT_USAGE)
    assert proc.stderr == f"error: {said}\n"
    assert not (tmp_path / "m.h5").exists()


def test_settings_name_their_parameters_not_options():
    from gesturecli.defaults import FitSettings
    from gesturecli.errors import SettingError
    from gesturecli.evaluate import ProtocolSettings

    for kwargs, name in ((dict(n_latent=0), "n_latent"), (dict(reg_fraction=float("inf")), "reg_fraction"),
                         (dict(steps=2.5), "steps"), (dict(seed=-1), "seed"), (dict(kmax=True), "kmax")):
        with pytest.raises(SettingError) as err:
            FitSettings(**kwargs)
        assert err.value.parameter == name and str(err.value).startswith(f"{name} ")
        assert "--" not in str(err.value)
    with pytest.raises(SettingError) as err:
        ProtocolSettings(n_samples=0)
    assert err.value.parameter == "n_samples"
    s = FitSettings(tol=0, seed=np.uint64(3))  # normalised once: a float and an int
    assert type(s.tol) is float and type(s.seed) is int and s.seed == 3


def test_wrong_format_version(files, tmp_path):
    import h5py

    from gesturecli.storage import MODEL_FORMAT_VERSION

    future = tmp_path / "future.h5"
    future.write_bytes(files["model"].read_bytes())
    with h5py.File(future, "a") as f:
        f.attrs["format_version"] = MODEL_FORMAT_VERSION + 1
    proc = run_cli("info", future)
    assert_clean_error(proc, EXIT_INPUT)
    assert "newer" in proc.stderr and "upgrade gesturecli" in proc.stderr


def test_concurrent_updates_are_all_counted(files, tmp_path):
    model = tmp_path / "wave.h5"
    model.write_bytes(files["model"].read_bytes())
    env = dict(os.environ)
    procs = [
        subprocess.Popen([sys.executable, "-m", "gesturecli", "update", str(model), str(files["demos"][i % 3]),
                          "--method", "direct" if i % 2 else "generative", "--seed", str(i), "--force", "-q"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
        for i in range(8)
    ]
    for p in procs:
        _, err = p.communicate(timeout=120)
        assert p.returncode == 0, err
    m = storage.read_model(model)
    assert m.n_demonstrations == 9 and m.n_points == 900
    assert len(m.history) == 9
    assert m.gmm.cumulated_posteriors.sum() == pytest.approx(900.0)


def test_file_size_does_not_grow_with_updates(files, tmp_path):
    from gesturecli.incremental import update_model

    model = storage.read_model(files["model"])
    demo = storage.read_demonstration(files["demos"][1])
    sizes = []
    for i in range(50):
        model, _ = update_model(model, demo, "direct" if i % 2 else "generative", seed=i, force=True)
        path = tmp_path / "m.h5"
        storage.write_model(model, path)
        sizes.append(path.stat().st_size)
    # Only the history grows: one row of ~8 fields per update, well under 1 kB each.
    assert sizes[-1] - sizes[0] < 49 * 1024, sizes
    assert model.n_demonstrations == 51


@pytest.mark.slow
def test_kill_9_during_update_leaves_a_loadable_model(files, tmp_path):
    """kill -9 of `update` at random moments: the model is always the old or the new one."""
    rng = np.random.default_rng(0)
    model = tmp_path / "wave.h5"
    model.write_bytes(files["model"].read_bytes())
    def command(seed: int) -> list[str]:
        return [sys.executable, "-m", "gesturecli", "update", str(model), str(files["demos"][1]),
                "--method", "generative", "--seed", str(seed), "--force", "-q"]

    # The kill window is scaled to how long one whole update takes on this machine (so that the
    # trials hit both sides of the write however fast or loaded the machine is).
    t0 = time.perf_counter()
    subprocess.run(command(999), check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT)
    duration = time.perf_counter() - t0
    counts = set()
    for trial in range(50):
        before = storage.read_model(model).n_demonstrations
        p = subprocess.Popen(command(trial), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT)
        time.sleep(float(rng.uniform(0.1, 1.5)) * duration)
        p.send_signal(signal.SIGKILL)
        p.wait()
        after = storage.read_model(model)  # loadable, whole
        assert after.n_demonstrations in (before, before + 1)
        counts.add(after.n_demonstrations - before)
        assert after.gmm.cumulated_posteriors.sum() == pytest.approx(after.n_points)
    # Temporary files of killed writers are the only leftovers, never a broken model.
    assert all(p.name.startswith(".wave.h5.") or p.name in ("wave.h5", "wave.h5.lock")
               for p in tmp_path.iterdir())
    assert counts == {0, 1}, "the random kill moments should hit both before and after the write"


def test_short_commands_import_neither_scipy_nor_rich(files):
    """info, classify and update import no heavy library they do not use, and print their tables
    without rich when standard output is not a terminal; nor pydantic, which typer 0.29 would
    import to convert option values (pyproject.toml keeps typer < 0.29, docs/cli.md#start-up)."""
    code = ("import sys\n"
            "from gesturecli.cli import main\n"
            "try:\n    main(sys.argv[1:])\n"
            "except SystemExit:\n    pass\n"
            "print('|' + ','.join(sorted({m.split('.')[0] for m in sys.modules} & "
            "{'scipy', 'matplotlib', 'pybullet', 'rosbags', 'rich', 'pydantic'})))\n")
    model, demo = str(files["model"]), str(files["demos"][1])
    updated = str(files["dir"] / "updated.h5")
    for args in (["info", model], ["classify", demo, model], ["classify", demo, model, "--json"],
                 ["update", model, demo, "-q", "-o", updated]):
        proc = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True)
        assert proc.stdout.rsplit("|", 1)[1].strip() == "", (args, proc.stderr)


@pytest.mark.parametrize("chosen", [None, "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"])
def test_blas_runs_on_one_thread_unless_the_user_chose(files, chosen):
    """The command line starts OpenBLAS with one thread; a number of threads the user set is kept."""
    pytest.importorskip("threadpoolctl")  # installed with scikit-learn
    code = ("import sys\n"
            "from gesturecli.cli import main\n"
            "try:\n    main(sys.argv[1:])\n"
            "except SystemExit:\n    pass\n"
            "import os\n"
            "from threadpoolctl import threadpool_info\n"
            "print(os.environ.get('OPENBLAS_NUM_THREADS'), os.environ.get('OMP_NUM_THREADS'))\n"
            "print('|' + ','.join(str(i['num_threads']) for i in threadpool_info() "
            "if i['internal_api'] == 'openblas'))\n")
    env = {k: v for k, v in os.environ.items()
           if k not in ("OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS")}
    if chosen:
        env[chosen] = "2"
    proc = subprocess.run([sys.executable, "-c", code, "info", str(files["model"]), "--json"],
                          capture_output=True, text=True, env=env)
    # main leaves the environment as it found it (the pool it started keeps its one thread)
    assert proc.stdout.splitlines()[-2] == {None: "None None", "OPENBLAS_NUM_THREADS": "2 None",
                                            "OMP_NUM_THREADS": "None 2"}[chosen]
    threads = proc.stdout.rsplit("|", 1)[1].strip()
    if not threads:
        pytest.skip("numpy is not built on OpenBLAS")
    assert threads == ("2" if chosen else "1"), proc.stderr


def test_main_used_as_a_library_restores_what_it_changes(files, monkeypatch):
    """cli.main called in another program leaves the process as it found it: the SIGINT and SIGTERM handlers,
    warnings.showwarning and the warning filters, sys.unraisablehook and sys.stdout, whatever
    the command's end (success, an input error, an eager option, a usage error). The environment
    (OPENBLAS_NUM_THREADS) is checked in a fresh interpreter by the test below."""
    import warnings

    from gesturecli import cli

    def mine(signum, frame):  # noqa: ARG001
        pass

    def shown(*args, **kwargs):  # noqa: ARG001
        pass

    def hook(args):  # noqa: ARG001
        pass

    monkeypatch.setattr(warnings, "showwarning", shown)
    monkeypatch.setattr(sys, "unraisablehook", hook)
    filters, stdout = list(warnings.filters), sys.stdout
    try:
        for sigint, sigterm in ((signal.default_int_handler, signal.SIG_DFL), (mine, mine),
                                (signal.SIG_IGN, signal.SIG_IGN)):
            signal.signal(signal.SIGINT, sigint)
            signal.signal(signal.SIGTERM, sigterm)
            for args, code in ((["info", str(files["model"]), "--json"], 0),
                               (["info", str(files["dir"] / "missing.h5")], EXIT_INPUT),
                               (["--version"], 0), (["fit", "x.h5", "--kmax", "x"], EXIT_USAGE)):
                with pytest.raises(SystemExit) as done:
                    cli.main(args)
                assert done.value.code == code, args
                assert signal.getsignal(signal.SIGINT) is sigint, args
                assert signal.getsignal(signal.SIGTERM) is sigterm, args
                assert warnings.showwarning is shown and warnings.filters == filters, args
                assert sys.unraisablehook is hook and sys.stdout is stdout, args
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


def test_option_errors_name_the_option_and_the_value(files):
    """A value the option's type refuses is a usage error naming both (typer < 0.29 converts with
    its click's own types: "'3.5' is not a valid int.", where pydantic said "Input should be a
    valid integer")."""
    proc = run_cli("fit", files["demos"][0], "-o", files["dir"] / "x.h5", "--kmax", "3.5")
    assert proc.returncode == EXIT_USAGE
    assert "Invalid value for '--kmax': '3.5' is not a valid int" in proc.stderr
    proc = run_cli("fit", files["demos"][0], "-o", files["dir"] / "x.h5", "--variance", "abc")
    assert proc.returncode == EXIT_USAGE
    assert "Invalid value for '--variance': 'abc' is not a valid float" in proc.stderr
    proc = run_cli("reproduce", files["model"], "-o", files["dir"] / "x.csv", "--covariance", "foo")
    assert proc.returncode == EXIT_USAGE
    assert "'foo' is not one of 'paper', 'exact'" in proc.stderr


def test_control_characters_in_a_message_are_escaped(tmp_path):
    """A name or a file's bytes quoted in an error stay one printable line (no raw escape codes).

    A real MT Manager header mutated by the fuzz tests put a raw ``\\x1e`` in a message, which
    ``str.splitlines`` takes for a line break; an ESC would drive the terminal.
    """
    missing = tmp_path / "a\x1eb\x1b[31m.h5"
    proc = run_cli("info", missing)
    assert_clean_error(proc, EXIT_INPUT)
    assert proc.stderr.count("\n") == 1
    assert "a\\x1eb\\x1b[31m.h5" in proc.stderr
    assert "\x1e" not in proc.stderr and "\x1b" not in proc.stderr


def test_debug_shows_the_cause_of_an_error(tmp_path):
    """GESTURECLI_DEBUG=1 re-raises the error with its cause chained (raise ... from exc): the
    traceback shows the library's own exception beneath gesturecli's message."""
    bad = tmp_path / "results.json"
    bad.write_text("{not json", encoding="utf-8")
    plain = run_cli("evaluate", "merge", bad)
    assert_clean_error(plain, EXIT_INPUT)
    assert "not a JSON file" in plain.stderr
    debug = run_cli("evaluate", "merge", bad, env={"GESTURECLI_DEBUG": "1"})
    assert debug.returncode != 0
    assert "json.decoder.JSONDecodeError" in debug.stderr
    assert "The above exception was the direct cause of the following exception" in debug.stderr
    assert "gesturecli.errors.InputError" in debug.stderr
