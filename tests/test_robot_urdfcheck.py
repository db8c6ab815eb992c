"""The URDF checks that run before PyBullet reads a robot (issue 29.2), and PyBullet's captured output.

The campaign (tests/campaign.py, ``robot ...`` cases) runs the refusals through the real CLI;
here the pieces are checked against hand-made inputs, and every robot of PyBullet's own data
package that parses is checked to be accepted (no false refusal).
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET

import pytest

from gesturecli.errors import InputError
from gesturecli.robot import urdf as ru
from gesturecli.robot.simulation import captured_c_output, pybullet_messages
from gesturecli.robot.urdfcheck import check_urdf, encoding_problem, obj_problem, stl_problem


def test_obj_face_indices_are_checked_against_the_vertices_read_so_far():
    good = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1 3/1\nf -1 -2 -3\n"
    assert obj_problem(good) is None
    assert "1000000000" in obj_problem(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 1000000000\n")
    assert "face index 0" in obj_problem(b"v 0 0 0\nf 0 1 1\n")
    assert "face index -2" in obj_problem(b"v 0 0 0\nf 1 1 -2\nv 1 0 0\n")  # only one vertex read so far
    assert "names no vt" in obj_problem(b"v 0 0 0\nf 1/2 1/2 1/2\n")
    assert "not an integer" in obj_problem(b"v 0 0 0\nf 1 x 1\n")


def test_binary_stl_must_hold_the_triangles_it_declares():
    header = b"\0" * 80
    assert stl_problem(header + (2).to_bytes(4, "little") + b"\0" * 100) is None  # 84 + 2 x 50 bytes
    assert "declares 1000000000 triangles" in stl_problem(header + (10**9).to_bytes(4, "little") + b"\0" * 50)
    assert "shorter" in stl_problem(b"\0" * 20)
    assert stl_problem(b"solid x\n facet normal 0 0 1\n") is None  # ASCII


def test_encoding_declared_other_than_utf8_with_non_ascii_bytes_is_refused():
    latin = '<?xml version="1.0" encoding="ISO-8859-1"?><robot name="coud\u00e9"/>'.encode("latin-1")
    assert "iso-8859-1" in encoding_problem(latin[:200], latin)
    ascii_only = b'<?xml version="1.0" encoding="ISO-8859-1"?><robot name="a"/>'
    assert encoding_problem(ascii_only, ascii_only) is None
    utf8 = '<?xml version="1.0" encoding="UTF-8"?><robot name="coud\u00e9"/>'.encode()
    assert encoding_problem(utf8, utf8) is None


@pytest.mark.parametrize("body, words", [
    ('<link name="a"/><link name="a"/>', "two links are named 'a'"),
    ('<link name="a"/><link name="b"/>', "2 root links"),
    ('<link name="a"/><link name="b"/><joint name="j" type="revolute"><parent link="a"/><child link="b"/>'
     '<axis xyz="0 0 0"/></joint>', "zero vector"),
    ('<link name="a"/><link name="b"/><joint name="j" type="fixed"><parent link="a"/><child link="c"/></joint>',
     "its child 'c' is not a <link>"),
    ('<link name="a"/><link name="b"/><joint name="j" type="fixed"><parent link="a"/><child link="b"/></joint>'
     '<joint name="k" type="fixed"><parent link="b"/><child link="a"/></joint>', "no root link"),
    ('<link name="a"><inertial><mass value="1e300"/></inertial></link>', "beyond 1e+06"),
])
def test_structure_and_numbers(tmp_path, body, words):
    with pytest.raises(InputError, match="refused before PyBullet") as err:
        check_urdf(ET.fromstring(f'<robot name="r">{body}</robot>'), tmp_path / "r.urdf", b"", None)
    assert words in str(err.value)


def test_mesh_outside_the_folder_or_special_is_refused_data_package_trusted(tmp_path):
    (tmp_path / "sub").mkdir()
    os.mkfifo(tmp_path / "sub" / "m.obj")
    (tmp_path / "secret.obj").write_text("v 0 0 0\n")

    def check(filename):
        root = ET.fromstring(f'<robot name="r"><link name="a"><visual><geometry><mesh filename="{filename}"/>'
                             '</geometry></visual></link></robot>')
        check_urdf(root, tmp_path / "sub" / "r.urdf", b"", None)

    with pytest.raises(InputError, match="not a regular file"):
        check("m.obj")
    with pytest.raises(InputError, match="outside the URDF's folder"):
        check("../secret.obj")
    with pytest.raises(InputError, match="outside the URDF's folder"):
        check(str(tmp_path / "secret.obj"))
    check("missing.obj")  # PyBullet warns and loads the robot without it


def test_every_parsable_robot_of_pybullet_data_is_accepted():
    data = ru.pybullet_data_path()
    if data is None:
        pytest.skip("pybullet_data is not installed")
    checked = 0
    for name in ru.pybullet_data_robots():
        p = data / name
        try:
            root = ET.fromstring(p.read_bytes())
        except ET.ParseError:
            continue  # refused as invalid XML before this check
        if root.tag != "robot" or root.find("link") is None:
            continue
        check_urdf(root, p, p.read_bytes(), data)
        checked += 1
    assert checked > 1000


def test_pybullet_messages_joined_deduplicated_harmless_dropped():
    text = ("b3Warning[a.cpp,126]:\nNo inertial data for link, using mass=1b3Warning[a.cpp,127]:\nbase\n"
            "b3Error[x.cpp,121]:\nbad joint\nb3Error[x.cpp,122]:\nj1\n"
            "b3Error[x.cpp,121]:\nbad joint\nb3Error[x.cpp,122]:\nj1\n"
            "b3Warning[y.cpp,9]:\nURDF file with multiple roots")
    assert pybullet_messages(text) == ["error: bad joint: j1", "warning: URDF file with multiple roots"]


def test_c_output_is_captured_and_the_descriptor_restored(tmp_path):
    out = tmp_path / "out"
    fd = os.open(out, os.O_WRONLY | os.O_CREAT)
    saved = os.dup(1)
    os.dup2(fd, 1)
    try:
        with captured_c_output() as captured:
            os.write(1, b"b3Warning[x.cpp,1]:\nfrom C\n")
        os.write(1, b"after\n")
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(fd)
    assert captured.text == "b3Warning[x.cpp,1]:\nfrom C\n"
    assert out.read_text() == "after\n"
