"""What the commands print on standard output when it is not a terminal (docs/cli.md#output)."""

from __future__ import annotations

import pytest

from conftest import ROOT, run_cli

BOXES = set("┏┓┗┛┃━│─┡┩╇╋┳┻┼")


def test_inspect_prints_plain_columns_when_piped():
    """Piped, inspect's tables are plain text as info's, classify's and robot's are (they were
    rich's boxes whatever the output), and each row can be split on whitespace."""
    bag = ROOT / "sample_data" / "02-stop-clock-foul" / "4-joints.bag"
    if not bag.exists():
        pytest.skip("sample_data/ is not there")
    proc = run_cli("inspect", bag)
    assert proc.returncode == 0, proc.stderr
    assert not BOXES & set(proc.stdout), proc.stdout
    lines = proc.stdout.splitlines()
    assert lines[0] == f"{bag} (rosbag)"
    rows = [ln.split() for ln in lines if ln.startswith("/joint_states")]
    assert len(rows) == 1 and rows[0][1] == "sensor_msgs/JointState", proc.stdout
    assert int(rows[0][2]) == 2733  # the message count of sample_data/README.md


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    from dataclasses import replace

    from synthetic import synthetic_demonstration

    from gesturecli import storage

    d = tmp_path_factory.mktemp("output")
    storage.write_demonstration(replace(synthetic_demonstration(1, seed=0, n_samples=80), gesture="wave"),
                                d / "d.h5")
    proc = run_cli("fit", d / "d.h5", "-o", d / "m.h5", "--seed", "1")
    assert proc.returncode == 0, proc.stderr
    return d / "m.h5"


@pytest.mark.parametrize("unbuffered", ["1", None])
def test_a_reader_that_goes_away_ends_the_command_quietly(model, unbuffered):
    """`reproduce -o - | head -1` of 4 MB (a pipe holds 64 kB): exit 0 and nothing on stderr, with or without
    PYTHONUNBUFFERED (set by many CI images). Unbuffered, Python's text layer ignored the short
    write the closed pipe gave, so the command said "wrote standard output: 5000 points"."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONUNBUFFERED", "GESTURECLI_DEBUG")}
    if unbuffered:
        env["PYTHONUNBUFFERED"] = unbuffered
    p = subprocess.Popen([sys.executable, "-m", "gesturecli", "reproduce", str(model), "-o", "-",
                          "--steps", "5000"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    first = p.stdout.readline()
    p.stdout.close()
    err = p.stderr.read().decode()
    assert p.wait(timeout=120) == 0, err
    assert first.startswith(b"# gesturecli ") and err == ""


def test_unbuffered_standard_output_carries_the_same_bytes(model):
    full = {}
    for unbuffered in ("1", ""):
        proc = run_cli("reproduce", model, "-o", "-", "--steps", "3000", env={"PYTHONUNBUFFERED": unbuffered})
        assert proc.returncode == 0, proc.stderr
        full[unbuffered] = proc.stdout
    assert full["1"] == full[""] and len(full[""].splitlines()) == 3002  # comment, header, 3000 rows
