"""The protocol's inputs (gesturecli/protocol_inputs.py): files, folders and named groups into gestures.

The library names its parameters (``gestures``, ``gesture``, ``shard``); ``evaluate protocol``
says its options instead, with the messages it gave when the grouping lived in the command line.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from helpers import run_in_process
from synthetic import synthetic_demonstration

from gesturecli import storage
from gesturecli.errors import EXIT_DATA, EXIT_USAGE, DataError, ParameterError, SettingError
from gesturecli.protocol_inputs import protocol_groups


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    """Folders wave/ (gesture label synthetic-0) and stop/ (synthetic-3), two CSV files each."""
    root = tmp_path_factory.mktemp("protocol_inputs")
    for name, g in (("wave", 0), ("stop", 3)):
        (root / name).mkdir()
        for s in range(2):
            storage.write_demonstration(synthetic_demonstration(g, seed=s, n_samples=40),
                                        root / name / f"{name}-{s + 1}.csv")
    return root


def _labels(groups):
    return {g: [Path(label).name for label, _ in pairs] for g, pairs in groups.items()}


def test_folders_named_groups_and_loose_files(data):
    wave, stop = sorted((data / "wave").iterdir()), sorted((data / "stop").iterdir())
    groups = protocol_groups([data / "stop"], [("hello", [data / "wave"])])
    assert list(groups) == ["hello", "stop"]  # named groups first, then folders, in the order given
    assert _labels(groups) == {"hello": ["wave-1.csv", "wave-2.csv"], "stop": ["stop-1.csv", "stop-2.csv"]}
    read = groups["stop"][1][1]
    np.testing.assert_array_equal(read.angles, storage.read_demonstration(stop[1]).angles)
    # loose files: by the label each holds, or all under one name
    assert _labels(protocol_groups([*wave, *stop])) == {"synthetic-0": ["wave-1.csv", "wave-2.csv"],
                                                        "synthetic-3": ["stop-1.csv", "stop-2.csv"]}
    assert list(protocol_groups([*wave, stop[0]], gesture="all")) == ["all"]


def test_refusals_name_the_parameter(data):
    wave = sorted((data / "wave").iterdir())
    with pytest.raises(ParameterError, match=r"^gestures 'wave' is given twice; give each gesture once$") as e:
        protocol_groups([data / "wave"], [("wave", wave)])
    assert e.value.parameter == "gestures" and not isinstance(e.value, SettingError)
    with pytest.raises(ParameterError, match=r"^gesture solo names DEMO files, but none was given") as e:
        protocol_groups([data / "stop"], gesture="solo")
    assert e.value.parameter == "gesture"
    with pytest.raises(ParameterError, match=r"^shard 1/3: 2 gesture\(s\) leave this shard empty") as e:
        protocol_groups([data / "wave", data / "stop"], shard=(1, 3))
    assert e.value.parameter == "shard"
    with pytest.raises(DataError, match="no demonstration given"):
        protocol_groups([])
    # shard 3 of 3 of the sorted names (stop, wave): wave
    assert list(protocol_groups([data / "wave", data / "stop"], shard=(3, 3))) == ["wave"]


@pytest.mark.parametrize(
    "args, code, message",
    [
        (("{wave}", "--gesture", "wave={wave}/wave-1.csv"), EXIT_USAGE,
         "error: --gesture 'wave' is given twice; give each gesture once"),
        (("{stop}", "--gesture", "solo"), EXIT_USAGE,
         "error: --gesture solo names DEMO files, but none was given (folders are named after themselves)"),
        (("{wave}", "{stop}", "--shard", "1/3"), EXIT_USAGE,
         "error: --shard 1/3: 2 gesture(s) leave this shard empty; use at most 2 shards"),
        (("--gesture", "a="), EXIT_USAGE, "error: --gesture 'a=': expected NAME=FILE[,FILE...]"),
        (("{wave}", "--gesture", "a", "--gesture", "b"), EXIT_USAGE,
         "error: --gesture NAME without '=' names the DEMO files and may be given once, got a, b; "
         "use --gesture NAME=FILE,FILE for more groups"),
        ((), EXIT_DATA, "error: no demonstration given: pass DEMO files, folders, or --gesture NAME=FILE,..."),
    ],
)
def test_the_command_line_says_its_options(data, args, code, message):
    args = [a.format(wave=data / "wave", stop=data / "stop") for a in args]
    rc, _, err = run_in_process("evaluate", "protocol", *args, "-q")
    assert rc == code, err
    assert err.strip().splitlines()[-1] == message
