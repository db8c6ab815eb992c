"""The permanent bad-input campaign (issue 16) through the real CLI: a table of cases and properties.

Each case runs ``python -m gesturecli`` in a fresh copy of a small work folder and must end with
its documented exit code, one ``error:`` line and no traceback, damage no input, leave no partial
output and no temporary (see ``tests/campaign.py``). ``benchmarks/campaign.py`` prints the figures.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time

import pytest
from campaign import CASES, IS_ROOT, TEMP, Case, build_fixture, immutable_supported, judge, prepare, snapshot
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from gesturecli.errors import EXIT_DATA, EXIT_INTERRUPTED, EXIT_NUMERICAL, EXIT_OUTPUT, EXIT_TERMINATED, EXIT_USAGE

from conftest import assert_clean_error, run_cli


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    return build_fixture(tmp_path_factory.mktemp("campaign") / "base")


def _check(case: Case, base, tmp_path) -> None:
    if case.root_skip and IS_ROOT:
        pytest.skip("permissions are not enforced for root")
    if case.setup is not None and not immutable_supported(tmp_path):
        pytest.skip("chattr +i is not supported here")
    work = prepare(base, tmp_path / "w")
    v = judge(case, work)
    assert v.ok, (case.name, v.code, v.problems, v.tracebacks, v.damaged, v.partial, v.temporaries, v.classes,
                  v.stderr)


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_case(case, base, tmp_path):
    _check(case, base, tmp_path)


def test_table_covers_every_command():
    commands = {c.command for c in CASES}
    assert commands >= {"fit", "reproduce", "info", "update", "classify", "evaluate", "evaluate protocol",
                        "render", "ingest", "skeleton", "sample-data"}


# ----------------------------------------------------------------------------- properties

PROPS = settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
_numbers = st.one_of(
    st.integers(-(2**70), 2**70).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["nan", "-inf", "inf", "0", "-0", "1e400", "", "x", "0x10"]),
)


@PROPS
@given(option=st.sampled_from(["--seed", "--max-iter", "--tol", "--reg-covar", "--variance", "--kmax",
                               "--steps", "--latent-dims", "--components"]), value=_numbers)
def test_fit_option_values_never_crash(base, tmp_path_factory, option, value):
    # Valid --steps from 1,000 on are slow, not wrong: BIC fits K up to 20 on 2 T points, with 10
    # k-means starts each (T = 8,693 took 3.7 minutes on the 2-core machine), past the timeout.
    assume(not (option == "--steps" and value.lstrip("-").isdigit() and 1000 < int(value) <= 10_000))
    work = prepare(base, tmp_path_factory.mktemp("prop") / "w")
    case = Case("fit", ("fit", "d1.h5", "d2.h5", "-o", "o.h5", "--steps", "30", "-q", option, value), 0,
                outputs=("o.h5",))
    v = judge(case, work, timeout=180)
    assert v.code in (0, EXIT_USAGE, EXIT_DATA, EXIT_NUMERICAL), (v.code, v.stderr)
    assert not (v.tracebacks or v.damaged or v.partial or v.temporaries), (v.stderr, v.damaged, v.partial)


@PROPS
@given(name=st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00/"),
                    min_size=0, max_size=300))
def test_any_output_name_is_written_or_refused_cleanly(base, tmp_path_factory, name):
    work = prepare(base, tmp_path_factory.mktemp("prop") / "w")
    case = Case("reproduce", ("reproduce", "m.h5", "-o", name, "--steps", "5", "-q"), 0, outputs=(name,))
    v = judge(case, work)
    assert v.code in (0, EXIT_USAGE, EXIT_OUTPUT), (v.code, v.stderr)
    assert not (v.tracebacks or v.partial or v.temporaries), (v.stderr, v.partial, v.temporaries)
    assert not [d for d in v.damaged if d != name], v.damaged


def test_sample_data_replaces_only_its_own_files(tmp_path):
    out = tmp_path / "sd"
    args = ("sample-data", out, "--gestures", "1", "-q")
    assert run_cli(*args).returncode == 0
    first = snapshot(out)
    (out / "01-cancel-score" / "notes.txt").write_text("mine\n")
    proc = run_cli(*args)
    assert proc.returncode == 0, proc.stderr
    after = snapshot(out)
    assert after.pop("01-cancel-score/notes.txt")
    assert after == first  # the same bytes again, the user's file kept
    xsens = next(p for p in (out / "01-cancel-score").iterdir() if p.is_dir())
    (xsens / "mine.txt").write_text("mine\n")
    before = snapshot(out)
    proc = run_cli(*args)
    assert_clean_error(proc, EXIT_OUTPUT)
    assert "did not write" in proc.stderr
    assert snapshot(out) == before  # all or nothing: not one file regenerated
    assert not [p for p in out.rglob("*") if TEMP.match(p.name)]


def test_dead_writers_temporaries_are_removed_live_ones_kept(base, tmp_path):
    from gesturecli import fileio

    work = prepare(base, tmp_path / "w")
    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True).stdout.strip()
    live = fileio.temp_name(work / "r.csv")  # this test's own process: alive
    dead = live.replace(f"p{os.getpid()}.", f"p{gone}.")
    mine = fileio._owner_hashes()[0]
    host = "ffff" if mine != "ffff" else "0000"
    other_host = dead.replace(f".{mine}", f".{host}", 1)  # another machine sharing the folder
    for name in (live, dead, other_host):
        (work / name).write_text("left by a writer\n")
    proc = run_cli("reproduce", work / "m.h5", "-o", work / "r.csv", "-q")
    assert proc.returncode == 0, proc.stderr
    left = {n for n in os.listdir(work) if TEMP.match(n)}
    assert left == {live, other_host}, left


# ----------------------------------------------------------------------------- interruptions


def _gesturecli(*args, cwd):
    env = dict(os.environ)
    env.pop("GESTURECLI_DEBUG", None)
    return subprocess.Popen([sys.executable, "-m", "gesturecli", *args], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.slow
def test_protocol_interrupted_leaves_nothing(base, tmp_path):
    import shutil

    work = prepare(base, tmp_path / "w")
    before = set(os.listdir(work))
    args = ("evaluate", "protocol", "d1.csv", "d2.csv", "d3.csv", "--steps", "60", "-f", "json",
            "-o", "p.json", "--plot", "figs", "--save-models", "sm", "-q")

    def clean():
        for name in ("p.json", "figs", "sm"):
            p = work / name
            shutil.rmtree(p) if p.is_dir() else p.unlink()

    start = time.perf_counter()
    proc = _gesturecli(*args, cwd=work)
    _, err = proc.communicate(timeout=120)
    duration = time.perf_counter() - start
    assert proc.returncode == 0, err
    clean()
    # Ctrl-C early, mid-way, and around the end: while the outputs are renamed and while Python
    # shuts down (where the default SIGINT action is back and a late signal used to kill it, -2)
    for fraction in (0.4, 0.7, 0.9, 0.95, 0.98, 1.0, 1.02, 1.05):
        proc = _gesturecli(*args, cwd=work)
        time.sleep(duration * fraction)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        if proc.returncode == 0:  # finished before the signal: all outputs, then clean up for the next trial
            assert {"p.json", "figs", "sm"} <= set(os.listdir(work))
            clean()
            continue
        assert proc.returncode == EXIT_INTERRUPTED, (fraction, err)
        assert set(os.listdir(work)) == before, set(os.listdir(work)) ^ before


@pytest.mark.slow
@pytest.mark.parametrize("jobs", ["1", "2"])
def test_protocol_terminated_leaves_nothing(base, tmp_path, jobs):
    """SIGTERM to the process group (a batch queue's time limit, ``timeout``, ``kill``) stops the
    command as Ctrl-C does: exit 143, no output, no temporary, no worker left running; or, when it
    came after the end, the command's own success with every output."""
    import shutil

    work = prepare(base, tmp_path / "w")
    before = set(os.listdir(work))
    args = ("evaluate", "protocol", "d1.csv", "d2.csv", "d3.csv", "--steps", "60", "-f", "json",
            "-o", "p.json", "--plot", "figs", "--save-models", "sm", "-q", "--jobs", jobs)
    env = dict(os.environ)
    env.pop("GESTURECLI_DEBUG", None)

    def start():
        return subprocess.Popen([sys.executable, "-m", "gesturecli", *args], cwd=work, env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                start_new_session=True)

    t0 = time.perf_counter()
    proc = start()
    _, err = proc.communicate(timeout=120)
    duration = time.perf_counter() - t0
    assert proc.returncode == 0, err
    stopped = 0
    for fraction in (0.5, 0.8, 0.95, 1.0, 1.05):
        for name in ("p.json", "figs", "sm"):
            p = work / name
            if p.exists():
                shutil.rmtree(p) if p.is_dir() else p.unlink()
        proc = start()
        time.sleep(duration * fraction)
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
        with contextlib.suppress(ProcessLookupError):  # no worker outlives the command
            os.killpg(proc.pid, 0)
            pytest.fail(f"a process of the group is still running after exit {proc.returncode}")
        if proc.returncode == 0:
            assert {"p.json", "figs", "sm"} <= set(os.listdir(work))
            continue
        stopped += 1
        assert proc.returncode == EXIT_TERMINATED, (fraction, err)
        assert err.strip().endswith("terminated: no output was written"), err
        assert set(os.listdir(work)) == before, set(os.listdir(work)) ^ before
    assert stopped >= 1  # the early signals came while it worked


@pytest.mark.slow
def test_kill_9_temporaries_are_removed_by_the_next_update(base, tmp_path):
    work = prepare(base, tmp_path / "w")
    left = 0
    for k in range(10):
        proc = _gesturecli("update", "m.h5", "d3.h5", "--method", "generative", "--samples", "20", "-q",
                           "--force", cwd=work)
        time.sleep(0.35 + 0.03 * k)
        proc.kill()
        proc.wait()
        left += sum(1 for n in os.listdir(work) if TEMP.match(n))
    done = subprocess.run([sys.executable, "-m", "gesturecli", "update", "m.h5", "d3.h5", "-q"], cwd=work,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert [n for n in os.listdir(work) if TEMP.match(n)] == []
