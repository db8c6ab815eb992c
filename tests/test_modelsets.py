"""Model sets of ``evaluate protocol --save-models`` (gesturecli/modelsets.py): layout and the checks."""

from __future__ import annotations

import pytest

from gesturecli import modelsets
from gesturecli.errors import EXIT_USAGE, OutputError, UsageError


def test_a_model_goes_to_its_gestures_safe_folder(tmp_path):
    assert modelsets.model_set_path(tmp_path, "wave hello", "direct", 3) == tmp_path / "wave_hello" / "direct-3.h5"


def test_gestures_of_the_same_file_name_are_refused():
    modelsets.check_file_names(["wave", "stop", "wave-2"])  # distinct names pass
    with pytest.raises(UsageError, match=r"gestures 'wave hello' and 'wave/hello' would write the same files "
                                         r"\(wave_hello\)") as info:
        modelsets.check_file_names(["wave hello", "stop", "wave/hello"])
    assert info.value.exit_code == EXIT_USAGE


def test_a_gesture_folder_that_is_a_file_is_refused(tmp_path):
    (tmp_path / "wave").write_text("not a folder")
    with pytest.raises(UsageError, match="exists and is not a folder"):
        modelsets.check_model_sets(tmp_path, ["wave"], ["direct"])
    modelsets.check_model_sets(tmp_path, ["stop"], ["direct"])  # a folder still to be made passes


def test_a_model_path_that_is_a_folder_is_refused(tmp_path):
    (tmp_path / "wave" / "direct-1.h5").mkdir(parents=True)
    with pytest.raises(OutputError, match="direct-1.h5"):
        modelsets.check_model_sets(tmp_path, ["wave"], ["batch", "direct"])
    modelsets.check_model_sets(tmp_path, ["wave"], ["batch"])  # batch-1.h5 is free
