"""Joint names of kinesthetic logs: the robot's names, the recording's own, or renamed.

A joint log (``sensor_msgs/JointState`` topic, joint CSV) names its joints
its own way. :func:`resolve_joint_names` decides the demonstration's joints:

* each logged name is first renamed by the user (``--rename OLD=NEW``,
  ``--joint-map FILE``: ``new = sign * old + offset``), else by the
  skeleton's ``[kinesthetic.rename]`` table;
* when some renamed name is one of the skeleton's robot joints (the
  humanoid's 16 by default), the demonstration has those joints, in their
  order, the others unrecorded (the logged names that are no robot joint
  are ignored with a warning);
* otherwise the demonstration keeps the recording's names, in the order of
  the log, all recorded: a 7-joint arm gives a 7-joint demonstration
  (``<joint>_std`` columns beside ``<joint>``, a reproduction's standard
  deviations, are ignored with a warning).

The joint map file is the one of ``docs/robot.md`` (:func:`read_joint_map`),
read with the log's names on the left.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path

from gesturecli.errors import InputError, SettingError
from gesturecli.ingest.streams import JointStream


@dataclass(frozen=True)
class JointRename:
    """User renaming of logged joints: ``new = sign * old + offset`` (radians).

    Attributes
    ----------
    targets : dict of str to (str, float, float)
        Logged name -> (new name, sign, offset).
    dropped : frozenset of str
        Logged names left out of the demonstration.
    source : str
        Where the renaming came from (for the metadata).
    """

    targets: dict = field(default_factory=dict)
    dropped: frozenset = frozenset()
    source: str = ""

    def __bool__(self) -> bool:
        return bool(self.targets or self.dropped)


def parse_renames(items: list[str]) -> dict[str, str]:
    """``--rename OLD=NEW`` items as a dict (the first ``=`` splits).

    Raises
    ------
    DataError
        An item without ``=``, with an empty side, or not UTF-8 (bytes the shell passed undecoded).
    """
    out = {}
    for item in items:
        old, sep, new = item.partition("=")
        if not sep or not old or not new:
            raise SettingError("rename", repr(item), "expected OLD=NEW")
        try:
            item.encode("utf-8")
        except UnicodeEncodeError:
            raise SettingError("rename", ascii(item), "not UTF-8 text (joint names are written as UTF-8)") from None
        out[old] = new
    return out


def joint_rename(pairs: dict[str, str] | None = None, joint_map: str | Path | None = None) -> JointRename:
    """The renaming given by ``--rename OLD=NEW`` pairs and a ``--joint-map`` TOML file.

    Parameters
    ----------
    pairs : dict of str to str, optional
        Logged name -> new name; wins over the file's entry for the same name.
    joint_map : str or Path, optional
        Joint-map TOML (``[joints] old = "new"`` or ``old = { joint = "new",
        sign = -1, offset = 0.0 }`` or ``old = false``; ``[hands]`` is ignored).

    Raises
    ------
    InputError
        Unreadable or invalid joint map, two logged names renamed to one name.
    """
    targets: dict[str, tuple[str, float, float]] = {}
    dropped: frozenset = frozenset()
    sources = []
    if joint_map is not None:
        from gesturecli.jointmap import read_joint_map

        jm = read_joint_map(joint_map)
        targets.update({k: (m.target, m.sign, m.offset) for k, m in jm.mappings.items()})
        dropped = jm.dropped
        sources.append(f"--joint-map {joint_map}")
    for old, new in (pairs or {}).items():
        targets[old] = (new, 1.0, 0.0)
    if pairs:
        sources.append("--rename")
    seen: dict[str, str] = {}
    for old, (new, _, _) in targets.items():
        if new in seen:
            raise InputError(f"joints {seen[new]} and {old} are both renamed to {new}")
        seen[new] = old
    return JointRename(targets=targets, dropped=frozenset(dropped) - set(pairs or {}),
                       source=", ".join(sources))


@dataclass(frozen=True)
class JointNames:
    """The joints of a kinesthetic demonstration and the streams that record them.

    Attributes
    ----------
    names : tuple of str
        The demonstration's joint names (columns).
    streams : dict of str to JointStream
        Name -> its stream, renamed, with sign and offset applied.
    renamed : dict of str to str
        Logged name -> demonstration name, for the names that changed.
    native : bool
        True when the recording's own names are kept (no robot joint among them).
    ignored : tuple of str
        Logged names left out (not robot joints, or dropped by the joint map).
    """

    names: tuple[str, ...]
    streams: dict
    renamed: dict
    native: bool
    ignored: tuple[str, ...] = ()


def resolve_joint_names(streams: list[JointStream], robot_joints: tuple[str, ...],
                        skeleton_rename: dict[str, str],
                        rename: JointRename | None = None) -> JointNames:
    """Decide a joint log's demonstration joints (rules in the module docstring).

    Parameters
    ----------
    streams : list of JointStream
        One per logged joint (names unique).
    robot_joints : tuple of str
        The skeleton's robot joints.
    skeleton_rename : dict of str to str
        The skeleton's ``[kinesthetic.rename]`` table.
    rename : JointRename, optional
        ``--rename`` / ``--joint-map``.

    Returns
    -------
    JointNames

    Raises
    ------
    InputError
        A joint recorded twice, a user rename naming no logged joint.
    """
    rename = rename or JointRename()
    logged = {s.name for s in streams}
    unused = sorted(set(rename.targets) - logged)
    if unused:
        raise InputError(f"{rename.source}: joint(s) {', '.join(unused)} are not in the recording, which "
                         f"has {', '.join(sorted(logged)[:10])}")
    out: dict[str, JointStream] = {}
    renamed: dict[str, str] = {}
    ignored = []
    robot_mode = False
    for s in streams:
        if s.name in rename.dropped:
            ignored.append(s.name)
            continue
        new, sign, offset = rename.targets.get(s.name, (skeleton_rename.get(s.name, s.name), 1.0, 0.0))
        robot_mode = robot_mode or new in robot_joints
        if new in out:
            raise InputError(f"joint '{new}' is recorded twice: {out[new].label} and {s.label}")
        if new != s.name:
            renamed[s.name] = new
        if sign != 1.0 or offset != 0.0:
            s = replace(s, position=sign * s.position + offset)
        out[new] = replace(s, name=new)
    if not robot_mode:
        std = [n for n in out if n.endswith("_std") and n[:-4] in out]
        if std:  # a gesturecli reproduction CSV: time, joints, then their standard deviations
            warnings.warn(f"column(s) {', '.join(std[:4])}{' ...' if len(std) > 4 else ''} are the standard "
                          "deviations of a reproduction, not joints; ignored", stacklevel=3)
            out = {n: v for n, v in out.items() if n not in std}
        return JointNames(names=tuple(out), streams=out, renamed=renamed, native=True,
                          ignored=tuple(ignored + std))
    unknown = [n for n in out if n not in robot_joints]
    if unknown:
        warnings.warn(f"logged joint(s) not robot joints of the skeleton, ignored: {', '.join(unknown[:8])}"
                      " (without any robot joint name the recording's own names are kept)", stacklevel=3)
    kept = {n: s for n, s in out.items() if n in robot_joints}
    return JointNames(names=tuple(robot_joints), streams=kept, renamed=renamed, native=False,
                      ignored=tuple(ignored + unknown))
