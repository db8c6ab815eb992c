"""Postures and limits given to ``reproduce``: ``--start``, ``--via``, ``--goal``, ``--limits``.

A posture is ``NAME=VALUE,...`` on the command line, a one-row CSV file (joint names in its
header), or a recording whose last sample is taken (a ROS bag's ``sensor_msgs/JointState``:
"where the arm is now"). Names are the model's joints, or the robot's joints of a joint map
(mapped back through its sign and offset). Values are in the model's units, radians, unless
written with a unit (``30deg``, ``0.5rad``). Limits come from the URDF (``velocity``), a robot
profile TOML file and ``--max-acceleration``. Parsing and reading only: the numbers go to
:mod:`gesturecli.conditioning` and :mod:`gesturecli.timescale`.
"""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gesturecli.errors import DataError, InputError, UsageError

_ANGLE = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(rad|deg)?\s*$")
_TIME = re.compile(r"^\s*((?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(s|%)\s*$")
#: Largest |angle| a posture may give, rad (the data limit of docs/cli.md#exit-codes).
MAX_ANGLE = 1e6


@dataclass(frozen=True)
class Posture:
    """Joint values for some of the model's joints.

    Attributes
    ----------
    joints : tuple of int
        Indices among the model's joints.
    values : tuple of float
        rad (the model's units).
    source : str
        Where it came from, for messages.
    """

    joints: tuple[int, ...]
    values: tuple[float, ...]
    source: str


def parse_angle(text: str, where: str) -> float:
    """``1.2``, ``1.2rad`` or ``30deg`` as radians; anything else a :class:`UsageError` naming ``where``."""
    m = _ANGLE.match(text)
    if not m:
        raise UsageError(f"{where}: {text!r} is not an angle (a number of radians, or with a unit: "
                         "0.5rad, 30deg)")
    value = float(m.group(1))
    value = math.radians(value) if m.group(2) == "deg" else value
    if not abs(value) <= MAX_ANGLE:
        raise UsageError(f"{where}: {text!r} is beyond +-{MAX_ANGLE:g} rad")
    return value


def _model_joint(name: str, model_names, joint_map) -> tuple[int, float, float] | None:
    """``(index, sign, offset)`` of the model joint ``name`` is, or drives on the robot; else None."""
    if name in model_names:
        return model_names.index(name), 1.0, 0.0
    if joint_map is not None:
        for i, n in enumerate(model_names):
            m = joint_map.target(n)
            if m is not None and m.target == name and m.sign != 0:
                return i, m.sign, m.offset
    return None


def _resolve(pairs, model_names, joint_map, source: str, strict: bool) -> Posture:
    """Name-value pairs on the model's joints (robot names mapped back: ``(value - offset) / sign``)."""
    joints, values, ignored = [], [], []
    for name, value in pairs:
        hit = _model_joint(name, model_names, joint_map)
        if hit is None:
            if strict:
                raise UsageError(f"{source}: {name!r} is not a joint of the model ({', '.join(model_names[:8])}"
                                 f"{', ...' if len(model_names) > 8 else ''}) nor of the robot through "
                                 "--joint-map")
            ignored.append(name)
            continue
        if hit[0] in joints:
            raise UsageError(f"{source}: joint {model_names[hit[0]]!r} is given twice")
        if not abs(value) <= MAX_ANGLE:
            raise DataError(f"{source}: joint {name!r} has no usable value ({value})")
        joints.append(hit[0])
        values.append((value - hit[2]) / hit[1])
    if ignored:
        warnings.warn(f"{source}: joints the model does not have, ignored: {', '.join(ignored)}", stacklevel=2)
    if not joints:
        raise DataError(f"{source}: none of its joints is a joint of the model ({', '.join(model_names[:8])})")
    return Posture(tuple(joints), tuple(values), source)


def _csv_posture(path: Path, option: str) -> list[tuple[str, float]]:
    """The name-value pairs of a one-row CSV (``#`` comment lines skipped, a ``time`` column ignored)."""
    import csv

    from gesturecli.fileio import check_input

    p = check_input(path, "posture")
    try:
        with open(p, newline="", encoding="utf-8") as fh:
            rows = [r for r in csv.reader(line for line in fh if not line.lstrip().startswith("#")) if r]
    except UnicodeDecodeError:
        raise InputError(f"{option} {p}: not a UTF-8 text file") from None
    if len(rows) != 2:
        raise InputError(f"{option} {p}: expected a header of joint names and one row of values, got "
                         f"{max(len(rows) - 1, 0)} rows")
    header, row = [c.strip() for c in rows[0]], [c.strip() for c in rows[1]]
    if len(header) != len(row):
        raise InputError(f"{option} {p}, line 2: {len(row)} values for {len(header)} columns")
    pairs = []
    for name, cell in zip(header, row):
        if name.lower() != "time":
            try:
                pairs.append((name, parse_angle(cell, f"{option} {p}, column {name}")))
            except UsageError as exc:
                raise InputError(str(exc)) from None
    return pairs


def read_posture(text: str, model_names, joint_map=None, option: str = "--start",
                 recording=None) -> Posture:
    """A posture: ``NAME=VALUE,...``, a one-row CSV, or a joint recording's last sample.

    Parameters
    ----------
    text : str
    model_names : tuple of str
        The model's joints.
    joint_map : JointMap, optional
        Lets the robot's joint names be used.
    option : str
        For the messages.
    recording : callable, optional
        ``recording(path, option) -> [(joint name, value), ...]``: each joint's last sample in a
        recording of joint encoders (the command line passes
        :func:`gesturecli.ingest.pipeline.last_joint_positions`; readers are not the robot's room).
        Without it, only ``NAME=VALUE,...`` and CSV postures are read.

    Raises
    ------
    UsageError, InputError, DataError
    """
    model_names = tuple(model_names)
    if "=" in text:
        pairs = []
        for item in text.split(","):
            name, sep, value = item.partition("=")
            if not sep or not name.strip():
                raise UsageError(f"{option} {text!r}: expected NAME=VALUE,... (item {item!r})")
            pairs.append((name.strip(), parse_angle(value, f"{option} {name.strip()}")))
        return _resolve(pairs, model_names, joint_map, option, strict=True)
    from gesturecli.fileio import check_input

    p = check_input(Path(text), "posture")
    if p.suffix.lower() == ".csv":
        pairs = _csv_posture(p, option)
    elif recording is not None:
        pairs = recording(p, option)
    else:
        raise InputError(f"{option} {p}: not a CSV posture (a posture is NAME=VALUE,... or a one-row CSV here)")
    return _resolve(pairs, model_names, joint_map, f"{option} {p}", strict=False)


def split_via(text: str) -> tuple[float, str, str]:
    """``T:POSTURE`` as ``(value, unit, posture)``: ``1.5s`` (seconds) or ``50%`` (of the duration)."""
    when, sep, rest = text.partition(":")
    m = _TIME.match(when)
    if not sep or not m or not rest.strip():
        raise UsageError(f"--via {text!r}: expected T:POSTURE with T in seconds (1.5s) or a share of the "
                         "duration (50%), e.g. --via 50%:elbow=0.4")
    return float(m.group(1)), m.group(2), rest.strip()


# ----------------------------------------------------------------------------- limits


def _limit(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0 or \
            not math.isfinite(value):
        raise InputError(f"{where} must be a positive number, got {value!r}")
    return float(value)


def _by_joint(pairs, model_names, joint_map, where: str) -> dict[int, float]:
    out = {}
    for name, value in pairs:
        hit = _model_joint(name, model_names, joint_map)
        if hit is None:
            raise InputError(f"{where}: {name!r} is not a joint of the model nor of the robot through --joint-map")
        out[hit[0]] = value
    return out


def read_profile(path: Path, model_names, joint_map=None) -> tuple[dict[int, float], dict[int, float]]:
    """A robot profile TOML file: ``[velocity]`` (rad/s) and ``[acceleration]`` (rad/s^2) by joint name.

    Returns
    -------
    velocity, acceleration : dict
        Model joint index -> limit.
    """
    from gesturecli.fileio import check_input, load_toml

    p = check_input(path, "robot profile")
    data = load_toml(p, "robot profile")
    unknown = sorted(set(data) - {"velocity", "acceleration"})
    if unknown:
        raise InputError(f"robot profile {p}: unknown section(s) {unknown}; expected [velocity], [acceleration]")
    out = []
    for key in ("velocity", "acceleration"):
        table = data.get(key, {})
        if not isinstance(table, dict):
            raise InputError(f"robot profile {p}: [{key}] must be a table of joint = limit")
        where = f"robot profile {p}, [{key}]"
        pairs = [(n, _limit(v, f"{where} {n}")) for n, v in table.items()]
        out.append(_by_joint(pairs, tuple(model_names), joint_map, where))
    return out[0], out[1]


def parse_max_acceleration(text: str, model_names, joint_map=None) -> dict[int, float]:
    """``--max-acceleration``: ``VALUE`` for every joint or ``NAME=VALUE,...`` (rad/s^2)."""
    model_names = tuple(model_names)

    def number(v: str, where: str) -> float:
        try:
            return _limit(float(v), where)
        except (ValueError, InputError):
            raise UsageError(f"{where}: {v!r} is not a positive number of rad/s^2") from None

    if "=" not in text:
        return dict.fromkeys(range(len(model_names)), number(text, "--max-acceleration"))
    pairs = [(n.strip(), number(v, f"--max-acceleration {n.strip()}"))
             for n, _, v in (item.partition("=") for item in text.split(","))]
    try:
        return _by_joint(pairs, model_names, joint_map, "--max-acceleration")
    except InputError as exc:
        raise UsageError(str(exc)) from None


def urdf_velocities(desc, model_names, joint_map=None) -> dict[int, float]:
    """The URDF's ``<limit velocity>`` of each robot joint a model joint drives (rad/s)."""
    out = {}
    by_name = {j.name: j for j in desc.joints}
    for i, name in enumerate(model_names):
        if joint_map is None:
            joint = by_name.get(name)
        else:
            m = joint_map.target(name)
            joint = by_name.get(m.target) if m is not None else None
        if joint is not None and math.isfinite(joint.velocity) and joint.velocity > 0:
            out[i] = joint.velocity
    return out


def limit_array(limits: dict[int, float], n: int) -> np.ndarray:
    """Limits by index as an array of ``n`` (``inf`` where none)."""
    out = np.full(n, np.inf)
    for i, v in limits.items():
        out[i] = v
    return out
