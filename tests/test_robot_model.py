"""The shipped robot model, URDF parsing, joint maps and clamping (no PyBullet needed)."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from gesturecli.errors import DataError, InputError
from gesturecli.joints import ROBOT_JOINTS
from gesturecli.robot import hoap3_model as hm
from gesturecli.robot.simulation import clamp_to_limits
from gesturecli.robot.urdf import JointMap, JointMapping, map_angles, read_joint_map, read_urdf, urdf_file


@pytest.fixture(scope="module")
def shipped():
    with urdf_file() as path:
        yield path, read_urdf(path), ET.parse(path).getroot()


def test_shipped_urdf_is_what_the_generator_writes(shipped):
    path, _, _ = shipped
    assert path.read_text(encoding="utf-8") == hm.build_urdf(), \
        "rerun python -m gesturecli.robot.hoap3_model after editing the model"


def test_sixteen_movable_joints_named_as_the_robot_joints(shipped):
    _, desc, _ = shipped
    # chained in the order of the XYZ Cardan angles (e.g. abduction before flexion), not listed
    assert sorted(desc.joint_names) == sorted(ROBOT_JOINTS) and len(desc.joint_names) == 16
    assert all(j.kind == "revolute" for j in desc.joints)


def test_limits_parsed_from_the_urdf_match_the_cited_ranges(shipped):
    _, desc, _ = shipped
    limits = desc.limits()
    for name in ROBOT_JOINTS:
        kind = name[2:] if name[:2] in ("l_", "r_") else name
        lo, hi, _ = hm.LIMITS_DEG[kind]
        # the URDF stores 6 significant digits: 1e-5 rad is far below any joint's resolution
        assert limits[name][0] == pytest.approx(math.radians(lo), abs=1e-5), name
        assert limits[name][1] == pytest.approx(math.radians(hi), abs=1e-5), name
    # the mirrored sides get the same ranges (signs are mirrored through the axes instead)
    for joint in ROBOT_JOINTS:
        if joint.startswith("l_"):
            assert limits[joint] == limits["r_" + joint[2:]]


def test_every_link_has_an_inertial_and_only_primitive_shapes(shipped):
    _, _, root = shipped
    links = root.findall("link")
    assert len(links) >= 25
    total = 0.0
    for link in links:
        inertial = link.find("inertial")
        assert inertial is not None, link.get("name")
        mass = float(inertial.find("mass").get("value"))
        inertia = inertial.find("inertia")
        assert mass > 0 and all(float(inertia.get(k)) > 0 for k in ("ixx", "iyy", "izz")), link.get("name")
        total += mass
    assert root.find(".//mesh") is None
    # HOAP-3: 8.8 kg (public spec); the model adds estimated wrist and hand masses
    assert 8.5 < total < 9.5


def test_dimensions_are_hoap3_sized():
    assert hm.ROBOT_HEIGHT == pytest.approx(0.60, abs=0.01)
    assert hm.SHOULDER_HEIGHT == pytest.approx(0.430, abs=1e-9)
    assert hm.ARM_LENGTH == pytest.approx(0.282, abs=1e-9)


def test_generator_check_mode(tmp_path, monkeypatch, capsys):
    target = tmp_path / "robot.urdf"
    monkeypatch.setattr(hm, "shipped_path", lambda: target)
    assert hm.main(["--check"]) == 1
    assert hm.main([]) == 0
    assert hm.main(["--check"]) == 0
    assert "up to date" in capsys.readouterr().out


def test_read_urdf_errors(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        read_urdf(tmp_path / "none.urdf")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot><joint", encoding="utf-8")
    with pytest.raises(InputError, match="not valid XML"):
        read_urdf(bad)
    other = tmp_path / "other.urdf"
    other.write_text("<sdf/>", encoding="utf-8")
    with pytest.raises(InputError, match="not a URDF"):
        read_urdf(other)
    inverted = tmp_path / "inverted.urdf"
    inverted.write_text(
        '<robot name="r"><link name="a"/><link name="b"/><joint name="j" type="revolute">'
        '<parent link="a"/><child link="b"/><limit lower="1" upper="-1"/></joint></robot>',
        encoding="utf-8")
    with pytest.raises(InputError, match="lower limit"):
        read_urdf(inverted)


def test_continuous_joint_has_no_limits(tmp_path):
    path = tmp_path / "c.urdf"
    path.write_text(
        '<robot name="r"><link name="a"/><link name="b"/><joint name="spin" type="continuous">'
        '<parent link="a"/><child link="b"/><axis xyz="0 0 1"/></joint></robot>', encoding="utf-8")
    (joint,) = read_urdf(path).joints
    assert joint.lower == -math.inf and joint.upper == math.inf and joint.axis == (0.0, 0.0, 1.0)


# ----------------------------------------------------------------------------- clamping


def test_clamp_reports_the_joints_it_clamped_and_their_share():
    names = ("a", "b", "c")
    limits = {"a": (-1.0, 1.0), "b": (0.0, 2.0)}  # c has no limits
    angles = np.array([[0.5, -0.5, 10.0],
                       [1.5, 1.0, -10.0],
                       [2.0, 1.0, 0.0],
                       [0.0, 1.0, 0.0]])
    clamped, report = clamp_to_limits(angles, names, limits)
    np.testing.assert_array_equal(clamped[:, 0], [0.5, 1.0, 1.0, 0.0])
    np.testing.assert_array_equal(clamped[:, 1], [0.0, 1.0, 1.0, 1.0])
    np.testing.assert_array_equal(clamped[:, 2], angles[:, 2])
    assert [c.name for c in report] == ["a", "b"]  # most often clamped first
    a, b = report
    assert a.share == pytest.approx(0.5) and a.max_excess == pytest.approx(1.0)
    assert b.share == pytest.approx(0.25) and b.max_excess == pytest.approx(0.5)
    assert (a.lower, a.upper) == (-1.0, 1.0)


def test_clamp_tolerance_hides_noise_but_still_clamps():
    angles = np.array([[-0.001], [-0.5], [0.2]])
    clamped, report = clamp_to_limits(angles, ("x",), {"x": (0.0, 1.0)}, tolerance=0.01)
    np.testing.assert_array_equal(clamped[:, 0], [0.0, 0.0, 0.2])
    assert report[0].share == pytest.approx(1 / 3)


def test_clamp_nothing_to_report():
    clamped, report = clamp_to_limits(np.zeros((5, 2)), ("a", "b"), {"a": (-1, 1), "b": (-1, 1)})
    assert report == () and np.all(clamped == 0)


def test_clamp_shape_mismatch():
    with pytest.raises(DataError):
        clamp_to_limits(np.zeros((3, 2)), ("a",), {})


# ----------------------------------------------------------------------------- joint maps


def test_map_angles_identity_fills_and_ignores():
    angles = np.array([[0.1, 0.2, np.nan], [0.3, 0.4, np.nan]])
    out = map_angles(("l_elbow_flexion", "alien", "head_pan"), angles, ROBOT_JOINTS)
    assert out.angles.shape == (2, 16)
    np.testing.assert_allclose(out.angles[:, ROBOT_JOINTS.index("l_elbow_flexion")], [0.1, 0.3])
    assert out.ignored == ("alien",)
    assert out.filled == ("head_pan",)
    assert np.all(out.angles[:, ROBOT_JOINTS.index("head_pan")] == 0)
    assert out.driven == ("head_pan", "l_elbow_flexion")  # robot order


def test_map_angles_sign_offset_and_drop():
    jmap = JointMap(mappings={"a": JointMapping("J1", sign=-1.0, offset=0.5)}, dropped=frozenset({"b"}))
    out = map_angles(("a", "b"), np.array([[0.2, 1.0]]), ("J1", "b"), jmap)
    np.testing.assert_allclose(out.angles, [[0.3, 0.0]])
    assert out.ignored == ("b",)


def test_map_angles_errors():
    with pytest.raises(DataError, match="none of the input's joints"):
        map_angles(("x", "y"), np.zeros((2, 2)), ROBOT_JOINTS)
    jmap = JointMap(mappings={"a": JointMapping("J"), "b": JointMapping("J")}, source="m.toml")
    with pytest.raises(DataError, match="both 'a' and 'b'"):
        map_angles(("a", "b"), np.zeros((1, 2)), ("J",), jmap)
    typo = JointMap(mappings={"a": JointMapping("Jx")}, source="m.toml")
    with pytest.raises(DataError, match="no joint 'Jx'"):
        map_angles(("a",), np.zeros((1, 1)), ("J",), typo)


def test_read_joint_map(tmp_path):
    path = tmp_path / "map.toml"
    path.write_text(
        '[joints]\n'
        'l_shoulder_flexion = "LShoulderPitch"\n'
        'l_shoulder_abduction = { joint = "LShoulderRoll", sign = -1, offset = 0.1 }\n'
        'head_roll = false\n'
        '[hands]\nleft = "l_gripper"\n', encoding="utf-8")
    jmap = read_joint_map(path)
    assert jmap.target("l_shoulder_flexion") == JointMapping("LShoulderPitch")
    assert jmap.target("l_shoulder_abduction") == JointMapping("LShoulderRoll", -1.0, 0.1)
    assert jmap.target("head_roll") is None
    assert jmap.target("waist_yaw") == JointMapping("waist_yaw")
    assert (jmap.left_hand, jmap.right_hand) == ("l_gripper", "r_hand_point")


@pytest.mark.parametrize("text, message", [
    ("[joints\n", "not valid TOML"),
    ("[arms]\n", "unknown section"),
    ('[joints]\na = 3\n', "expected a joint name"),
    ('[joints]\na = { joint = "b", scale = 2 }\n', "unknown key"),
    ('[joints]\na = { joint = "b", sign = "minus" }\n', "'sign' must be a finite number"),
    ('[hands]\nleft = 1\n', "expected a link name"),
    ('[hands]\nmiddle = "x"\n', "unknown key"),
])
def test_read_joint_map_errors(tmp_path, text, message):
    path = tmp_path / "map.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(InputError, match=message) as err:
        read_joint_map(path)
    assert str(path) in str(err.value)


def test_read_joint_map_missing(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        read_joint_map(tmp_path / "none.toml")
