"""BVH motion capture: hierarchy, channels, and each joint's orientation as a stream.

A BVH file has a ``HIERARCHY`` (``ROOT``/``JOINT`` blocks with an ``OFFSET``
from the parent and ``CHANNELS`` in any order: position channels, usually on
the root only, and rotation channels in degrees) and a ``MOTION`` block
(``Frames:``, ``Frame Time:`` in seconds, then one line of channel values
per frame). A joint's rotation in its parent's frame is the product of its
rotation channels in the order written, each about the joint's own rotated
axes: channels ``Zrotation Xrotation Yrotation`` give
``R = Rz(z) Rx(x) Ry(y)`` (scipy ``Rotation.from_euler("ZXY", [z, x, y])``).
A joint's orientation in the world is the product down the hierarchy.

The streams are these world orientations, one per joint with rotation
channels, named by the joint. They are expressed in gesturecli's frame
(x forward, y left, z up) by a fixed change of axes found from the
hierarchy (:func:`body_axes`: up along the spine, left toward the ``Left*``
joints; usually BVH's y up, x left, z forward), so that for a joint whose
parent is the skeleton's proximal segment ``R12 = R01^T R02`` is exactly the
BVH's local rotation, in gesturecli's axes.

Which joint is which body part comes from the hierarchy and the bone lengths
(:func:`body_parts`), not from the names, so any exporter's naming works (MVN's
``RightShoulder`` is the upper arm, CMU's the clavicle); each stream carries its
part as the alias ``bvh:<part>``. Calibration needs no still frames: the neutral
pose (:func:`neutral_pose`) is the rest pose (all channels zero: a T-pose, an
A-pose, bones along a local axis) with the arms and legs turned to hang, given to
the pipeline in ``info["neutral"]``. Positions are used by the retargeting check
only (:meth:`BvhMotion.world_positions`).
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from gesturecli.errors import InputError
from gesturecli.ingest.skeleton import tokens
from gesturecli.ingest.streams import GrowingArray, OrientationStream
from gesturecli.ingest.textio import RowBlocks

_ROTATIONS = {"xrotation": "X", "yrotation": "Y", "zrotation": "Z"}
_POSITIONS = ("xposition", "yposition", "zposition")


@dataclass(frozen=True)
class BvhJoint:
    """One joint of the hierarchy.

    Attributes
    ----------
    name : str
    parent : int
        Index of the parent joint, -1 for the root.
    offset : ndarray, shape (3,)
        From the parent, in the file's units and axes.
    channels : tuple of str
        Channel names in file order (``Xposition``, ``Zrotation``, ...).
    first : int
        Column of the first channel in a motion line.
    end : ndarray, shape (3,) or None
        Offset of an ``End Site`` child.
    """

    name: str
    parent: int
    offset: np.ndarray
    channels: tuple[str, ...]
    first: int
    end: np.ndarray | None = None

    @property
    def rotation_order(self) -> str:
        """The rotation channels' axes in file order, upper case (intrinsic), e.g. ``"ZXY"``."""
        return "".join(_ROTATIONS[c.lower()] for c in self.channels if c.lower() in _ROTATIONS)

    @property
    def rotation_columns(self) -> list[int]:
        """Motion columns of the rotation channels, in file order."""
        return [self.first + k for k, c in enumerate(self.channels) if c.lower() in _ROTATIONS]


@dataclass(frozen=True)
class BvhMotion:
    """A parsed BVH file: joints, frame time and channel values (frames, channels)."""

    joints: tuple[BvhJoint, ...]
    frame_time: float
    values: np.ndarray
    source: str = ""

    def local_rotations(self, index: int):
        """Rotation of joint ``index`` in its parent's frame per frame (scipy Rotation, file axes)."""
        from scipy.spatial.transform import Rotation

        joint = self.joints[index]
        order = joint.rotation_order
        if not order:
            return Rotation.identity(self.values.shape[0])
        return Rotation.from_euler(order, self.values[:, joint.rotation_columns], degrees=True)

    def world_rotations(self) -> list:
        """Each joint's orientation in the world per frame (file axes), products down the hierarchy."""
        out: list = []
        for k, joint in enumerate(self.joints):
            local = self.local_rotations(k)
            out.append(local if joint.parent < 0 else out[joint.parent] * local)
        return out

    def world_positions(self, rotations: list | None = None) -> np.ndarray:
        """Each joint's position per frame by forward kinematics (file units and axes).

        ``p_j = p_parent + R_parent offset_j``; the root adds its position channels.

        Parameters
        ----------
        rotations : list of Rotation, optional
            :meth:`world_rotations`, when already computed.

        Returns
        -------
        ndarray, shape (frames, n_joints, 3)
        """
        world = self.world_rotations() if rotations is None else rotations
        out = np.zeros((self.values.shape[0], len(self.joints), 3))
        for k, joint in enumerate(self.joints):
            if joint.parent < 0:
                out[:, k] = joint.offset
                for axis, name in enumerate(_POSITIONS):
                    cols = [joint.first + c for c, ch in enumerate(joint.channels) if ch.lower() == name]
                    if cols:
                        out[:, k, axis] += self.values[:, cols[0]]
            else:
                out[:, k] = out[:, joint.parent] + world[joint.parent].apply(joint.offset)
        return out


# ----------------------------------------------------------------------------- parsing


def parse_bvh(path: str | Path) -> BvhMotion:
    """Read a BVH file.

    Returns
    -------
    BvhMotion

    Raises
    ------
    InputError
        Missing file, syntax error in the hierarchy (naming the line), no
        ``MOTION`` block, a motion line with the wrong number of values other
        than a cut-off last line (which is dropped with a warning), or no frame.
    """
    path = Path(path)
    blocks: list = []

    def start(joints, _frame_time, declared):
        blocks.append(GrowingArray(sum(len(j.channels) for j in joints), capacity=max(declared, 16)))
        return lambda values, _lines: blocks[0].extend(values)

    joints, frame_time, _, _ = _read_motion(path, start)
    values = blocks[0].array()
    return BvhMotion(joints=tuple(joints), frame_time=frame_time, values=values, source=str(path))


def _lines(path: Path) -> Iterator[str]:
    """The lines of a text file as ``str.splitlines`` gives them, read one at a time."""
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            for line in fh:
                yield from line.splitlines()
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc.strerror or exc}") from exc


def _header_lines(lines: Iterator[str]) -> list[str]:
    """The lines up to the ``Frames:`` and ``Frame Time:`` lines after ``MOTION`` (all lines without them)."""
    head: list[str] = []
    motion, keys = False, set()
    for line in lines:
        head.append(line)
        text = line.strip().lower()
        if text == "motion" or text.partition(":")[0].strip() == "motion":
            motion = True
        elif motion and text.partition(":")[0].strip() in ("frames", "frame time"):
            keys.add(text.partition(":")[0].strip())
            if len(keys) == 2:
                break
    return head


def _read_motion(path: Path, start) -> tuple[list[BvhJoint], float, int, int]:
    """Parse a BVH file, its frames a block at a time.

    ``start(joints, frame_time, declared)`` is called once the header is read
    and returns ``consume(values (k, channels), line indices (k,))``, given the frames.
    Returns the joints, the frame time, the declared and the read number of frames.
    """
    lines = _lines(path)
    head = _header_lines(lines)
    joints, lineno = _parse_hierarchy(path, head)
    n_channels = sum(len(j.channels) for j in joints)
    declared, frame_time, lineno = _motion_header(path, head, lineno)
    # a frame line holds at least two bytes a channel: what the file can hold bounds what is reserved
    consume = start(joints, frame_time, min(declared, path.stat().st_size // (2 * max(n_channels, 1)) + 1))
    rows = RowBlocks(n_channels, lambda values, at: consume(_finite_frames(path, values, at), at))
    last, last_count = None, 0
    for k, line in enumerate(itertools.chain(head[lineno:], lines), start=lineno):
        cells = line.split()
        if not cells:
            continue
        if last is not None:
            raise InputError(f"{path}, line {last + 1}: {last_count} values, expected {n_channels} "
                             "(one per channel)")
        if len(cells) != n_channels:
            last, last_count = k, len(cells)
            continue
        try:
            rows.append([float(c) for c in cells], k)
        except ValueError:
            raise InputError(f"{path}, line {k + 1}: a value is not a number") from None
    rows.finish()
    if last is not None:
        warnings.warn(f"{path}, line {last + 1}: incomplete last frame dropped ({last_count} of "
                      f"{n_channels} values; truncated file?)", stacklevel=3)
    if len(rows) == 0:
        raise InputError(f"{path}: no motion frame")
    if len(rows) != declared:
        warnings.warn(f"{path}: header declares {declared} frames, {len(rows)} read", stacklevel=3)
    return joints, frame_time, declared, len(rows)


def _parse_hierarchy(path: Path, lines: list[str]) -> tuple[list[BvhJoint], int]:
    """Joints in file order and the index of the line after the hierarchy."""
    joints: list[dict] = []
    stack: list[int] = []       # open blocks: joint index, or -2 for an End Site
    pending: dict | None = None  # a ROOT/JOINT/End Site waiting for its '{'
    column = 0
    k = _hierarchy_start(path, lines)
    while k < len(lines):
        words = lines[k].split()
        where = f"{path}, line {k + 1}"
        k += 1
        if not words:
            continue
        key = words[0].upper()
        if key in ("ROOT", "JOINT"):
            if (key == "ROOT") != (not stack) or len(words) < 2:
                raise InputError(f"{where}: unexpected {words[0]}")
            pending = {"name": " ".join(words[1:]), "parent": stack[-1] if stack else -1,
                       "offset": None, "channels": (), "first": column, "end": None}
        elif key == "END":
            if not stack or stack[-1] < 0:
                raise InputError(f"{where}: End Site outside a joint")
            pending = {"end_of": stack[-1]}
        elif key == "{":
            if pending is None:
                raise InputError(f"{where}: '{{' without a joint")
            if "end_of" in pending:
                stack.append(-2 - pending["end_of"])
            else:
                joints.append(pending)
                stack.append(len(joints) - 1)
            pending = None
        elif key == "}":
            if not stack:
                raise InputError(f"{where}: unbalanced '}}'")
            stack.pop()
            if not stack:
                return [_joint(path, j) for j in joints], k
        elif key == "OFFSET":
            _set_offset(joints, stack, words, where)
        elif key == "CHANNELS":
            column = _set_channels(joints, stack, words, where, column)
        elif key == "MOTION":
            break
        else:
            raise InputError(f"{where}: unexpected {words[0]!r} in the hierarchy")
    raise InputError(f"{path}: the hierarchy is not closed (truncated file?)")


def _hierarchy_start(path: Path, lines: list[str]) -> int:
    """Index of the line after ``HIERARCHY`` (blank lines before it skipped)."""
    k = 0
    while k < len(lines) and not lines[k].strip():
        k += 1
    if k == len(lines) or lines[k].strip().upper() != "HIERARCHY":
        raise InputError(f"{path}: not a BVH file (no HIERARCHY line)")
    return k + 1


def _set_offset(joints: list[dict], stack: list[int], words: list[str], where: str) -> None:
    """An ``OFFSET x y z`` line: the open joint's offset, or its End Site's."""
    if not stack or len(words) != 4:
        raise InputError(f"{where}: OFFSET needs 3 numbers inside a joint")
    offset = np.array([_number(w, where) for w in words[1:]])
    if stack[-1] < -1:
        joints[-2 - stack[-1]]["end"] = offset
    else:
        joints[stack[-1]]["offset"] = offset


def _set_channels(joints: list[dict], stack: list[int], words: list[str], where: str, column: int) -> int:
    """A ``CHANNELS n ...`` line: the open joint's channels from ``column``; returns the next column."""
    if not stack or stack[-1] < 0 or len(words) < 2:
        raise InputError(f"{where}: CHANNELS outside a joint")
    n = int(_number(words[1], where))
    names = tuple(words[2:])
    if len(names) != n or not all(c.lower() in _ROTATIONS or c.lower() in _POSITIONS for c in names):
        raise InputError(f"{where}: CHANNELS {n} must be followed by {n} of Xposition, Yposition, "
                         "Zposition, Xrotation, Yrotation, Zrotation")
    order = [c.lower() for c in names if c.lower() in _ROTATIONS]
    if len(set(order)) != len(order):
        raise InputError(f"{where}: a rotation channel is repeated")
    joint = joints[stack[-1]]
    joint["channels"], joint["first"] = names, column
    return column + n


def _joint(path: Path, raw: dict) -> BvhJoint:
    if raw["offset"] is None:
        raise InputError(f"{path}: joint {raw['name']} has no OFFSET")
    return BvhJoint(name=raw["name"], parent=raw["parent"], offset=raw["offset"],
                    channels=raw["channels"], first=raw["first"], end=raw["end"])


def _number(word: str, where: str) -> float:
    try:
        value = float(word)
    except ValueError:
        raise InputError(f"{where}: {word[:40]!r} is not a number") from None
    if not math.isfinite(value):
        raise InputError(f"{where}: {word!r} is not a finite number")
    return value


def _finite_frames(path: Path, values: np.ndarray, lines: np.ndarray) -> np.ndarray:
    """A block of frames, refused at its first NaN or infinite channel value (with the line)."""
    bad = ~np.isfinite(values).all(axis=1)
    if bad.any():
        raise InputError(f"{path}, line {int(lines[np.argmax(bad)]) + 1}: a channel value is NaN or infinite")
    return values


#: Frame times a BVH may declare, seconds: 1 MHz to one frame a day (``--rate`` and ``--max-gap``'s bounds).
FRAME_TIME_RANGE = (1e-6, 86400.0)


def _motion_header(path: Path, lines: list[str], k: int) -> tuple[int, float, int]:
    """(declared frames, frame time s, index of the first motion line)."""
    found: dict[str, float] = {}
    where: dict[str, str] = {}
    while k < len(lines) and len(found) < 3:
        text = lines[k].strip()
        k += 1
        if not text:
            continue
        key, _, value = text.partition(":")
        key = key.strip().lower()
        if key == "motion" or text.upper() == "MOTION":
            found["motion"] = 1.0
        elif key in ("frames", "frame time"):
            found[key] = _number(value.strip(), f"{path}, line {k}")
            where[key] = f"{path}, line {k}"
        else:
            break
    if "frames" not in found or "frame time" not in found:
        raise InputError(f"{path}: no MOTION block with 'Frames:' and 'Frame Time:' lines")
    frames, frame_time = found["frames"], found["frame time"]
    if frames < 0 or frames != int(frames) or frames > 2**53:
        raise InputError(f"{where['frames']}: Frames: {frames:g} is not a count of frames")
    if not FRAME_TIME_RANGE[0] <= frame_time <= FRAME_TIME_RANGE[1]:
        raise InputError(f"{where['frame time']}: Frame Time: {frame_time:g} s is outside "
                         f"{FRAME_TIME_RANGE[0]:g} .. {FRAME_TIME_RANGE[1]:g} s (1 MHz to one frame a day)")
    return int(frames), float(frame_time), k


# ----------------------------------------------------------------------------- axes and neutral pose


#: A BVH stream's alias naming the body part its joint is (``bvh:left_upper_arm``), for the
#: skeleton's ``[sensors]`` table.
PART_PREFIX = "bvh:"
#: Body parts found in a BVH hierarchy (:func:`body_parts`), each side's with its prefix.
SIDE_PARTS = ("clavicle", "upper_arm", "forearm", "hand", "thigh", "shank", "foot")
#: Parts whose bone hangs down at the neutral pose (the rest is turned so: :func:`neutral_pose`).
HANGING_PARTS = ("upper_arm", "forearm", "hand", "thigh", "shank")


def _children(motion: BvhMotion) -> list[list[int]]:
    kids: list[list[int]] = [[] for _ in motion.joints]
    for k, j in enumerate(motion.joints):
        if j.parent >= 0:
            kids[j.parent].append(k)
    return kids


def _reach(motion: BvhMotion, kids: list[list[int]]) -> np.ndarray:
    """Each joint's longest path of bone lengths down to a tip (End Sites included)."""
    reach = np.zeros(len(motion.joints))
    for k in range(len(motion.joints) - 1, -1, -1):  # children come after their parent
        end = float(np.linalg.norm(motion.joints[k].end)) if motion.joints[k].end is not None else 0.0
        below = [float(np.linalg.norm(motion.joints[c].offset)) + reach[c] for c in kids[k]]
        reach[k] = max([end, *below])
    return reach


def _chain(motion: BvhMotion, kids, reach, start: int) -> list[int]:
    """From ``start`` down, always to the child with the longest reach (not the fingers)."""
    chain = [start]
    while kids[chain[-1]]:
        chain.append(max(kids[chain[-1]], key=lambda c: np.linalg.norm(motion.joints[c].offset) + reach[c]))
    return chain


def _limb(motion: BvhMotion, chain: list[int], names: tuple[str, str, str, str]) -> dict[str, int]:
    """A limb's parts: the two consecutive longest bones, the joint before them and the one after."""
    bone = [float(np.linalg.norm(motion.joints[chain[i + 1]].offset)) if i + 1 < len(chain) else
            (float(np.linalg.norm(motion.joints[c].end)) if motion.joints[c].end is not None else 0.0)
            for i, c in enumerate(chain)]
    if len(chain) < 2:
        return {}
    i = max(range(len(chain) - 1), key=lambda k: bone[k] + bone[k + 1])
    parts = {names[1]: chain[i], names[2]: chain[i + 1]}
    if i > 0 and names[0]:
        parts[names[0]] = chain[i - 1]
    if i + 2 < len(chain):
        parts[names[3]] = chain[i + 2]
    return parts


def body_parts(motion: BvhMotion) -> dict[str, int]:
    """Which joint is the chest, neck, head, and each side's clavicle, upper arm, forearm, hand,
    thigh, shank and foot, from the hierarchy and the bone lengths (not the names).

    The chest is the first joint up the spine (the root's child with the most joints below it)
    with three or more children: of these the one reaching least is the neck and head, the others the
    arms; the root's other children are the legs. Along a limb (from joint to the child reaching
    farthest, past the fingers) the two consecutive longest bones are the upper arm and forearm
    (thigh and shank), the joint before them the clavicle, the joint after them the hand (foot).
    Left and right: :func:`body_axes`. A joint's part names the segment its bone is (its rotation
    turns it): the ``upper_arm`` joint sits at the shoulder.

    Returns
    -------
    dict of str to int
        Part (``chest``, ``neck``, ``head``, ``left_upper_arm``, ...) -> joint index; parts the
        hierarchy does not have are missing.
    """
    parts, limbs = body_parts_raw(motion)
    left = _axes_of(motion, (parts, limbs))[0][1]
    rest = rest_positions(motion)
    for _kind, limb in limbs:
        if limb:  # the side of the limb's middle joint (the elbow, the knee)
            middle = limb.get("forearm", limb.get("shank"))
            side = "left" if float((rest[middle] - rest[0]) @ left) > 0 else "right"
            parts.update({f"{side}_{name}": k for name, k in limb.items()})
    return parts


def body_axes(motion: BvhMotion, parts: dict | None = None, limbs: list | None = None) -> np.ndarray:
    """The change of axes from the file's to gesturecli's (x forward, y left, z up).

    Up is the signed file axis closest to the rest pose's spine (the root to the chest of
    :func:`body_parts`); forward the signed axis, square to up, closest to the feet's bones (the
    foot to its tip), else to the head's tip; left is up x forward. A hierarchy without feet or
    head says left by its ``Left*``/``Right*`` joint names; with none of these, x.

    Returns
    -------
    ndarray, shape (3, 3)
        ``C`` with ``v_gesturecli = C @ v_file`` (a rotation).
    """
    return _axes_of(motion, body_parts_raw(motion) if parts is None or limbs is None else (parts, limbs))[0]


def body_parts_raw(motion: BvhMotion) -> tuple[dict, list]:
    """:func:`body_parts` before the sides are told: the spine's parts and the unsided limbs."""
    kids = _children(motion)
    reach = _reach(motion, kids)
    if not motion.joints or not kids[0]:
        return {}, []
    size = np.ones(len(motion.joints), dtype=int)  # joints in each subtree
    for k in range(len(motion.joints) - 1, 0, -1):
        size[motion.joints[k].parent] += size[k]
    spine = max(kids[0], key=lambda c: size[c])  # the head and both arms hang on it
    chest = spine
    while len(kids[chest]) == 1:
        chest = kids[chest][0]
    parts, arms = {}, []
    if len(kids[chest]) >= 3:
        branches = sorted(kids[chest], key=lambda c: np.linalg.norm(motion.joints[c].offset) + reach[c])
        head = _chain(motion, kids, reach, branches[0])
        parts = {"chest": chest, "neck": head[0], "head": head[-1]}
        arms = branches[-2:]
    legs = sorted([c for c in kids[0] if c != spine], key=lambda c: -reach[c])[:2]
    limbs = [("arm", _limb(motion, _chain(motion, kids, reach, a), ("clavicle", "upper_arm", "forearm", "hand")))
             for a in arms]
    limbs += [("leg", _limb(motion, _chain(motion, kids, reach, g), ("", "thigh", "shank", "foot"))) for g in legs]
    return parts, limbs


def _axes_of(motion: BvhMotion, found: tuple[dict, list]) -> tuple[np.ndarray, bool]:
    """:func:`body_axes`, and whether left came from the names (no forward in the geometry)."""
    parts, limbs = found
    rest = rest_positions(motion)
    bones = bone_directions(motion)
    up = _signed_axis(rest[parts["chest"]] - rest[0]) if "chest" in parts else np.array([0.0, 1.0, 0.0])
    feet = [limb["foot"] for kind, limb in limbs if kind == "leg" and "foot" in limb]
    ahead = sum((bones[f] for f in feet), np.zeros(3))
    if "head" in parts and np.linalg.norm(ahead - ahead.dot(up) * up) < 1e-6:
        ahead = bones[parts["head"]]
    ahead = ahead - ahead.dot(up) * up
    by_names = not np.linalg.norm(ahead) > 1e-6
    if not by_names:
        forward = _signed_axis(ahead)
        left = np.cross(up, forward)
    else:  # no feet or head tip pointing forward: the joints' names say left
        words = [tokens(j.name) for j in motion.joints]
        lefts = [k for k, w in enumerate(words) if w and w[0] in ("left", "l")]
        rights = [k for k, w in enumerate(words) if w and w[0] in ("right", "r")]
        side = rest[lefts].mean(axis=0) - rest[rights].mean(axis=0) if lefts and rights else None
        if side is None or np.linalg.norm(side - side.dot(up) * up) < 1e-9:
            side = np.array([1.0, 0.0, 0.0]) if abs(up[0]) < 0.5 else np.array([0.0, 0.0, 1.0])
        left = _signed_axis(side - side.dot(up) * up)
        forward = np.cross(left, up)
    return np.vstack([forward, left, up]), by_names


def _signed_axis(v: np.ndarray) -> np.ndarray:
    axis = np.zeros(3)
    k = int(np.argmax(np.abs(v)))
    axis[k] = 1.0 if v[k] >= 0 else -1.0
    return axis


def rest_positions(motion: BvhMotion) -> np.ndarray:
    """Joint positions in the rest pose (all channels zero), shape (n_joints, 3), file axes."""
    pos = np.zeros((len(motion.joints), 3))
    for k, j in enumerate(motion.joints):
        pos[k] = j.offset + (pos[j.parent] if j.parent >= 0 else 0.0)
    return pos


def bone_directions(motion: BvhMotion) -> np.ndarray:
    """Each joint's bone in the rest pose: unit offset of its farthest child (or End Site), file axes.

    Returns
    -------
    ndarray, shape (n_joints, 3)
        Zero rows for joints with no child offset.
    """
    best = np.zeros((len(motion.joints), 3))
    for k, j in enumerate(motion.joints):
        if j.end is not None and np.linalg.norm(j.end) > np.linalg.norm(best[k]):
            best[k] = j.end
    for j in motion.joints:
        if j.parent >= 0 and np.linalg.norm(j.offset) > np.linalg.norm(best[j.parent]):
            best[j.parent] = j.offset
    norm = np.linalg.norm(best, axis=1, keepdims=True)
    return np.divide(best, norm, out=np.zeros_like(best), where=norm > 0)


def neutral_pose(motion: BvhMotion, axes: np.ndarray, parts: dict | None = None):
    """Orientation of each joint in the neutral pose (arms and legs hanging), gesturecli axes.

    The rest pose, whatever it is (T-pose, A-pose, bones along a local axis), with each joint
    of :data:`HANGING_PARTS` (:func:`body_parts`) turned by the shortest rotation that points
    its bone straight down; the other joints keep their rest orientation (identity). No names:
    the parts come from the hierarchy and the bone lengths.

    Returns
    -------
    list of Rotation (single), one per joint
    """
    from scipy.spatial.transform import Rotation

    parts = body_parts(motion) if parts is None else parts
    hanging = {k for name, k in parts.items() if name.split("_", 1)[-1] in HANGING_PARTS}
    bones = bone_directions(motion) @ axes.T
    down = np.array([0.0, 0.0, -1.0])
    out = []
    for k, b in enumerate(bones):
        if k in hanging and b.any():
            rot, _ = Rotation.align_vectors(down[None, :], b[None, :])
            out.append(rot)
        else:
            out.append(Rotation.identity())
    return out


# ----------------------------------------------------------------------------- streams


def read_bvh(path: str | Path) -> list[OrientationStream]:
    """Read a BVH file into one orientation stream per joint with rotation channels.

    Returns
    -------
    list of OrientationStream
        Named by joint; quaternions ``x y z w`` of the joint's world
        orientation in gesturecli's axes (``C R C^T``, :func:`body_axes`);
        time ``frame * Frame Time``; ``info["neutral"]`` the joint's neutral
        orientation (:func:`neutral_pose`), ``info["rotation_order"]``, ``info["part"]`` the
        body part it is (:func:`body_parts`; also the alias ``bvh:<part>``).
    """
    from scipy.spatial.transform import Rotation

    path = Path(path)
    state: dict = {}

    def start(joints, frame_time, declared):
        state["motion"] = motion = BvhMotion(joints=tuple(joints), frame_time=frame_time,
                                             values=np.empty((0, sum(len(j.channels) for j in joints))),
                                             source=str(path))
        change = Rotation.from_matrix(body_axes(motion))
        turned = [k for k, j in enumerate(joints) if j.rotation_order]
        sinks = state["quat"] = [GrowingArray(4, max(declared, 16)) for _ in turned]

        def consume(values: np.ndarray, _lines) -> None:
            world = replace(motion, values=values).world_rotations()
            for sink, k in zip(sinks, turned):
                sink.extend((change * world[k] * change.inv()).as_quat())
        return consume

    _, _, _, count = _read_motion(path, start)
    motion = state["motion"]
    parts = body_parts(motion)
    part_of = {k: name for name, k in parts.items() if name != "neck" or parts.get("head") != k}
    neutral = neutral_pose(motion, body_axes(motion), parts)
    time = np.arange(count) * motion.frame_time
    place = np.arange(1, time.size + 1)
    streams = []
    quats = iter(state["quat"])
    for k, (j, rest) in enumerate(zip(motion.joints, neutral)):
        if not j.rotation_order:
            continue
        parent = motion.joints[j.parent].name if j.parent >= 0 else ""
        info = {"reader": "bvh", "rotation_order": j.rotation_order, "neutral": rest.as_quat(),
                "time_source": f"frame x Frame Time ({motion.frame_time:g} s)",
                "frame_rate": 1.0 / motion.frame_time, "parent": parent, "part": part_of.get(k, "")}
        aliases = (PART_PREFIX + part_of[k],) if k in part_of else ()
        streams.append(OrientationStream(name=j.name, time=time, quat=next(quats).array(), source=str(path),
                                         place=place, place_label="frame", info=info, aliases=aliases))
    if not streams:
        raise InputError(f"{path}: no joint with rotation channels")
    _warn_first_frame_jump(path, [s for s in streams if s.info["part"]])
    _warn_missing_parts(path, motion, parts)
    return streams


def _warn_missing_parts(path: Path, motion: BvhMotion, parts: dict) -> None:
    """Warn when the hierarchy does not show a body, or its rest pose not which way it faces."""
    missing = [p for p in ("chest", "head", "left_upper_arm", "left_forearm", "right_upper_arm", "right_forearm")
               if p not in parts]
    if missing:
        warnings.warn(f"{path}: the hierarchy shows no {', '.join(missing)} (no spine joint with the neck and "
                      "both arms on it, or limbs of fewer than two bones); map the joints with --map "
                      "JOINT=SEGMENT", stacklevel=3)
    elif _axes_of(motion, body_parts_raw(motion))[1]:
        warnings.warn(f"{path}: the rest pose's feet and head do not point forward; which way is left was "
                      "taken from the joints' Left/Right names: check the arms' directions", stacklevel=3)


#: Frame 0 moving more than this many times the take's largest step (and 5 deg) is not of the take.
FIRST_FRAME_JUMP = 5.0


def _warn_first_frame_jump(path: Path, streams: list[OrientationStream]) -> None:
    """Warn when frame 0 is a pose of its own: it jumps from frame 1 far more than any later step.

    MVN Studio writes its rest pose as frame 0 of a BVH export, before the take's frames.
    """
    from scipy.spatial.transform import Rotation

    if not streams or streams[0].quat.shape[0] < 4:
        return
    steps = np.array([(Rotation.from_quat(s.quat[:-1]).inv() * Rotation.from_quat(s.quat[1:])).magnitude()
                      for s in streams])
    first, later = float(np.degrees(steps[:, 0].max())), float(np.degrees(steps[:, 1:].max()))
    if first > max(5.0, FIRST_FRAME_JUMP * later):
        warnings.warn(f"{path}: frame 0 jumps {first:.0f} deg from frame 1, where the take's frames move at "
                      f"most {later:.1f} deg a frame: frame 0 is a pose of its own (MVN Studio writes its rest "
                      "pose there), not of the take; it is kept (cut it off before learning)", stacklevel=3)
