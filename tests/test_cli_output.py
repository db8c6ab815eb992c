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
