"""A URDF checked before PyBullet sees it (issue 29): robots are files people exchange.

PyBullet's URDF parser trusts its file: a duplicate joint name, two root links, a link with two
parents, a 100,000-character name or a mesh face index of 10^9 crash the process (exit 139,
nothing said), and a mesh that is a FIFO blocks it for ever. :func:`check_urdf` refuses such a
file first, with an :class:`InputError` (exit 3) naming the file and the element:

* the links and joints form one tree: unique link and joint names, every joint's parent and
  child are links, no link has two parents, one root, every link reached from it;
* names are at most :data:`MAX_NAME` characters, at most :data:`MAX_ELEMENTS` links and joints;
* every number gesturecli or PyBullet reads (origins, axes, limits, geometry sizes, masses and
  inertias, mesh scales) is finite and within :data:`MAX_MAGNITUDE`; a movable joint's axis is
  not zero;
* every mesh and texture is a regular file inside the URDF's folder or PyBullet's data package,
  at most :data:`MAX_MESH_BYTES`; an OBJ mesh's face indices name vertices it has
  (:func:`obj_problem`), a binary STL holds the triangles it declares (:func:`stl_problem`);
* a URDF declaring an encoding other than UTF-8 holds only ASCII (PyBullet reads UTF-8 only).
"""

from __future__ import annotations

import math
import os
import re
import stat
import xml.etree.ElementTree as ET
from pathlib import Path

from gesturecli.errors import InputError

#: Longest link, joint or robot name (PyBullet crashes on a 100,000-character one).
MAX_NAME = 256
#: Most links (and most joints) of a URDF: humanoids have about a hundred.
MAX_ELEMENTS = 4096
#: Largest magnitude of any number of the URDF (metres, radians, kilograms, ...).
MAX_MAGNITUDE = 1e6
#: Largest URDF file (the largest of PyBullet's data is 34 KB).
MAX_URDF_BYTES = 64 << 20
#: Largest mesh or texture file.
MAX_MESH_BYTES = 256 << 20
#: Joint types of the URDF specification.
JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar", "spherical")

_MOVABLE = ("revolute", "continuous", "prismatic", "planar")
#: (element path, attribute) of every number checked.
_NUMBERS = (
    (".//origin", "xyz"), (".//origin", "rpy"), ("joint/axis", "xyz"), ("joint/limit", "lower"),
    ("joint/limit", "upper"), ("joint/limit", "effort"), ("joint/limit", "velocity"), (".//box", "size"),
    (".//cylinder", "radius"), (".//cylinder", "length"), (".//sphere", "radius"), (".//mesh", "scale"),
    (".//mass", "value"), *((".//inertia", k) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")),
)
_ENCODING = re.compile(rb"""^<\?xml[^>]*encoding\s*=\s*["']([A-Za-z0-9._-]+)["']""")


def _short(name: str) -> str:
    return repr(name if len(name) <= 40 else name[:40] + "...")


def encoding_problem(head: bytes, data: bytes) -> str | None:
    """Why PyBullet would misread the file's names: a declared encoding other than UTF-8 with
    non-ASCII bytes (``head``: the file's first bytes; ``data``: all of them), or None."""
    m = _ENCODING.match(head.lstrip())
    declared = m.group(1).decode().lower().replace("_", "-") if m else "utf-8"
    if declared in ("utf-8", "utf8", "us-ascii", "ascii") or data.isascii():
        return None
    return (f"it is encoded in {declared}, and PyBullet reads UTF-8 only: convert it "
            f"(iconv -f {declared} -t utf-8) and change its <?xml encoding?>")


def _names_problem(root: ET.Element) -> str | None:
    """Too many links or joints, a name too long, or two of a kind with one name; or None."""
    links = [el.get("name", "") for el in root.findall("link")]
    joints = [el.get("name", "") for el in root.findall("joint")]
    if len(links) > MAX_ELEMENTS or len(joints) > MAX_ELEMENTS:
        return f"{len(links)} links and {len(joints)} joints, more than the {MAX_ELEMENTS} allowed"
    if not links:
        return "no <link>"
    for kind, names in (("link", links), ("joint", joints), ("robot", [root.get("name", "")])):
        seen: set[str] = set()
        for name in names:
            if len(name) > MAX_NAME:
                return f"a {kind} name of {len(name)} characters ({_short(name)}), more than {MAX_NAME}"
            if name in seen:
                return f"two {kind}s are named {_short(name)}"
            seen.add(name)
    return None


def _tree_problem(root: ET.Element) -> str | None:
    """Why the links and joints are not one tree (names already checked), or None."""
    links = [el.get("name", "") for el in root.findall("link")]
    known = set(links)
    parent_of: dict[str, str] = {}
    children: dict[str, list[str]] = {}
    for j in root.findall("joint"):
        name, kind = j.get("name", ""), j.get("type", "")
        if kind not in JOINT_TYPES:
            return f"joint {_short(name)} has type {_short(kind)}, not one of {', '.join(JOINT_TYPES)}"
        ends = [el.get("link") if el is not None else None for el in (j.find("parent"), j.find("child"))]
        for end, role in zip(ends, ("parent", "child")):
            if end not in known:
                return f"joint {_short(name)}: its {role} {_short(str(end))} is not a <link> of the file"
        parent, child = ends
        if child in parent_of:
            return f"link {_short(child)} has two parents ({_short(parent_of[child])} and {_short(parent)})"
        parent_of[child] = parent
        children.setdefault(parent, []).append(child)
    roots = [n for n in links if n not in parent_of]
    if len(roots) != 1:
        return (f"{len(roots)} root links ({', '.join(_short(n) for n in roots[:4])})" if roots
                else "no root link (the joints form a loop)")
    reached, todo = {roots[0]}, [roots[0]]
    while todo:
        for child in children.get(todo.pop(), []):
            if child not in reached:
                reached.add(child)
                todo.append(child)
    if len(reached) != len(links):
        loose = [n for n in links if n not in reached]
        return f"links {', '.join(_short(n) for n in loose[:4])} are not reached from the root (a loop)"
    return None


def _numbers_problem(root: ET.Element) -> str | None:
    """The first number that is not finite or is beyond :data:`MAX_MAGNITUDE`, or a movable joint's
    zero axis; or None. Words that are not numbers are left to PyBullet (some files of its data
    hold ``$(optenv ...)`` or commas), as are extra values."""
    for path, attr in _NUMBERS:
        for el in root.iterfind(path):
            text = el.get(attr)
            if text is None:
                continue
            values = [v for v in map(_number, text.replace(",", " ").split()) if v is not None]
            if not all(math.isfinite(v) and abs(v) <= MAX_MAGNITUDE for v in values):
                return f"<{el.tag} {attr}={_short(text)}> holds a number that is not finite or beyond {MAX_MAGNITUDE:g}"
    for j in root.iterfind("joint"):
        axis = j.find("axis")
        if j.get("type") in _MOVABLE and axis is not None:
            values = [v for v in map(_number, axis.get("xyz", "1 0 0").replace(",", " ").split()) if v is not None]
            if not any(values):
                return f"movable joint {_short(j.get('name', ''))} has the zero vector as its axis"
    return None


def _number(word: str) -> float | None:
    try:
        return float(word)
    except ValueError:
        return None


def obj_problem(data: bytes) -> str | None:
    """Why a Wavefront OBJ mesh would crash its reader: a face index naming no vertex, or None.

    Indices are 1-based, negative ones count back from the last vertex read so far; the texture
    and normal indices of ``f v/vt/vn`` are checked against the ``vt`` and ``vn`` lines too.
    """
    counts = {b"v": 0, b"vt": 0, b"vn": 0}
    kinds = (b"v", b"vt", b"vn")
    for lineno, line in enumerate(data.splitlines(), start=1):
        words = line.split()
        if not words:
            continue
        if words[0] in counts:
            counts[words[0]] += 1
        elif words[0] in (b"f", b"l"):
            for word in words[1:]:
                for kind, part in zip(kinds, word.split(b"/")):
                    if not part:
                        continue
                    try:
                        index = int(part)
                    except ValueError:
                        return f"line {lineno}: face index {part[:20]!r} is not an integer"
                    if index == 0 or abs(index) > counts[kind]:
                        return f"line {lineno}: face index {index} names no {kind.decode()} ({counts[kind]} so far)"
    return None


def stl_problem(data: bytes) -> str | None:
    """Why a binary STL mesh would crash its reader: a triangle count its size does not hold."""
    if data[:5] == b"solid" and b"facet" in data[:4096]:
        return None  # ASCII STL
    if len(data) < 84:
        return f"{len(data)} bytes, shorter than a binary STL header"
    declared = int.from_bytes(data[80:84], "little")
    if 84 + 50 * declared != len(data):
        return f"declares {declared} triangles, but its {len(data)} bytes hold {(len(data) - 84) // 50}"
    return None


def _inside(path: Path, folders: list[Path]) -> bool:
    return any(path == f or f in path.parents for f in folders)


def mesh_path(filename: str, urdf_dir: Path, data_dir: Path | None) -> Path:
    """Where PyBullet looks for a mesh or texture (``package://`` and ``file://`` stripped)."""
    for prefix in ("package://", "file://"):
        if filename.startswith(prefix):
            filename = filename[len(prefix):]
    p = Path(filename)
    if p.is_absolute():
        return p
    if not (urdf_dir / p).exists() and data_dir is not None and (data_dir / p).exists():
        return data_dir / p
    return urdf_dir / p


def _mesh_problem(filename: str, urdf_dir: Path, data_dir: Path | None) -> str | None:
    """Why one mesh or texture file would let PyBullet crash, hang or read outside, or None."""
    real = Path(os.path.realpath(mesh_path(filename, urdf_dir, data_dir)))
    trusted = [Path(os.path.realpath(data_dir))] if data_dir is not None else []
    if not _inside(real, [Path(os.path.realpath(urdf_dir)), *trusted]):
        return f"mesh {_short(filename)} is outside the URDF's folder and PyBullet's data"
    try:
        st = os.stat(real)
    except OSError:
        return None  # PyBullet warns and loads the robot without it
    if not stat.S_ISREG(st.st_mode):
        return f"mesh {_short(filename)} is not a regular file (a FIFO, device or folder)"
    if st.st_size > MAX_MESH_BYTES:
        return f"mesh {_short(filename)} is {st.st_size / 2**20:.0f} MiB, more than {MAX_MESH_BYTES >> 20} MiB"
    if _inside(real, trusted):
        return None  # PyBullet's own data
    check = {".obj": obj_problem, ".stl": stl_problem}.get(real.suffix.lower())
    if check is not None:
        problem = check(real.read_bytes())
        if problem is not None:
            return f"mesh {_short(filename)}: {problem}"
    return None


def check_urdf(root: ET.Element, p: Path, data: bytes, data_dir: Path | None) -> None:
    """Refuse a parsed URDF PyBullet would crash or hang on (see the module's docstring).

    Parameters
    ----------
    root : Element
        The ``<robot>`` element.
    p : Path
        The URDF file (its folder holds the meshes).
    data : bytes
        The file's bytes (for the encoding).
    data_dir : Path or None
        PyBullet's data package, whose meshes are trusted.

    Raises
    ------
    InputError
        ``URDF FILE: what is wrong``.
    """
    problem = (encoding_problem(data[:200], data) or _names_problem(root) or _tree_problem(root)
               or _numbers_problem(root))
    if problem is None:
        for el in (*root.iter("mesh"), *root.iter("texture")):
            if el.get("filename"):
                problem = _mesh_problem(el.get("filename", ""), p.parent, data_dir)
                if problem is not None:
                    break
    if problem is not None:
        raise InputError(f"URDF {p}: {problem}; refused before PyBullet reads it")
