"""Joint maps: how gesturecli's joint names map onto another robot's joints (``--joint-map``).

A neutral module, below both rooms that read the same TOML file (its format is in
``docs/robot.md``): ``robot`` plays a gesture on a robot through it, ``ingest`` renames a robot's
logged joints through it (:mod:`gesturecli.ingest.jointnames`). It reads the file and holds the
mapping; it imports neither ``robot`` nor ``ingest``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from gesturecli.errors import InputError
from gesturecli.fileio import load_toml

#: The links whose paths are drawn as the hands (``render --hand-paths``) when a map names none.
DEFAULT_HAND_LINKS = ("l_hand_point", "r_hand_point")


@dataclass(frozen=True)
class JointMapping:
    """One gesturecli joint played on a robot joint: ``robot = sign * angle + offset`` (rad)."""

    target: str
    sign: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class JointMap:
    """How gesturecli joint names map onto a robot's joints, and which links are the hands.

    Joints not listed in ``mappings`` keep their name; ``dropped`` lists joints not played.
    """

    mappings: dict[str, JointMapping] = field(default_factory=dict)
    dropped: frozenset[str] = frozenset()
    left_hand: str = DEFAULT_HAND_LINKS[0]
    right_hand: str = DEFAULT_HAND_LINKS[1]
    source: str = ""

    def target(self, name: str) -> JointMapping | None:
        """The mapping of gesturecli joint ``name`` (identity when unlisted), ``None`` if dropped."""
        if name in self.dropped:
            return None
        return self.mappings.get(name, JointMapping(name))


def _number(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(f"{where} must be a finite number, got {value!r}")
    return float(value)


def read_joint_map(path: str | Path) -> JointMap:
    """Read a joint-map TOML file (format in ``docs/robot.md``).

    ::

        [joints]
        l_shoulder_flexion = "LShoulderPitch"                  # rename
        l_shoulder_abduction = { joint = "LShoulderRoll", sign = -1, offset = 0.0 }
        head_roll = false                                      # not played
        [hands]
        left = "l_gripper"
        right = "r_gripper"

    Raises
    ------
    InputError
        Missing file, invalid TOML, unknown sections or keys, wrong value types; the message
        names the file and the key.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"joint map {p} does not exist" if not p.exists() else f"joint map {p} is not a file")
    data = load_toml(p, "joint map")
    unknown = sorted(set(data) - {"joints", "hands"})
    if unknown:
        raise InputError(f"joint map {p}: unknown section(s) {unknown}; expected [joints] and [hands]")
    joints = data.get("joints", {})
    hands = data.get("hands", {})
    if not isinstance(joints, dict) or not isinstance(hands, dict):
        raise InputError(f"joint map {p}: [joints] and [hands] must be tables")
    mappings: dict[str, JointMapping] = {}
    dropped = set()
    for name, value in joints.items():
        where = f"joint map {p}, [joints] {name}"
        if value is False:
            dropped.add(name)
        elif isinstance(value, str) and value:
            mappings[name] = JointMapping(value)
        elif isinstance(value, dict):
            bad = sorted(set(value) - {"joint", "sign", "offset"})
            if bad:
                raise InputError(f"{where}: unknown key(s) {bad}; expected joint, sign, offset")
            target = value.get("joint", name)
            if not isinstance(target, str) or not target:
                raise InputError(f"{where}: 'joint' must be a joint name")
            sign = _number(value.get("sign", 1.0), f"{where}: 'sign'")
            offset = _number(value.get("offset", 0.0), f"{where}: 'offset'")
            mappings[name] = JointMapping(target, sign, offset)
        else:
            raise InputError(f"{where}: expected a joint name, a table {{ joint, sign, offset }} or false")
    bad = sorted(set(hands) - {"left", "right"})
    if bad:
        raise InputError(f"joint map {p}, [hands]: unknown key(s) {bad}; expected left, right")
    for key in ("left", "right"):
        if key in hands and (not isinstance(hands[key], str) or not hands[key]):
            raise InputError(f"joint map {p}, [hands] {key}: expected a link name")
    return JointMap(
        mappings=mappings, dropped=frozenset(dropped),
        left_hand=hands.get("left", DEFAULT_HAND_LINKS[0]),
        right_hand=hands.get("right", DEFAULT_HAND_LINKS[1]),
        source=str(p),
    )
