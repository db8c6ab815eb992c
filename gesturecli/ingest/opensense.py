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
prefix, when some do. :func:`maps_in_folders` finds the sensor map an OpenSense trial folder
holds beside its exports, and :func:`skeleton_for` picks the OpenSim skeleton for a map that
names OpenSim lower-body bodies (pelvis, femur, tibia, calcn).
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


#: OpenSim bodies whose presence in a sensor map selects the OpenSim skeleton (a lower- or
#: whole-body set; maps of the upper limbs only keep the default skeleton).
LOWER_BODIES = ("pelvis", "femur_r", "femur_l", "tibia_r", "tibia_l", "calcn_r", "calcn_l")
#: The shipped skeleton :func:`skeleton_for` restricts.
OPENSIM_SKELETON = "opensim-body"
#: Bytes of an XML file read to tell whether it is a sensor map.
_PEEK = 4096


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


def _body(model: str) -> str:
    """An OpenSense ``name_in_model`` without its ``_imu`` suffix (``femur_r_imu`` -> ``femur_r``)."""
    return model.removesuffix("_imu")


def skeleton_for(sensor_map: SensorMap):
    """The OpenSim skeleton for a map naming OpenSim lower-body bodies, else None.

    :data:`OPENSIM_SKELETON` with the joints whose segments the map names (the distal one, and
    the proximal one or ``world``): the 8-sensor OpenSense trial (torso, pelvis, femurs, tibias,
    calcanei) keeps the pelvis, lumbar, hips, knees and ankles; a thigh and a shank, the knee.

    Returns
    -------
    Skeleton or None
    """
    from gesturecli.ingest.skeleton import WORLD, load_skeleton, select_joints

    bodies = {_body(m) for m in sensor_map.entries.values()}
    if not bodies & set(LOWER_BODIES):
        return None
    skel = load_skeleton(OPENSIM_SKELETON)
    mapped = set(sensor_mapping(replace(sensor_map, entries={k: v for k, v in sensor_map.entries.items()
                                                              if _body(v) in skel.segments}), skel).values())
    keep = [j.name for j in skel.joints if j.distal in mapped and (j.proximal in mapped or j.proximal == WORLD)]
    if not keep:
        return None
    where = f"{skel.source}, the joints of the bodies {sensor_map.source} names"
    return replace(select_joints(skel, only=keep), source=where)


def maps_in_folders(inputs) -> list[Path]:
    """The OpenSense sensor maps (XML with ``ExperimentalSensor``) in the input folders.

    A trial folder holds its exports and the ``myIMUMappings.xml`` that maps them; ingest uses
    that map (or skips it when ``--sensor-map`` is given) instead of reporting an unknown format.
    """
    from gesturecli.ingest.sniff import is_rosbag

    found = []
    for raw in inputs:
        folder = Path(raw)
        if not folder.is_dir() or is_rosbag(folder):
            continue
        for f in sorted(folder.iterdir()):
            if f.suffix.lower() == ".xml" and f.is_file() and not f.name.startswith("."):
                try:
                    with open(f, "rb") as fh:
                        head = fh.read(_PEEK)
                except OSError:
                    continue
                if b"ExperimentalSensor" in head or b"XsensDataReaderSettings" in head:
                    found.append(f)
    return found
