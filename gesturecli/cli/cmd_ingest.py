"""The commands on recordings: ``ingest``, ``segment``, ``inspect``, ``plot``, ``skeleton``.

Options, help, calling the library, printing; heavy modules are imported inside the commands.
"""

from __future__ import annotations

import sys
from enum import Enum
from pathlib import Path
from typing import Annotated, Optional

import typer

from gesturecli import defaults as D
from gesturecli.cli.common import app, check_input, check_output, emit, note, summary
from gesturecli.errors import UsageError

# ----------------------------------------------------------------------------- ingest


def _ingest_formats() -> type[Enum]:
    """``ingest --format``'s choices: ``auto`` and the readers of :mod:`gesturecli.ingest.registry`
    (those registered before this module is imported; listing them imports no reader)."""
    from gesturecli.ingest import registry

    return Enum("IngestFormat", [(n.replace("-", "_"), n) for n in ("auto", *registry.names())], type=str)


IngestFormat = _ingest_formats()


class Modality(str, Enum):
    sensors = "sensors"
    kinesthetic = "kinesthetic"
    other = "other"


@app.command(
    "ingest",
    short_help=summary("ingest"),
    epilog=(
        "Examples: gesturecli ingest recordings/wave-1/ -o wave-1.h5 --skeleton lab.toml --gesture wave\n\n"
        "gesturecli ingest wave.bag -o wave.h5 --map /imu/chest=torso --trim-still\n\n"
        "gesturecli ingest joints.bag -o wave-k1.h5 --modality kinesthetic\n\n"
        "Formats, accepted columns and topics: docs/ingest.md; skeleton files: docs/skeleton.md."
    ),
)
def ingest_command(
    inputs: Annotated[list[Path], typer.Argument(
        metavar="INPUT...", help="Recordings: MT Manager exports (one file per sensor), .mvnx, ROS bags "
        "(.bag file or ROS 2 folder), CSV; a folder means every file in it.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Demonstration to write (.h5 or .csv).")],
    skeleton: Annotated[Optional[str], typer.Option(
        help="Skeleton: shipped name (default, mvn, bvh, leg, opensim-body, opensim-lower) or TOML file "
             "mapping sensors to segments and joints. Without it: bvh for .bvh files, for .mvnx the one "
             "whose arm frames fit the file's (mvn or default), else default.")] = None,
    fmt: Annotated[IngestFormat, typer.Option("--format", help="Force the reader.")] = IngestFormat.auto,
    gesture: Annotated[str, typer.Option(help="Gesture label stored in the demonstration.")] = "",
    modality: Annotated[Optional[Modality], typer.Option(
        help="Default: sensors for orientations, kinesthetic for joint logs.")] = None,
    steps: Annotated[int, typer.Option(help="Resample to T points; 0 keeps the native rate.")] = D.DEFAULT_STEPS,
    calibration: Annotated[Optional[list[str]], typer.Option(
        metavar="MODE|FILE", help="file (the recording's own frames: default for MVNX), first-frames "
        "(default otherwise), tpose or npose (MVNX frames), or recording(s) of the neutral pose.")] = None,
    calibration_frames: Annotated[Optional[int], typer.Option(
        "--calibration-frames", help="Leading frames taken as the neutral pose (default 10); 0: no "
        "re-zeroing.")] = None,
    heading: Annotated[Optional[str], typer.Option(
        metavar="auto|hinge|world|SEGMENT:AXIS", help="Which way the demonstrator faced: estimated from "
        "the hinge joints (auto, the skeleton's default), the world's x axis, or a sensor axis.")] = None,
    clock: Annotated[str, typer.Option(
        metavar="auto|header|record", help="Bags: header stamps (auto: record time where they are "
        "zero) or the bag's record time.")] = "auto",
    allow_constant: Annotated[bool, typer.Option(
        "--allow-constant",
        help="Accept orientation streams that never change, and joint logs in which no joint moves.")] = False,
    trim_still: Annotated[bool, typer.Option(
        "--trim-still/--no-trim-still", help="Drop still frames at both ends.")] = False,
    max_gap: Annotated[float, typer.Option(
        "--max-gap", help="Longest gap (s) bridged by interpolation; longer gaps are refused.")] = 0.25,
    rate: Annotated[Optional[float], typer.Option(
        help="MT Manager update rate (Hz) when the files' headers do not give it (default 100); bags: "
        "messages evenly spaced at this rate, their stamps ignored.")] = None,
    mapping: Annotated[Optional[list[str]], typer.Option(
        "--map", metavar="ID=SEGMENT", help="Map a sensor id, topic, frame_id or column prefix to a "
        "segment (repeatable).")] = None,
    rename: Annotated[Optional[list[str]], typer.Option(
        "--rename", metavar="OLD=NEW", help="Rename a logged joint (repeatable); without any, a joint log "
        "keeps its own names unless they are robot joints.")] = None,
    joint_map: Annotated[Optional[Path], typer.Option(
        "--joint-map", metavar="FILE", help="TOML renaming logged joints ([joints] old = \"new\", "
        "see docs/ingest.md).")] = None,
    sensor_map: Annotated[Optional[Path], typer.Option(
        "--sensor-map", metavar="FILE", help="Sensor id -> segment map: OpenSense XML (trial prefix, "
        "ExperimentalSensor) or TOML [sensors] table.")] = None,
    topic: Annotated[Optional[list[str]], typer.Option(
        "--topic", metavar="TOPIC", help="Read only this bag topic (repeatable); see gesturecli inspect.")] = None,
    jobs: Annotated[Optional[int], typer.Option(
        "--jobs", metavar="N", help="Read up to N input files at once, each in its own "
        "process (default: the number of cores); the result is the same as with --jobs 1.")] = None,
    start: Annotated[Optional[float], typer.Option(
        "--start", metavar="S", help="Keep the recording from S seconds after its start (negative: "
        "before its end), before resampling; see gesturecli inspect for the duration.")] = None,
    end: Annotated[Optional[float], typer.Option(
        "--end", metavar="E", help="Keep the recording up to E seconds after its start (negative: "
        "before its end).")] = None,
    robot: Annotated[Optional[str], typer.Option(
        "--robot", metavar="URDF", help="Retarget to this robot's joints (a URDF file or a robot of "
        "PyBullet's data; the skeleton's [retarget.robots.NAME] says which links follow which "
        "segments); default the shipped HOAP-3-like robot.")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No summary or progress bar.")] = False,
) -> None:
    """Turn sensor orientation logs or robot joint recordings into a demonstration (paper 3.1)."""
    from gesturecli import parallel, storage
    from gesturecli.ingest import pipeline

    check_output(output, *inputs, *(calibration or []),
                  Path(skeleton) if skeleton and Path(skeleton).is_file() else None)
    pairs = {}
    for item in mapping or []:
        key, sep, seg = item.rpartition("=")
        if not sep or not key or not seg:
            raise UsageError(f"--map {item!r}: expected ID=SEGMENT")
        pairs[key] = seg
    from gesturecli.ingest.jointnames import joint_rename, parse_renames

    joint_names = joint_rename(parse_renames(rename or []), joint_map)
    from gesturecli import display

    bar = display.Progress(quiet, label="reading messages", remaining=True)
    modes = [c for c in calibration or [] if c in pipeline.CALIBRATION_MODES]
    if len(modes) > 1 or (modes and len(calibration) > 1):
        raise UsageError("--calibration takes one mode (file, first-frames, tpose, npose) or recording files")
    for c in calibration or []:
        if c not in modes:  # a recording (a file, or a bag or export folder): read later, checked now
            check_input(Path(c), "--calibration recording", folder_ok=True)
    options = pipeline.IngestOptions(
        skeleton=skeleton, fmt=fmt.value, gesture=gesture, modality=modality.value if modality else None,
        steps=steps, calibration=None if modes or not calibration else [Path(c) for c in calibration],
        calibration_mode=modes[0] if modes else "auto", calibration_frames=calibration_frames,
        heading=heading, clock=clock, allow_constant=allow_constant,
        trim_still=trim_still, max_gap=max_gap, rate=rate, mapping=pairs, progress=bar.report,
        rename=joint_names, topics=topic or None, sensor_map=sensor_map,
        jobs=parallel.available_cores() if jobs is None else jobs, start=start, end=end, robot=robot,
    )
    try:
        result = pipeline.ingest(inputs, options)
    finally:
        bar.close()
    demo = result.demonstration
    storage.write_demonstration(demo, output)
    note(
        f"wrote {output}: {demo.modality}, {demo.n_samples} points x {demo.n_joints} joints "
        f"({int(demo.recorded.sum())} recorded), {demo.duration:.2f} s, from {result.n_inputs} input(s) "
        f"({result.reader}, {result.native_samples} frames at {result.native_rate:.4g} Hz); "
        f"calibration: {result.calibration}; heading: {result.heading}"
        + (f"; kept {demo.metadata['cropped_s']} s" if demo.metadata.get("cropped_s", "none") != "none" else "")
        + (f"; gaps bridged: {len(result.gaps)} (longest {max(g.duration for g in result.gaps):.3g} s)"
           if result.gaps else "")
        + (f"; {result.retarget}" if result.retarget else ""),
        quiet,
    )


# ----------------------------------------------------------------------------- segment


class SegmentMethod(str, Enum):
    auto = "auto"
    rest = "rest"
    periodic = "periodic"
    example = "example"


@app.command(
    "segment",
    short_help=summary("segment"),
    epilog=(
        "Examples: gesturecli segment take.h5 -o reps/\n\n"
        "gesturecli segment walk.h5 -o strides/ --method periodic\n\n"
        "gesturecli segment stream.h5 -o picks/ --example pick.h5\n\n"
        "Methods, confidence and figures: docs/cli.md#segment."
    ),
)
def segment_command(
    take_path: Annotated[Path, typer.Argument(metavar="TAKE", help="Demonstration holding several "
                                              "repetitions (.h5 or .csv; ingest it with --steps 0).")],
    output: Annotated[Path, typer.Option("-o", "--output", metavar="DIR", help="Folder the repetitions "
                                         "are written to, NAME-01.h5, NAME-02.h5, ... in time order.")],
    method: Annotated[SegmentMethod, typer.Option(help="rest (rest to rest), periodic (cycles), example "
                                                  "(like --example), or auto.")] = SegmentMethod.auto,
    example: Annotated[Optional[Path], typer.Option(
        "--example", metavar="MODEL.h5|DEMO", help="A model or a demonstration of the gesture to find "
        "(subsequence DTW).")] = None,
    rest_speed: Annotated[Optional[float], typer.Option(
        "--rest-speed", metavar="RAD_S", help="Joint speed below which the performer rests (rad/s; "
        "default 3x the take's stillest speed, within 2-10 % of its typical speed).")] = None,
    rest_time: Annotated[float, typer.Option("--rest-time", metavar="S", help="Shortest rest between "
                                             "repetitions (s).")] = 0.2,
    min_duration: Annotated[float, typer.Option("--min-duration", metavar="S", help="Shortest repetition "
                                                "or cycle (s).")] = 0.3,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON for scripts.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No table on success (--json still prints).")] = False,
) -> None:
    """Cut a take into its repetitions: rest to rest, periodic cycles, or by example."""
    from gesturecli import display, fileio, segmentation, storage

    check_output(output, take_path, example, folder=True)
    take = storage.read_demonstration(take_path)
    time, angles, joints = segmentation.take_arrays(take)
    ex = None
    if example is not None:
        ref = (storage.read_model(example) if storage.hdf5_format(example) == storage.MODEL_FORMAT
               else storage.read_demonstration(example))
        *ex, columns = segmentation.example_arrays(ref, joints)
        angles = angles[:, columns]  # the joints both have
    seg = segmentation.segment(time, angles, method.value, example=ex, rest_speed=rest_speed,
                               rest_time=rest_time, min_duration=min_duration)
    suffix = take_path.suffix if take_path.suffix.lower() in storage.DEMO_SUFFIXES else ".h5"
    width = max(2, len(str(len(seg.repetitions))))
    files = [output / f"{fileio.safe_name(take_path.stem)}-{i:0{width}d}{suffix}"
             for i in range(1, len(seg.repetitions) + 1)]
    if output.is_dir():  # a repetition must not replace the take or the example
        for path in files:
            check_output(path, take_path, example)
    fileio.make_output_folder(output)
    for demo, path in zip(segmentation.repetitions_as_demonstrations(take, seg), files):
        storage.write_demonstration(demo, path)
    summary = display.segmentation_summary(str(take_path), seg, time, [str(f) for f in files])
    if as_json:
        emit(display.to_json(summary))
    elif not quiet:
        display.print_segmentation(summary)
    note(f"wrote {len(files)} demonstration(s) to {output}", quiet)


@app.command(
    "inspect",
    short_help=summary("inspect"),
    epilog="Examples: gesturecli inspect take.bag; gesturecli inspect recordings/ --json | jq '.[0].topics'",
)
def inspect_command(
    inputs: Annotated[list[Path], typer.Argument(
        metavar="FILE...", help="Recordings (bags, exports); a folder means every file in it.")],
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON for scripts.")] = False,
) -> None:
    """Show what recordings hold before ingesting them: bag topics, or an export's streams."""
    from gesturecli import display
    from gesturecli.ingest.inspect import inspect_file
    from gesturecli.ingest.pipeline import expand_inputs

    reports = [inspect_file(path) for path, _ in expand_inputs(inputs)]
    if as_json:
        emit(display.to_json(reports))
    else:
        display.print_blocks([t for r in reports for t in display.inspect_tables(r)])


@app.command(
    "plot",
    short_help=summary("plot"),
    epilog="Examples: gesturecli plot take.h5 -o take.png; "
           "gesturecli plot wave-*.h5 --model wave.h5 --joints r_elbow_flexion,r_shoulder_pitch -o wave.svg",
)
def plot_command(
    demos: Annotated[list[Path], typer.Argument(metavar="DEMO...", help="Demonstration files (.h5 or .csv).")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Figure to write (.png, .svg or .pdf).")],
    joints: Annotated[Optional[str], typer.Option(
        metavar="A,B,...", help="Joints to draw, one panel each (default: every recorded joint).")] = None,
    model_path: Annotated[Optional[Path], typer.Option(
        "--model", help="Also draw this model's GMR mean and its 95% band (eq. 4-6).")] = None,
    title: Annotated[Optional[str], typer.Option(help="Figure title (default: the files).")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Print nothing on success.")] = False,
) -> None:
    """Draw the joint angles of demonstrations over time, in degrees, one panel per joint."""
    from gesturecli import plots, storage

    plots.figure_format(output)
    check_output(output, *demos, model_path)
    loaded = [storage.read_demonstration(p, fingerprint=False) for p in demos]
    trajectory = None
    if model_path is not None:
        from gesturecli.model import reproduce

        trajectory = reproduce(storage.read_model(model_path))
    selected = [j.strip() for j in joints.split(",") if j.strip()] if joints else None
    default = ", ".join(p.name for p in demos[:3]) + (" ..." if len(demos) > 3 else "")
    plots.plot_joint_angles(loaded, output, selected, labels=[p.name for p in demos], trajectory=trajectory,
                            title=title if title is not None else default
                            + (f" with {model_path.name}'s GMR" if model_path else ""))
    note(f"wrote {output}", quiet)


@app.command(
    "skeleton",
    short_help=summary("skeleton"),
    epilog="Examples: gesturecli skeleton; gesturecli skeleton mvn; gesturecli skeleton default --toml > lab.toml",
)
def skeleton_command(
    name: Annotated[str, typer.Argument(metavar="[NAME|FILE]", help="Shipped skeleton or TOML file.")] = "default",
    toml: Annotated[bool, typer.Option("--toml", help="Print the TOML text (a starting point to edit).")] = False,
) -> None:
    """Show a skeleton: segments, sensor mapping and how each joint becomes robot joint angles."""
    from gesturecli.ingest import skeleton as sk

    skel = sk.load_skeleton(name)
    if toml:
        sys.stdout.write(Path(skel.source).read_text(encoding="utf-8"))
        return
    from gesturecli import display

    for line in display.skeleton_lines(skel):
        typer.echo(line)

