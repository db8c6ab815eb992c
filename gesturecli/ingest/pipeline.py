"""Ingest: recordings -> :class:`~gesturecli.demonstration.Demonstration` (paper 3.1).

:func:`ingest` chains the steps, each a function of its own module (:mod:`.inputs` reads,
:mod:`.mapping` maps, :mod:`.orientations` and :mod:`.jointlogs` make the joint angles,
:mod:`.finish` crops, trims and resamples; their names are importable from here too):

1. the readers of :mod:`.registry` (:func:`detect_format` finds each input's)
   turn each input into orientation
   streams (MT Manager, MVNX, ROS ``sensor_msgs/Imu`` and poses, Xsens DOT,
   APDM, BVH, orientation CSV) or joint streams (ROS
   ``sensor_msgs/JointState``, joint CSV, named by :mod:`.jointnames`);
2. :func:`map_streams` assigns orientation streams to the skeleton's
   segments; the streams are cleaned and aligned on one clock
   (:func:`~.joint_angles.align_streams`);
3. calibration: the file's own segment frames (MVNX), or the neutral pose
   (first frames, a calibration recording, an MVNX ``tpose``/``npose`` frame)
   cancels the sensors' mounting offsets; the heading (which way the
   demonstrator faced) is estimated from the hinge joints
   (:func:`~.joint_angles.heading_from_hinges`) unless the skeleton or
   ``--heading`` says otherwise;
4. joint angles (``R12 = R01^T R02``, optionally in functional hinge frames,
   Cardan split, unwrap), gimbal-lock warning;
5. optional trimming of still frames, resampling to ``steps`` points.

Kinesthetic logs skip 2-4: the encoders' angles are renamed, aligned, and
the joints not in the log are marked unrecorded. Warnings go through
:mod:`warnings` (the CLI prints them as ``warning: ...``).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from gesturecli.errors import GestureError, InputError
from gesturecli.ingest import registry
from gesturecli.ingest.finish import check_clocks  # noqa: F401 - re-exported
from gesturecli.ingest.inputs import (  # noqa: F401 - re-exported: pipeline was their home
    detect_format,
    expand_inputs,
    input_formats,
    last_joint_positions,
    read_input,
    read_inputs,
)
from gesturecli.ingest.jointlogs import ingest_joints
from gesturecli.ingest.mapping import map_streams, segment_streams, with_mapping  # noqa: F401 - re-exported
from gesturecli.ingest.options import (  # noqa: F401 - re-exported
    CALIBRATION_MODES,
    CALIBRATION_SPREAD,
    CLOCKS,
    CONSTANT_SPAN,
    CONSTANT_SPREAD,
    DEFAULT_CALIBRATION_FRAMES,
    INGEST_LIMITS,
    MAX_PLAUSIBLE_RATE,
    RATE_TOLERANCE,
    REST_CALIBRATION,
    IngestOptions,
    IngestResult,
    Progress,
    stream_capacity,
)
from gesturecli.ingest.orientations import (  # noqa: F401 - re-exported
    calibration_mode,
    file_frames,
    find_heading,
    ingest_orientations,
)
from gesturecli.ingest.skeleton import Skeleton, load_skeleton, with_heading
from gesturecli.ingest.streams import JointStream


def ingest(inputs: Sequence[str | Path], options: IngestOptions | None = None, **kwargs) -> IngestResult:
    """Turn recordings into one demonstration.

    Parameters
    ----------
    inputs : sequence of str or Path
        Files or folders (a folder means every file in it, a ROS 2 bag
        folder is one input). MT Manager exports are one file per sensor,
        so several files make one demonstration.
    options : IngestOptions, optional
    **kwargs
        Overrides of :class:`IngestOptions` fields.

    Returns
    -------
    IngestResult

    Raises
    ------
    InputError, DataError
        With a message naming the file and the place.
    """
    opts = replace(options or IngestOptions(), **kwargs)
    if not inputs:
        raise InputError("no input given")
    skel, sensor_map, folder_maps = _skeleton_and_map(inputs, opts)
    skel = with_heading(with_mapping(skel, opts.mapping), opts.heading)
    formats = input_formats(inputs, opts.fmt, skip=folder_maps)
    if sensor_map is not None:
        from gesturecli.ingest import opensense

        formats = opensense.select_trial(formats, sensor_map.trial_prefix)
    capacity = (opts.capacity or stream_capacity(opts.steps)) if opts.steps else None
    try:
        streams = read_inputs(formats, modality=opts.modality, rate=opts.rate, skeleton=skel,
                              progress=opts.progress, capacity=capacity, topics=opts.topics,
                              clock=opts.clock, jobs=opts.jobs)
        if opts.topics and not any(registry.get(fmt).topics for _, fmt in formats):
            warnings.warn("--topic applies to ROS bags only; no input is a bag", stacklevel=2)
        if streams and isinstance(streams[0], JointStream):
            if opts.calibration or opts.calibration_mode != "auto" or opts.calibration_frames is not None:
                warnings.warn("--calibration and --calibration-frames apply to orientation recordings; the inputs "
                              "are joint logs (the robot's encoder angles, not re-zeroed), ignored", stacklevel=2)
            return ingest_joints(streams, formats, skel, opts)
        if opts.rename:
            warnings.warn(f"{opts.rename.source}: renaming applies to joint logs; the inputs are orientation "
                          "recordings, ignored", stacklevel=2)
        segments = segment_streams(streams, skel)
        streams.clear()  # the streams are the segments' now; ingest_orientations lets go of them
        return ingest_orientations(segments, formats, skel, opts)
    except GestureError as exc:
        raise _naming_inputs(exc, inputs, [path for path, _ in formats]) from exc


def _skeleton_and_map(inputs, opts: IngestOptions) -> tuple[Skeleton, object, set]:
    """The skeleton with the sensor map's entries, the map (or None) and the maps found in the input
    folders (skipped as inputs).

    The map is ``--sensor-map``, else the one OpenSense sensor map an input folder holds
    (:func:`~.opensense.maps_in_folders`). Without ``--skeleton``, a map naming OpenSim
    lower-body bodies chooses the OpenSim skeleton (:func:`~.opensense.skeleton_for`).

    Raises
    ------
    InputError
        Input folders holding more than one sensor map and no ``--sensor-map``.
    """
    from gesturecli.ingest import opensense

    folder_maps = opensense.maps_in_folders(inputs)
    path = opts.sensor_map
    if path is None and len(folder_maps) > 1:
        raise InputError(f"the input folders hold {len(folder_maps)} sensor maps "
                         f"({', '.join(str(p) for p in folder_maps[:4])}); choose one with --sensor-map")
    if path is None and folder_maps:
        path = folder_maps[0]
    sensor_map = opensense.read_sensor_map(path) if path is not None else None
    skel = opts.skeleton if isinstance(opts.skeleton, Skeleton) else None
    if skel is None and opts.skeleton is None and sensor_map is not None:
        skel = opensense.skeleton_for(sensor_map)
    skel = skel or load_skeleton(_default_skeleton(inputs, opts))
    if sensor_map is not None:  # OpenSense XML or TOML [sensors]; --map entries win over it
        skel = with_mapping(skel, opensense.sensor_mapping(sensor_map, skel))
    return skel, sensor_map, set(folder_maps)


def _default_skeleton(inputs: Sequence[str | Path], opts: IngestOptions):
    """The skeleton asked for, or the reader's own (``bvh`` for BVH files, the one fitting the
    first file's segment frames for MVNX) when ``--format`` names it or every input file (those of
    an input folder too) has one of its extensions (else None: the default)."""
    if opts.skeleton is not None:
        return opts.skeleton
    paths = _input_files(inputs)
    found = registry.get(opts.fmt) if opts.fmt != "auto" else next(
        (r for r in registry.readers()
         if r.skeleton and paths and all(p.suffix.lower() in r.extensions for p in paths)), None)
    if found is None or not callable(found.skeleton):
        return found.skeleton if found is not None else None
    first = next((p for p in paths if p.is_file()), None)
    return found.skeleton(first) if first is not None else None


def _input_files(inputs: Sequence[str | Path]) -> list[Path]:
    """The inputs with each folder (not a ROS 2 bag) replaced by its files; nothing checked (reading
    does that)."""
    from gesturecli.ingest.sniff import is_rosbag

    out: list[Path] = []
    for p in map(Path, inputs):
        if p.is_dir() and not is_rosbag(p):
            out.extend(sorted(f for f in p.iterdir() if f.is_file() and not f.name.startswith(".")))
        else:
            out.append(p)
    return out


def _naming_inputs(exc: GestureError, inputs: Sequence[str | Path], paths: Sequence[Path]) -> GestureError:
    """``exc``, or the same kind of error with the inputs in front when its message names none of them.

    Every error about the data of a file names that file: a reader's message usually does, the
    later steps' (calibration, heading, joint angles) and some of the bag library's do not.
    """
    msg = str(exc)
    if any(str(p) in msg for p in [*inputs, *paths]):
        return exc
    names = [str(p) for p in inputs]
    where = names[0] if len(names) == 1 else f"{names[0]} (and {len(names) - 1} more inputs)"
    return type(exc)(f"{where}: {msg}")
