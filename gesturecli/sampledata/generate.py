"""The ``sample_data/`` folder: ten gestures, seven demonstrations each, in real recording formats.

For each gesture (paper 3.2): demonstrations 1-3 with the motion sensors,
4-6 by kinesthetic teaching, and a 7th, held back from training, with the
motion sensors, to test recognition. The formats rotate over the slots
(:data:`SLOTS`) so that the demo exercises every reader:

====  =============  ==============================================================
slot  modality       file
====  =============  ==============================================================
1     sensors        ``1-imu/``: ROS 2 bag (MCAP, zstd), 8 ``sensor_msgs/Imu`` topics
2     sensors        ``2-xsens/``: 8 Xsens MT Manager 2022 exports (``MT_*_<id>.txt``)
3     sensors        ``3-imu.bag``: ROS 1 bag (bz2), 8 ``sensor_msgs/Imu`` topics
4     kinesthetic    ``4-joints.bag``: ROS 1 bag (bz2), ``sensor_msgs/JointState``, 1000 Hz
5     kinesthetic    ``5-joints/``: ROS 2 bag (MCAP, zstd), ``sensor_msgs/JointState``, 1000 Hz
6     kinesthetic    ``6-joints.bag``: ROS 1 bag (bz2), ``sensor_msgs/JointState``, 1000 Hz
7     sensors        ``7-heldback-imu/``: ROS 2 bag (MCAP, zstd), not used for training
====  =============  ==============================================================

Slots 1-6 make ``sample_data/`` (committed, 5.6 MB); slot 7 is written
on request (``held_back=True``, ``gesturecli sample-data DIR --held-back``),
as ``make demo`` does under ``out/``.

Every random draw comes from ``numpy.random.default_rng([seed, gesture,
slot])``, and every timestamp from a fixed session clock
(:data:`SESSION_START_NS`), so the same seed writes the same bytes, whatever
subset of gestures is generated. ``manifest.json`` lists each file with its
gesture, modality, format and sample count; ``README.md`` describes them.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gesturecli.sampledata import writers
from gesturecli.sampledata.gestures import GESTURES, Gesture, get_gesture
from gesturecli.sampledata.recording import (
    ENCODER_RATE,
    NOISE_DEG,
    SEGMENTS,
    SENSOR_RATE,
    kinesthetic_recording,
    sensor_recording,
)
from gesturecli.sampledata.variation import ENCODER_RESOLUTION, KINESTHETIC_CORRECTION, draw_style, draw_variation

#: Session clock: 2007-03-09 10:00:00 UTC (HRI 2007), ns since the epoch. Gesture g, slot i
#: starts ``100 g + 10 i`` seconds later.
SESSION_START_NS = 1_173_434_400 * 1_000_000_000
#: Xsens DeviceId of the MTw sensor on each segment (the same suit for every recording).
XSENS_DEVICE_IDS: dict[str, str] = {seg: f"00B43A{0x10 + i:02X}" for i, seg in enumerate(SEGMENTS)}
#: The Awinda master's id in the Xsens file names.
XSENS_MASTER = "0120A7C3"
#: Skeleton file mapping the Xsens DeviceIds to segments, written beside the gestures.
XSENS_SKELETON = "xsens-sensors.toml"


@dataclass(frozen=True)
class Slot:
    """One demonstration slot of every gesture.

    Attributes
    ----------
    index : int
        1-7.
    modality : str
        ``"sensors"`` or ``"kinesthetic"``.
    fmt : str
        ``"ros2-imu"``, ``"xsens"``, ``"ros1-imu"``, ``"ros1-joints"``,
        ``"ros2-joints"``.
    name : str
        File or folder name inside the gesture's folder.
    training : bool
        False for the held-back demonstration.
    """

    index: int
    modality: str
    fmt: str
    name: str
    training: bool = True


SLOTS: tuple[Slot, ...] = (
    Slot(1, "sensors", "ros2-imu", "1-imu"),
    Slot(2, "sensors", "xsens", "2-xsens"),
    Slot(3, "sensors", "ros1-imu", "3-imu.bag"),
    Slot(4, "kinesthetic", "ros1-joints", "4-joints.bag"),
    Slot(5, "kinesthetic", "ros2-joints", "5-joints"),
    Slot(6, "kinesthetic", "ros1-joints", "6-joints.bag"),
    Slot(7, "sensors", "ros2-imu", "7-heldback-imu", training=False),
)

FORMAT_TEXT = {
    "ros2-imu": "ROS 2 bag (MCAP storage, zstd chunks), one sensor_msgs/Imu topic per sensor "
                "(/imu/<segment>), 100 Hz",
    "ros1-imu": "ROS 1 bag (bz2 chunks), one sensor_msgs/Imu topic per sensor (/imu/<segment>), 100 Hz",
    "xsens": "Xsens MT Manager 2022 ASCII exports, one MT_<master>_<take>-000_<DeviceId>.txt per "
             "sensor: PacketCounter, SampleTimeFine, Quat_q0..q3 at 100 Hz",
    "ros1-joints": "ROS 1 bag (bz2 chunks), sensor_msgs/JointState on /joint_states, 1000 Hz",
    "ros2-joints": "ROS 2 bag (MCAP storage, zstd chunks), sensor_msgs/JointState on /joint_states, 1000 Hz",
}


def slot_rng(seed: int, gesture: Gesture, slot: Slot) -> np.random.Generator:
    """The random generator of one demonstration, independent of the others."""
    return np.random.default_rng([seed, gesture.number, slot.index])


def write_demonstration(folder: Path, gesture: Gesture, slot: Slot, seed: int, styles: bool = False) -> dict:
    """Simulate and write one demonstration; return its manifest entry.

    Parameters
    ----------
    folder : Path
        The gesture's folder (existing).
    gesture : Gesture
    slot : Slot
    seed : int
    styles : bool
        Draw the demonstration's variation as a style of its own
        (:func:`~gesturecli.sampledata.variation.draw_style`: tempo, amplitude, pauses, offsets)
        instead of a close repetition (:func:`~gesturecli.sampledata.variation.draw_variation`).

    Returns
    -------
    dict
        ``path`` (relative to the sample-data root), ``files``, ``gesture``,
        ``slot``, ``modality``, ``format``, ``training``, ``samples``,
        ``rate``, ``duration``, ``joints`` (kinesthetic) or ``sensors``.
    """
    rng = slot_rng(seed, gesture, slot)
    start_ns = SESSION_START_NS + (100 * gesture.number + 10 * slot.index) * 1_000_000_000
    target = folder / slot.name
    entry = {"path": f"{folder.name}/{slot.name}", "gesture": gesture.name, "slot": slot.index,
             "modality": slot.modality, "format": slot.fmt, "training": slot.training}
    draw = draw_style if styles else draw_variation
    if slot.modality == "sensors":
        variation = draw(rng)
        rec = sensor_recording(gesture, variation, rng)
        quat = rec.quat
        if slot.fmt == "xsens":
            take = f"{XSENS_MASTER}_{gesture.number:02d}{slot.index}-000"
            start = int(rng.integers(0, 60000))
            files = writers.write_xsens_exports(
                target, take, rec.time, quat, XSENS_DEVICE_IDS,
                packet_start=start, sample_time_start=int(rng.integers(10**6, 10**8)))
            entry["files"] = sorted(f"{folder.name}/{slot.name}/{p.name}" for p in files)
        else:
            writers.write_imu_bag(
                target, rec.time, quat, start_ns=start_ns,
                topics={s: f"/imu/{s}" for s in SEGMENTS}, frame_ids={s: f"{s}_imu" for s in SEGMENTS},
                noise_deg=NOISE_DEG, ros=1 if slot.fmt.startswith("ros1") else 2)
        entry.update(samples=int(rec.time.size), rate=SENSOR_RATE, sensors=list(SEGMENTS))
        time = rec.time
    else:
        variation = draw(rng, rest_before=(0.1, 0.2), rest_after=(0.1, 0.2))
        rec = kinesthetic_recording(gesture, variation)
        writers.write_joint_state_bag(target, rec.time, rec.position, rec.joint_names,
                                      start_ns=start_ns, ros=1 if slot.fmt.startswith("ros1") else 2)
        entry.update(samples=int(rec.time.size), rate=ENCODER_RATE, joints=list(rec.joint_names))
        time = rec.time
    entry["duration"] = round(float(time[-1] - time[0]), 3)
    entry["motion_duration"] = round(variation.duration, 3)
    if styles:
        entry["pause"] = round(variation.pause, 3)
    return entry


def xsens_skeleton_text() -> str:
    """The skeleton file that maps the sample Xsens DeviceIds to body segments."""
    lines = [
        "# Skeleton for the sample Xsens MT Manager exports: the default skeleton plus the",
        "# DeviceId of the MTw sensor on each segment. Use: gesturecli ingest ... --skeleton THIS_FILE",
        'name = "sample-xsens"',
        'extends = "default"',
        'description = "Default 8-sensor skeleton with the DeviceIds of the sample data\'s Xsens suit"',
        "",
        "[sensors]",
    ]
    lines += [f'{dev} = "{seg}"' for seg, dev in XSENS_DEVICE_IDS.items()]
    return "\n".join(lines) + "\n"


def readme_text(entries: list[dict], seed: int) -> str:
    """``README.md`` of a generated folder: what each file is and how it was made."""
    held_back = bool(entries) and not any(e["training"] for e in entries)
    out = _readme_intro(seed, held_back) + _readme_recordings() + _readme_formats(entries)
    out += ["", "## Files", "", "| file | modality | samples | duration (s) | recorded |",
            "|---|---|---|---|---|"]
    for e in entries:
        what = ", ".join(e["joints"]) if e["modality"] == "kinesthetic" else "8 sensors"
        out.append(f"| `{e['path']}` | {e['modality']} | {e['samples']} | {e['duration']:.2f} | {what} |")
    out += ["", "## Gestures", ""]
    numbers = sorted({get_gesture(e["gesture"]).number for e in entries})
    for number in numbers:
        g = get_gesture(number)
        out.append(f"{g.number}. **{g.title}** (`{g.folder}`): {g.description}.")
    return "\n".join(out) + "\n"


def _readme_intro(seed: int, held_back: bool) -> list[str]:
    """The README's title and first paragraph: the command that wrote the folder, what it holds."""
    command = f"gesturecli sample-data DIR --seed {seed}" + (" --held-back" if held_back else "")
    out = [
        "# Sample data: ten basketball officials' signals" + (" (held-back demonstrations)" if held_back else ""),
        "",
        "Simulated recordings of the experiment of Calinon & Billard (HRI 2007), sections 3.1-3.3,",
        f"written by `{command}`" + (" (`make sample-data` for `sample_data/`)" if not held_back else "")
        + ", which",
        "rewrites them byte for byte. Generator, gestures and formats: `docs/sample-data.md`.",
        "",
    ]
    if held_back:
        return out + [
            "One demonstration per gesture with the 8 motion sensors, not used for training: `make demo`",
            "classifies each among the ten final models to test recognition.",
        ]
    return out + [
        "Each gesture folder holds six demonstrations, in the order they are taught: 1-3 recorded",
        "with the 8 motion sensors, 4-6 by kinesthetic teaching. A seventh, held back from training",
        "to test recognition, is not stored here (to keep the folder small): `gesturecli sample-data",
        "DIR --held-back` writes it from the same seed (`make demo` does, under `out/heldback/`).",
    ]


def _readme_recordings() -> list[str]:
    """The README's description of the two modalities: rates, noise, mounting, what is recorded."""
    from gesturecli.sampledata.recording import NOISE_CORRELATION_TIME, NOISE_JITTER_DEG

    corr = KINESTHETIC_CORRECTION
    return [
        "The demonstrator stands still with the arms hanging for 0.4-0.5 s before each sensor",
        "recording (calibration), and every gesture starts and ends in that posture.",
        "",
        f"- Motion sensors: torso, head, upper arms, forearms and hands, {SENSOR_RATE:.0f} Hz; each sensor",
        f"  strapped with its own random mounting rotation; orientation error {NOISE_DEG} deg RMS (a drift",
        f"  with a {NOISE_CORRELATION_TIME:g} s correlation time plus {NOISE_JITTER_DEG} deg of jitter). The "
        "demonstrator faces the",
        "  world's x axis (east in Xsens' ENU frame), as the default skeleton's calibration assumes.",
        f"  The Xsens exports need `{XSENS_SKELETON}` (their DeviceId to segment table), one level up.",
        f"- Kinesthetic teaching: the encoders of the arm(s) the teacher moves, {ENCODER_RATE:.0f} Hz,",
        f"  quantised to {np.rad2deg(ENCODER_RESOLUTION):.4f} deg; no head, torso or hand joints (the robot",
        "  plays them). Joints move one after the other with sharper profiles, and the teacher makes",
        f"  the gesture {100 * (corr.amplitude - 1):.0f} % larger with the elbows bent {corr.elbow_deg:g} deg "
        "more than in the",
        "  sensor demonstrations.",
        "",
    ]


def _readme_formats(entries: list[dict]) -> list[str]:
    """The README's table of the slots present in ``entries``: modality, file name, format."""
    out = ["## Formats", "", "| slot | modality | file | format |", "|---|---|---|---|"]
    present = {e["slot"] for e in entries}
    for slot in SLOTS:
        if slot.index in present:
            role = "sensors, held back" if not slot.training else slot.modality
            out.append(f"| {slot.index} | {role} | `{slot.name}` | {FORMAT_TEXT[slot.fmt]} |")
    return out


def generate(out_dir: str | Path, seed: int = 0, gestures: Sequence[str | int] | None = None,
             held_back: bool = False, progress=None, styles: bool = False) -> list[dict]:
    """Write the sample data: one folder per gesture, ``manifest.json``, ``README.md``.

    Parameters
    ----------
    out_dir : str or Path
        Created if missing (its parent must exist). Existing demonstration
        files of the generated gestures are replaced; nothing else is removed.
    seed : int
    gestures : sequence of str or int, optional
        Gesture names or IDs; default all ten.
    held_back : bool
        Write the held-back demonstrations (slot 7) instead of the six
        training ones. They are not part of the committed ``sample_data/``
        (to keep it small); ``make demo`` writes them under ``out/``.
    progress : callable, optional
        ``progress(done, total, what)`` (:data:`gesturecli.defaults.ProgressCallback`) after each
        demonstration, ``what`` naming it.
    styles : bool
        Each demonstration in a style of its own (:func:`write_demonstration`).

    Returns
    -------
    list of dict
        The manifest entries (:func:`write_demonstration`).

    Raises
    ------
    DataError
        On an unknown gesture.
    OutputError
        When the folder cannot be created or written.
    """
    picked = {get_gesture(g).number for g in gestures} if gestures else None
    chosen = [g for g in GESTURES if picked is None or g.number in picked]
    from gesturecli.fileio import make_output_folder

    root = make_output_folder(out_dir)
    entries = []
    total = len(chosen) * sum(slot.training != held_back for slot in SLOTS)
    for g in chosen:
        folder = make_output_folder(root / g.folder)
        for slot in SLOTS:
            if slot.training == held_back:
                continue
            entries.append(write_demonstration(folder, g, slot, seed, styles))
            if progress is not None:
                progress(len(entries), total, f"{folder.name}/{slot.name}")
    manifest = {"generator": "gesturecli sample-data", "seed": seed, **({"styles": True} if styles else {}),
                "xsens_skeleton": XSENS_SKELETON, "demonstrations": entries}
    _write_text(root / "manifest.json", json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    _write_text(root / XSENS_SKELETON, xsens_skeleton_text())
    _write_text(root / "README.md", readme_text(entries, seed))
    return entries


def _write_text(path: Path, text: str) -> None:
    from gesturecli.fileio import atomic_path

    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
