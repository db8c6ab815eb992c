"""Sensor maps (``--sensor-map FILE``): OpenSense XML or a TOML ``[sensors]`` table.

OpenSim's OpenSense reads Xsens exports with an ``XsensDataReaderSettings``
XML file: a ``trial_prefix`` (the common start of the trial's file names)
and, per ``ExperimentalSensor name="_00B42268"``, the ``name_in_model`` of
the body frame it is on (``torso_imu``). :func:`read_sensor_map` reads it (or
a TOML file with a ``[sensors]`` table, ``"00B42268" = "torso"``) and
:func:`sensor_mapping` turns it into stream -> segment entries of a
skeleton, like its own ``[sensors]`` table:

* the sensor id loses OpenSense's leading ``_``;
* the model name loses its ``_imu`` suffix and is matched to a segment: an
  OpenSim body of the upper-limb models (:data:`OPENSIM_BODIES`: ``humerus_r``
  is the right upper arm, ``radius_r``/``ulna_r`` the forearm, ...), else a
  segment of that name or alias (``torso``, ``head``);
* entries matching no segment of the skeleton (``pelvis_imu``, ``femur_r_imu``
  with the upper-body default skeleton) are left out with a warning.

:func:`select_trial` keeps the inputs whose file names start with the trial
prefix, when some do.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path

from gesturecli.errors import InputError
from gesturecli.fileio import load_toml

#: OpenSim body names (Rajagopal, arm26, MoBL-ARMS models) -> gesturecli segment.
OPENSIM_BODIES = {
    "torso": "torso", "thorax": "torso", "head": "head",
    "humerus_r": "right_upper_arm", "humerus_l": "left_upper_arm",
    "radius_r": "right_forearm", "ulna_r": "right_forearm",
    "radius_l": "left_forearm", "ulna_l": "left_forearm",
    "hand_r": "right_hand", "hand_l": "left_hand",
}


@dataclass(frozen=True)
class SensorMap:
    """A sensor map file.

    Attributes
    ----------
    entries : dict of str to str
        Sensor id (or stream name) -> model body (OpenSense) or segment (TOML).
    trial_prefix : str
        OpenSense's common start of the trial's file names ("" for TOML).
    source : str
    """

    entries: dict = field(default_factory=dict)
    trial_prefix: str = ""
    source: str = ""


def read_sensor_map(path: str | Path) -> SensorMap:
    """Read an OpenSense XML sensor mapping or a TOML ``[sensors]`` table.

    Raises
    ------
    InputError
        Missing file, XML or TOML syntax error, no sensor entry, an entry without
        ``name_in_model``, naming the file.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"sensor map {p} does not exist" if not p.exists() else f"sensor map {p} is not a file")
    if p.suffix.lower() == ".toml":
        return _read_toml(p)
    import xml.etree.ElementTree as ET

    try:
        root = ET.parse(p).getroot()
    except ET.ParseError as exc:
        raise InputError(f"sensor map {p}: XML error: {exc}") from exc
    entries: dict[str, str] = {}
    for k, sensor in enumerate(root.iter("ExperimentalSensor"), start=1):
        sid = (sensor.get("name") or "").strip()
        model = (sensor.findtext("name_in_model") or "").strip()
        if not sid or not model:
            raise InputError(f"sensor map {p}: ExperimentalSensor {k} needs a name attribute and <name_in_model>")
        entries[sid.removeprefix("_")] = model
    if not entries:
        raise InputError(f"sensor map {p}: no <ExperimentalSensor> (expected OpenSense's "
                         "XsensDataReaderSettings, or a TOML file with a [sensors] table)")
    return SensorMap(entries=entries, trial_prefix=(root.findtext(".//trial_prefix") or "").strip(), source=str(p))


def _read_toml(p: Path) -> SensorMap:
    data = load_toml(p, "sensor map")
    table = data.get("sensors")
    if not isinstance(table, dict) or not table or not all(isinstance(v, str) for v in table.values()):
        raise InputError(f"sensor map {p}: expected a [sensors] table of 'sensor = \"segment\"'")
    return SensorMap(entries={str(k): v for k, v in table.items()}, source=str(p))


def sensor_mapping(sensor_map: SensorMap, skeleton) -> dict[str, str]:
    """Stream -> segment entries of ``skeleton`` from a sensor map (rules in the module docstring).

    Parameters
    ----------
    sensor_map : SensorMap
    skeleton : Skeleton

    Returns
    -------
    dict of str to str
    """
    from gesturecli.ingest.skeleton import match_segment

    bare = replace(skeleton, sensors={})  # aliases only
    out: dict[str, str] = {}
    left_out = []
    for sid, model in sensor_map.entries.items():
        if model in skeleton.segments:
            out[sid] = model
            continue
        body = model.removesuffix("_imu")
        seg = OPENSIM_BODIES.get(body.lower())
        if seg not in skeleton.segments:
            seg = body if body in skeleton.segments else match_segment(bare, [body])
        if seg is None:
            left_out.append(f"{model} ({sid})")
        else:
            out[sid] = seg
    if left_out:
        warnings.warn(f"sensor map {sensor_map.source}: {len(left_out)} sensor(s) on bodies skeleton "
                      f"{skeleton.name} has no segment for, left out: {', '.join(left_out[:8])}", stacklevel=3)
    return out


def select_trial(formats: list[tuple[Path, str]], prefix: str) -> list[tuple[Path, str]]:
    """The inputs whose file names start with the trial prefix, when some do (a warning otherwise)."""
    if not prefix:
        return formats
    kept = [(p, f) for p, f in formats if p.name.startswith(prefix)]
    if not kept:
        warnings.warn(f"no input file name starts with the sensor map's trial prefix {prefix!r}; all inputs used",
                      stacklevel=3)
        return formats
    if len(kept) < len(formats):
        warnings.warn(f"trial prefix {prefix!r}: {len(formats) - len(kept)} input file(s) of other trials skipped",
                      stacklevel=3)
    return kept
