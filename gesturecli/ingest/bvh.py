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

Calibration needs no still frames: the neutral pose (:func:`neutral_pose`)
is the rest pose (all channels zero, usually a T-pose or an A-pose) with the
arms lowered along the body, and is given to the pipeline in ``info["neutral"]``.
Positions are not used.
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
#: Name words of the clavicles, whose bones point sideways in the neutral pose too.
CLAVICLE_WORDS = ("shoulder", "collar", "clavicle")
#: Name words that put a joint (and its descendants) in an arm chain.
ARM_WORDS = ("arm", "forearm", "uparm", "lowarm", "upperarm", "hand", "elbow", "wrist") + CLAVICLE_WORDS
#: An arm bone further than this from straight down (rad) is lowered for the neutral pose.
LOWER_ABOVE = math.radians(20.0)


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


# ----------------------------------------------------------------------------- parsing


def looks_like_bvh(head: bytes) -> bool:
    """Whether a file starts with ``HIERARCHY``."""
    return head.lstrip().upper().startswith(b"HIERARCHY")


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
        raise InputError(f"cannot read {path}: {exc.strerror or exc}") from None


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


def body_axes(motion: BvhMotion) -> np.ndarray:
    """The change of axes from the file's to gesturecli's (x forward, y left, z up).

    Up is the signed file axis closest to the direction from the root to the
    joints named ``Head``/``Neck``/``Spine*`` (y when there are none); left is
    the signed axis, square to up, closest to the mean rest position of the
    ``Left*`` joints minus that of the ``Right*`` joints (x when there are
    none); forward is left x up.

    Returns
    -------
    ndarray, shape (3, 3)
        ``C`` with ``v_gesturecli = C @ v_file`` (a rotation).
    """
    rest = rest_positions(motion)
    words = [tokens(j.name) for j in motion.joints]
    up_idx = [k for k, w in enumerate(words) if w and w[0] in ("head", "neck", "spine", "spine1", "chest")]
    up = _signed_axis(rest[up_idx].mean(axis=0) - rest[0] if up_idx else np.array([0.0, 1.0, 0.0]))
    left_idx = [k for k, w in enumerate(words) if w and w[0] in ("left", "l")]
    right_idx = [k for k, w in enumerate(words) if w and w[0] in ("right", "r")]
    side = rest[left_idx].mean(axis=0) - rest[right_idx].mean(axis=0) if left_idx and right_idx else None
    if side is None or np.linalg.norm(side - side.dot(up) * up) < 1e-9:
        side = np.array([1.0, 0.0, 0.0]) if abs(up[0]) < 0.5 else np.array([0.0, 0.0, 1.0])
    left = _signed_axis(side - side.dot(up) * up)
    forward = np.cross(left, up)
    return np.vstack([forward, left, up])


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


def neutral_pose(motion: BvhMotion, axes: np.ndarray):
    """Orientation of each joint in the neutral pose (arms hanging), gesturecli axes.

    The rest pose with the arm joints turned down: a joint of an arm chain (it
    or an ancestor is named with one of :data:`ARM_WORDS`), other than a
    clavicle (:data:`CLAVICLE_WORDS`), whose bone points more than
    :data:`LOWER_ABOVE` away from straight down and more sideways than
    forward (the arms of a T-pose or an A-pose) is turned by the shortest
    rotation that points its bone down; the other joints keep their rest
    orientation (identity).

    Returns
    -------
    list of Rotation (single), one per joint
    """
    from scipy.spatial.transform import Rotation

    bones = bone_directions(motion) @ axes.T
    down = np.array([0.0, 0.0, -1.0])
    words = [set(tokens(j.name)) for j in motion.joints]
    in_arm: list[bool] = []
    for j, w in zip(motion.joints, words):
        in_arm.append(bool(w & set(ARM_WORDS)) or (j.parent >= 0 and in_arm[j.parent]))
    out = []
    for b, w, arm in zip(bones, words, in_arm):
        angle = math.acos(max(-1.0, min(1.0, float(b.dot(down))))) if b.any() else 0.0
        if arm and not w & set(CLAVICLE_WORDS) and angle > LOWER_ABOVE and abs(b[1]) >= abs(b[0]):
            axis = np.cross(b, down)
            out.append(Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle))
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
        orientation (:func:`neutral_pose`), ``info["rotation_order"]``.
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
    neutral = neutral_pose(motion, body_axes(motion))
    time = np.arange(count) * motion.frame_time
    place = np.arange(1, time.size + 1)
    streams = []
    quats = iter(state["quat"])
    for j, rest in zip(motion.joints, neutral):
        if not j.rotation_order:
            continue
        parent = motion.joints[j.parent].name if j.parent >= 0 else ""
        info = {"reader": "bvh", "rotation_order": j.rotation_order, "neutral": rest.as_quat(),
                "time_source": f"frame x Frame Time ({motion.frame_time:g} s)",
                "frame_rate": 1.0 / motion.frame_time, "parent": parent}
        streams.append(OrientationStream(name=j.name, time=time, quat=next(quats).array(), source=str(path),
                                         place=place, place_label="frame", info=info))
    if not streams:
        raise InputError(f"{path}: no joint with rotation channels")
    return streams
