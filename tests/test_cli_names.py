"""Paths the operating system refuses (a name too long, a link loop): the user's error, never an
internal one (docs/cli.md#exit-codes: 3 for an input, 7 for an output)."""

from __future__ import annotations

import errno
import os
from dataclasses import replace

import pytest
from synthetic import synthetic_demonstration

from gesturecli import storage
from gesturecli.errors import EXIT_INPUT, EXIT_INTERNAL, EXIT_OUTPUT, EXIT_USAGE

from conftest import assert_clean_error, run_cli

LONG = "x" * 300  # beyond the 255 bytes of a file name on every usual filesystem


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    d = tmp_path_factory.mktemp("names")
    demo = replace(synthetic_demonstration(1, seed=0, n_samples=80), gesture="wave")
    storage.write_demonstration(demo, d / "d.h5")
    proc = run_cli("fit", d / "d.h5", "-o", d / "m.h5", "--seed", "1")
    assert proc.returncode == 0, proc.stderr
    (d / "loop1").symlink_to("loop2")
    (d / "loop2").symlink_to("loop1")
    return d


# Each of these reached an is_dir()/is_file()/resolve() before the command checked the path, and
# was "internal error: OSError: [Errno 36] File name too long" (or RuntimeError: Symlink loop), exit 1.
CASES = [
    ("classify d.h5 {L}.h5", EXIT_INPUT),
    ("classify --batch {L} m.h5", EXIT_INPUT),
    ("spot --batch {L} m.h5", EXIT_INPUT),
    ("classify --batch loop1 m.h5", EXIT_INPUT),
    ("ingest {L}.csv -o o.h5", EXIT_INPUT),
    ("ingest {L} -o o.h5", EXIT_INPUT),
    ("ingest d.h5 --skeleton {L}.toml -o o.h5", EXIT_INPUT),
    ("skeleton {L}.toml", EXIT_INPUT),
    ("robot --robot {L}.urdf", EXIT_INPUT),
    ("robot --model {L}.h5", EXIT_INPUT),
    ("evaluate protocol {L}.h5 d.h5", EXIT_INPUT),
    ("render m.h5 -o o.gif --joint-map {L}.toml", EXIT_INPUT),
    ("render m.h5 -o {L}.gif", EXIT_OUTPUT),
    ("render m.h5 --output={L}.gif", EXIT_OUTPUT),
    ("render m.h5 -o {L}/", EXIT_OUTPUT),
]


@pytest.mark.parametrize(("command", "code"), CASES, ids=[c for c, _ in CASES])
def test_a_path_the_system_refuses_is_named_with_its_exit_code(work, command, code):
    before = sorted(os.listdir(work))
    proc = run_cli(*command.format(L=LONG).split(), cwd=work)
    assert_clean_error(proc, code)
    assert "internal error" not in proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert ("loop1" in last) or (LONG in last), last
    assert proc.stdout == ""
    assert sorted(os.listdir(work)) == before


def test_an_os_error_about_another_file_stays_an_internal_error(capsys):
    """Only a path the user gave is theirs: an error about a file gesturecli chose is a bug."""
    from gesturecli.cli.runtime import _failure_code

    args = ["render", "m.h5", "-o", "out/x.gif"]
    assert _failure_code(OSError(errno.ENAMETOOLONG, "File name too long", "/usr/share/x"), False, args) \
        == EXIT_INTERNAL
    assert "internal error" in capsys.readouterr().err
    assert _failure_code(OSError(errno.ENAMETOOLONG, "File name too long", "out/x.gif"), False, args) \
        == EXIT_OUTPUT
    assert _failure_code(OSError(errno.ELOOP, "Too many levels", "./m.h5"), False, args) == EXIT_INPUT
    assert capsys.readouterr().err.splitlines() == [
        "error: cannot write out/x.gif: File name too long", "error: cannot read m.h5: Too many levels"]


@pytest.mark.parametrize("option", ["--plot", "--save-models"])
def test_an_output_folder_that_is_an_input_is_named_as_its_option(work, option):
    """`evaluate protocol FOLDER --save-models FOLDER` said '-o FOLDER is the input FOLDER'."""
    demos = work / f"demos{option}"
    demos.mkdir()
    for i in (1, 2):
        (demos / f"{i}.h5").write_bytes((work / "d.h5").read_bytes())
    proc = run_cli("evaluate", "protocol", demos, option, demos, "-q")
    assert_clean_error(proc, EXIT_USAGE)
    assert proc.stderr.startswith(f"error: {option} {demos} is the input"), proc.stderr
    assert sorted(p.name for p in demos.iterdir()) == ["1.h5", "2.h5"]


def test_a_missing_calibration_recording_is_refused_before_any_work(tmp_path):
    """`ingest joints.csv --calibration missing.csv` wrote the demonstration and said nothing (a joint
    log is not calibrated, so the file was never opened): a typo went unseen."""
    log = tmp_path / "joints.csv"
    log.write_text("time,l_elbow_flexion\n" + "".join(f"{i / 100},{0.01 * i}\n" for i in range(50)))
    proc = run_cli("ingest", log, "-o", tmp_path / "d.h5", "--calibration", tmp_path / "missing.csv")
    assert_clean_error(proc, EXIT_INPUT)
    assert proc.stderr.strip() == f"error: --calibration recording {tmp_path / 'missing.csv'} does not exist"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["joints.csv"]
