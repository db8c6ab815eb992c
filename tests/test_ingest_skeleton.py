"""Skeleton files: shipped ones, validation errors, extends, stream matching."""

from __future__ import annotations

import textwrap

import pytest

from gesturecli.errors import InputError
from gesturecli.ingest.skeleton import load_skeleton, match_segment, tokens
from gesturecli.joints import ROBOT_JOINTS

MINIMAL = """
name = "mini"
[segments.torso]
aliases = ["chest"]
[segments.head]
[[joints]]
name = "neck"
proximal = "torso"
distal = "head"
dofs = [{ angle = "z", robot_joint = "head_pan" }]
"""


def write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def test_shipped_default_matches_robot_joints():
    s = load_skeleton("default")
    assert s.robot_joints == ROBOT_JOINTS
    assert len(s.used_segments) == 8
    assert str(s.heading) == "auto" and s.heading.method == "auto"
    assert load_skeleton(None).robot_joints == ROBOT_JOINTS


def test_shipped_mvn_maps_mvn_labels():
    s = load_skeleton("mvn")
    assert s.robot_joints == ROBOT_JOINTS
    assert s.sensors["T8"] == "torso"
    assert match_segment(s, ["LeftForeArm"]) == "left_forearm"
    assert match_segment(s, ["Pelvis"]) is None
    assert match_segment(s, ["LeftShoulder"]) is None


def test_minimal_file(tmp_path):
    s = load_skeleton(write(tmp_path, MINIMAL))
    assert s.name == "mini"
    assert s.robot_joints == ("head_pan",)
    assert s.joints[0].sequence == "XYZ"
    assert s.joints[0].dofs[0].sign == 1.0


@pytest.mark.parametrize("change,message", [
    (("[segments.head]", "[segments.head]\ncolour = 1"), r"unknown key\(s\) \['colour'\]"),
    (('distal = "head"', 'distal = "hed"'), "distal segment 'hed' is not declared"),
    (('angle = "z"', 'angle = "w"'), "'angle' must be one of"),
    (('robot_joint = "head_pan" }', 'robot_joint = "head_pan", sign = 2 }'), "sign must be 1 or -1"),
    (('name = "neck"', 'name = "neck"\nsequence = "XXZ"'), "sequence 'XXZ'"),
    (('dofs = [', 'dofs = []\nx = ['), "unknown key"),
    (('name = "mini"', 'name = "mini"\n[calibration]\nheading = "north"'), "heading must be"),
    (('[[joints]]', '[sensors]\n"00B421AF" = "leg"\n[[joints]]'), "'00B421AF' maps to 'leg'"),
    (('proximal = "torso"', 'proximal = "head"'), "same segment"),
])
def test_invalid_files_name_the_place(tmp_path, change, message):
    p = write(tmp_path, MINIMAL.replace(*change))
    with pytest.raises(InputError, match=message) as exc:
        load_skeleton(p)
    assert str(p) in str(exc.value)


def test_duplicate_robot_joint_and_cycle(tmp_path):
    dup = MINIMAL + """
[segments.arm]
[[joints]]
name = "arm"
proximal = "torso"
distal = "arm"
dofs = [{ angle = "x", robot_joint = "head_pan" }]
"""
    with pytest.raises(InputError, match="head_pan.*more than one joint"):
        load_skeleton(write(tmp_path, dup))
    cycle = MINIMAL + """
[[joints]]
name = "back"
proximal = "head"
distal = "torso"
dofs = [{ angle = "x", robot_joint = "waist_yaw" }]
"""
    with pytest.raises(InputError, match="cycle"):
        load_skeleton(write(tmp_path, cycle))


def test_syntax_error_and_missing_file(tmp_path):
    with pytest.raises(InputError, match="is not valid TOML"):
        load_skeleton(write(tmp_path, "name = [unclosed"))
    with pytest.raises(InputError, match="does not exist.*shipped skeletons"):
        load_skeleton("nosuch")


def test_extends_adds_sensor_mapping(tmp_path):
    p = write(tmp_path, """
        extends = "default"
        name = "lab"
        [sensors]
        "00B421AF" = "torso"
        [kinesthetic.rename]
        LSP = "l_shoulder_flexion"
        [[joints]]
        name = "left_wrist"
        proximal = "left_forearm"
        distal = "left_hand"
        dofs = [{ angle = "y", robot_joint = "l_hand", offset_deg = 10 }]
    """)
    s = load_skeleton(p)
    assert s.name == "lab"
    assert s.robot_joints == ROBOT_JOINTS
    assert match_segment(s, ["00b421af"]) == "torso"
    assert s.rename == {"LSP": "l_shoulder_flexion"}
    wrist = next(j for j in s.joints if j.name == "left_wrist")
    assert wrist.dofs[0].axis == "y"
    assert wrist.dofs[0].offset == pytest.approx(0.17453292519943295)
    loop = write(tmp_path, 'extends = "loop.toml"\n', "loop.toml")
    with pytest.raises(InputError, match="loops back"):
        load_skeleton(loop)


def test_stream_matching_by_alias():
    s = load_skeleton("default")
    assert tokens("/imu/LeftUpperArm/data") == ("imu", "left", "upper", "arm", "data")
    assert match_segment(s, ["/imu/left_upper_arm/data"]) == "left_upper_arm"
    assert match_segment(s, ["wave_r_hand_00B421AF"]) == "right_hand"
    assert match_segment(s, ["chest"]) == "torso"
    assert match_segment(s, ["00B421AF", "MT_trial_00B421AF"]) is None
    with pytest.raises(InputError, match="equally"):
        match_segment(s, ["left_hand_right_hand"])


def test_a_shipped_skeleton_is_read_once_and_equals_its_file_read_again(tmp_path):
    from gesturecli.ingest.skeleton import shipped_path

    first = load_skeleton()
    assert load_skeleton("default") is first  # the process's one copy
    assert load_skeleton(shipped_path("default")) == first  # a path, read from the file again
    assert load_skeleton("mvn") == load_skeleton(shipped_path("mvn"))  # extends default: the cached base
    p = write(tmp_path, 'extends = "default"\n[sensors]\n"00B421AF" = "torso"\n')
    assert load_skeleton(p).sensors["00B421AF"] == "torso"
    assert "00B421AF" not in load_skeleton().sensors and load_skeleton() == load_skeleton(shipped_path("default"))
    p.write_text('extends = "default"\n[sensors]\n"00B421AF" = "head"\n')  # a user's file is read each time
    assert load_skeleton(p).sensors["00B421AF"] == "head"
