"""The commands on robots: ``reproduce``, ``render``, ``robot``.

Options, help, calling the library, printing; heavy modules are imported inside the commands.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated, Optional

import typer

from gesturecli.cli.common import CovarianceKind, Ros2Storage, app, check_output, emit, note, option_group, summary

# ----------------------------------------------------------------------------- reproduce


# reproduce's and render's options for a reproduction the robot can run (docs/cli.md#a-reproduction-the-robot-can-run)
_StartOption = Annotated[Optional[str], typer.Option(
    "--start", metavar="POSTURE", help="Begin exactly at this posture and rejoin the gesture: NAME=VALUE,... "
    "(rad, or 30deg), a CSV of one row, or a JointState bag (its last sample).")]
_ViaOption = Annotated[Optional[list[str]], typer.Option(
    "--via", metavar="T:POSTURE", help="Pass through a posture at T seconds (1.5s) or a share of the duration "
    "(50%); repeatable.")]
_GoalOption = Annotated[Optional[str], typer.Option("--goal", metavar="POSTURE", help="End at this posture.")]
_ToleranceOption = Annotated[str, typer.Option(
    "--tolerance", metavar="ANGLE", help="Largest miss of --via and --goal (rad, or 0.5deg); 0: exact.")]
_AtRestOption = Annotated[bool, typer.Option(
    "--at-rest", help="Start and end with every joint still (zero velocity), as a robot at rest does.")]
_RejoinOption = Annotated[Optional[float], typer.Option(
    "--rejoin", metavar="SECONDS", help="Time over which a constraint's offset fades to 5% (default: the "
    "model's components' time spread).")]
_DurationOption = Annotated[Optional[float], typer.Option(
    "--duration", metavar="SECONDS", help="Play the gesture in this time (default: the model's mean duration).")]
_SpeedOption = Annotated[Optional[float], typer.Option(
    "--speed", metavar="FACTOR", help="Play the gesture this many times faster than learned.")]
_RetimeOption = Annotated[bool, typer.Option(
    "--retime/--no-retime", help="Slow the trajectory down until no joint exceeds its velocity and "
    "acceleration limits, or only report the joints that do.")]
_LimitsOption = Annotated[Optional[Path], typer.Option(
    "--limits", metavar="PROFILE", help="Robot profile TOML: [velocity] (rad/s) and [acceleration] (rad/s^2) "
    "limits by joint.")]
_MaxAccelerationOption = Annotated[Optional[str], typer.Option(
    "--max-acceleration", metavar="LIMIT", help="Acceleration limit, rad/s^2: one VALUE for every joint or "
    "NAME=VALUE,...")]


#: The options above, declared once for both commands (``ready_given`` in their signatures).
_READY_OPTIONS = {
    "start": (_StartOption, None), "via": (_ViaOption, None), "goal": (_GoalOption, None),
    "tolerance": (_ToleranceOption, "0"), "at_rest": (_AtRestOption, False), "rejoin": (_RejoinOption, None),
    "duration": (_DurationOption, None), "speed": (_SpeedOption, None), "retime": (_RetimeOption, True),
    "limits": (_LimitsOption, None), "max_acceleration": (_MaxAccelerationOption, None),
}
ready_option_group = option_group("ready_given", _READY_OPTIONS)


def _ready_options(robot: Optional[Path], joint_map: Optional[Path], **given):
    """The options of a reproduction for the robot (:class:`gesturecli.robot.ready.ReadyOptions`)."""
    from gesturecli.robot import postures, ready

    return ready.ReadyOptions(
        start=given["start"], vias=tuple(given["via"] or ()), goal=given["goal"],
        tolerance=postures.parse_angle(given["tolerance"], "--tolerance"), at_rest=given["at_rest"],
        rejoin=given["rejoin"], duration=given["duration"], speed=given["speed"], retime=given["retime"],
        robot=robot, joint_map=joint_map, profile=given["limits"], max_acceleration=given["max_acceleration"],
        recording=_last_joint_positions)


def _last_joint_positions(path: Path, option: str) -> list[tuple[str, float]]:
    """A joint recording's last sample for a posture option (the reader, imported when needed)."""
    from gesturecli.ingest.pipeline import last_joint_positions

    return last_joint_positions(path, option)


def _posture_files(start: Optional[str], via: Optional[list[str]], goal: Optional[str]) -> list[Path]:
    """The files among the postures given (inputs an output must not replace)."""
    return [Path(p) for p in (start, goal, *(v.partition(":")[2] for v in via or ())) if p and "=" not in p]


@app.command(
    short_help=summary("reproduce"),
    epilog=(
        "Examples: gesturecli reproduce wave.h5 -o wave-traj.csv --covariance exact\n\n"
        "gesturecli reproduce arm.h5 -o arm.bag --robot kuka_iiwa/model.urdf --joint-map arm.toml\n\n"
        "gesturecli reproduce arm.h5 -o arm-ros2/ --ros2-storage sqlite3"
    ),
)
@ready_option_group
def reproduce(
    model_path: Annotated[Path, typer.Argument(metavar="MODEL", help="Model file (.h5).")],
    output_arg: Annotated[str, typer.Option(
        "-o", "--output", metavar="PATH",
        help="Trajectory to write: .csv, .h5, a ROS 1 .bag, or a folder/ for a ROS 2 bag.")],
    steps: Annotated[Optional[int], typer.Option(help="Output points (default: the model's T).")] = None,
    covariance: Annotated[CovarianceKind, typer.Option(
        help="'paper': sum of beta_k^2 Sigma_k; 'exact': the mixture's covariance.")] = CovarianceKind.paper,
    robot: Annotated[Optional[Path], typer.Option(
        "--robot", metavar="URDF", help="Report the joints beyond this robot's limits: a URDF file "
        "or a robot of PyBullet's data (kuka_iiwa/model.urdf).")] = None,
    joint_map: Annotated[Optional[Path], typer.Option(
        "--joint-map", help="TOML file renaming the model's joints to the robot's (docs/robot.md).")] = None,
    ros2_storage_opt: Annotated[Optional[Ros2Storage], typer.Option(
        "--ros2-storage", help="Storage of a ROS 2 bag folder (default mcap when -o ends with /).")] = None,
    ready_given: Optional[dict] = None,  # _READY_OPTIONS, in a dict (ready_option_group)
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Print nothing on success.")] = False,
) -> None:
    """Reproduce the gesture by GMR: time, joint angles and their standard deviations."""
    from gesturecli import fileio, storage
    from gesturecli.robot import ready

    output = Path(output_arg)
    ros2_storage = ros2_storage_opt.value if ros2_storage_opt is not None else None
    bag = None
    if output_arg.endswith(("/", os.sep)) or output.suffix.lower() == ".bag" or ros2_storage is not None:
        from gesturecli import rosout

        bag = rosout.bag_kind(output_arg, ros2_storage)
        if bag is not None:
            rosout.check_bag_output(output, bag)
    given = ready_given
    check_output(output, model_path, given["limits"], *_posture_files(given["start"], given["via"], given["goal"]),
                  text=bag is None and output.suffix.lower() not in storage.HDF5_SUFFIXES, folder=bag == "ros2")
    model = storage.read_model(model_path)
    n = steps or model.steps
    constrained = bool(given["start"] or given["via"] or given["goal"] or given["at_rest"])
    need = ready.reproduction_bytes(model, n, constrained)
    if bag is None and output.suffix.lower() in storage.HDF5_SUFFIXES:  # a file of one set of covariances,
        need += storage.image_bytes(ready.reproduction_bytes(model, n, False) // 3)  # built in memory if small
    fileio.check_memory(need, f"--steps {n} with {len(model.joint_names)} joints", "use fewer --steps")
    options = _ready_options(robot, joint_map, **given)
    result = ready.reproduce_for_robot(model, options, steps=steps, covariance=covariance.value)
    traj = result.trajectory
    _report_ready(result, quiet)
    if robot is not None or joint_map is not None:
        from gesturecli.robot import render as rr
        from gesturecli.robot.motion import Motion

        motion = Motion(traj.time, traj.joint_names, traj.angles, str(model_path), "model",
                        model.gesture or model_path.stem)
        played = rr.check_on_robot(motion, robot, joint_map)
        _report_played([played], quiet)
        if not played.clamped:
            note(f"{played.label}: every joint the robot plays stays within its limits", quiet)
    if bag is not None:
        _write_reproduction_bag(traj, output, bag, ros2_storage, quiet)
        return
    storage.write_trajectory(traj, output)
    where = "standard output" if str(output) == "-" else output
    note(f"wrote {where}: {traj.time.shape[0]} points x {len(traj.joint_names)} joints, "
          f"{traj.time[-1]:.2f} s", quiet)


def _write_reproduction_bag(traj, output: Path, bag: str, ros2_storage: Optional[str], quiet: bool) -> None:
    """Write ``reproduce``'s trajectory as a ROS 1 bag or ROS 2 bag folder and say so."""
    from gesturecli import rosout

    written = rosout.write_bag(
        rosout.BagTrajectory(traj.time, traj.joint_names, traj.angles, traj.velocities, traj.accelerations),
        output, bag, storage=ros2_storage or "mcap")
    what = "ROS 1 bag" if bag == "ros1" else f"ROS 2 bag, {ros2_storage or 'mcap'}"
    note(f"wrote {written} ({what}): {rosout.TRAJECTORY_TOPIC} (1 JointTrajectory of "
          f"{traj.time.shape[0]} points) and {rosout.STATES_TOPIC} ({traj.time.shape[0]} JointState "
          f"at {(traj.time.shape[0] - 1) / traj.time[-1]:.4g} Hz), {len(traj.joint_names)} joints, "
          f"{traj.time[-1]:.2f} s", quiet)


def _report_ready(result, quiet: bool) -> None:
    """Print the constraints' residuals, the start's rejoin, the timing and each joint's peak rates."""
    import math

    for c in result.constraints:
        bound = f"tolerance {c.tolerance:.3g} rad" if c.tolerance else "exact"
        note(f"{c.label} ({c.source}) at {c.time:.3f} s as written: residual {c.residual:.3g} rad ({bound})", quiet)
    if result.start_offset is not None:
        note(f"start: offset {result.start_offset:.4g} rad ({math.degrees(result.start_offset):.3g} deg) from "
              f"the learned start, back on the gesture (within 5%) after {result.rejoin:.3f} s", quiet)
    if not result.limited:
        return
    slower = result.duration / result.requested_duration
    note(f"duration {result.duration:.3f} s (asked {result.requested_duration:.3f} s"
          + (f", slowed {slower:.4g}x to stay within the limits)" if slower > 1 + 1e-12 else ")"), quiet)
    for r, b in zip(result.rates, result.before):
        note(f"  {r.name}: peak {r.peak_velocity:.4g} rad/s of {r.velocity_limit:.4g} "
              f"({100 * r.velocity_ratio:.1f}%, asked {100 * b.velocity_ratio:.1f}%), "
              f"{r.peak_acceleration:.4g} rad/s^2 of {r.acceleration_limit:.4g} "
              f"({100 * r.acceleration_ratio:.1f}%, asked {100 * b.acceleration_ratio:.1f}%)", quiet)
    for r in result.violations:
        note(f"warning: {r.name} exceeds its limits (--no-retime): {100 * r.velocity_ratio:.1f}% of its "
              f"velocity limit, {100 * r.acceleration_ratio:.1f}% of its acceleration limit")


# ----------------------------------------------------------------------------- render


def _parse_size(text: str) -> tuple[int, int]:
    from gesturecli.errors import UsageError

    w, sep, h = text.lower().partition("x")
    if not sep or not w.strip().isdigit() or not h.strip().isdigit():
        raise UsageError(f"--size must be WIDTHxHEIGHT in pixels, e.g. 320x240, got {text!r}")
    if not (16 <= int(w) <= 4096 and 16 <= int(h) <= 4096):
        raise UsageError(f"--size must be between 16x16 and 4096x4096, got {text}")
    return int(w), int(h)


def _parse_up(text: str) -> tuple[float, float, float]:
    """``render --up``: a signed axis name."""
    from gesturecli.errors import UsageError
    from gesturecli.robot.simulation import UP_AXES

    axis = UP_AXES.get(text.strip().lower()) or UP_AXES.get("+" + text.strip().lower())
    if axis is None:
        raise UsageError(f"--up must be one of {', '.join(UP_AXES)}, got {text!r}")
    return axis


def _report_played(motions, quiet: bool) -> None:
    """Warn about what the robot could not play as given (clamped, ignored, zero-filled joints)."""
    import math

    for m in motions:
        if m.undriven:
            note(f"note: {m.label}: robot joints not in the input stay at zero: {', '.join(m.undriven)}",
                  quiet)
        if m.clamped:
            parts = ", ".join(
                f"{c.name} {100 * c.share:.1f}% of frames (up to {math.degrees(c.max_excess):.1f} deg "
                f"beyond [{math.degrees(c.lower):.0f}, {math.degrees(c.upper):.0f}] deg)"
                for c in m.clamped)
            note(f"warning: {m.label}: clamped to the robot's joint limits: {parts}")
        if m.ignored:
            note(f"warning: {m.label}: joints the robot does not have, ignored: {', '.join(m.ignored)}")
        if m.filled:
            note(f"warning: {m.label}: missing values held at zero for: {', '.join(m.filled)}")


@app.command(
    short_help=summary("render"),
    epilog=(
        "Examples: gesturecli render wave.h5 -o wave.gif --hand-paths\n\n"
        "gesturecli render wave.h5 -o wave.mp4 --beside wave-1.csv --size 640x360\n\n"
        "gesturecli render wave-traj.csv -o frames/ --fps 10 --camera-yaw 30"
    ),
)
@ready_option_group
def render(
    input_path: Annotated[Path, typer.Argument(
        metavar="INPUT", help="A model (.h5, reproduced first), a trajectory or a demonstration.")],
    output: Annotated[Path, typer.Option(
        "-o", "--output", help="OUT.gif, OUT.mp4 (needs the 'video' extra) or a folder for PNG frames.")],
    size: Annotated[str, typer.Option(help="Frame size WIDTHxHEIGHT in pixels.")] = "320x240",
    fps: Annotated[float, typer.Option(help="Frames per second of the animation.")] = 25.0,
    frames: Annotated[Optional[int], typer.Option(
        help="Number of frames, evenly spaced over the gesture (default: real time at --fps).")] = None,
    steps: Annotated[Optional[int], typer.Option(
        help="Points of a model's reproduction (default: the model's T).")] = None,
    beside: Annotated[Optional[Path], typer.Option(
        metavar="DEMO", help="A demonstration played on a second robot beside INPUT, aligned by phase.")] = None,
    hand_paths: Annotated[bool, typer.Option(
        "--hand-paths", help="Also write the hand paths (paper Fig. 7) beside OUT, as CSV and PNG.")] = False,
    camera_yaw: Annotated[float, typer.Option(
        help="Camera azimuth, degrees from the robot's front (+ toward its left).")] = 0.0,
    camera_pitch: Annotated[float, typer.Option(help="Camera elevation, degrees (+ from above).")] = 12.0,
    camera_distance: Annotated[Optional[float], typer.Option(
        help="Camera distance, metres (default: the whole robot with raised arms in frame).")] = None,
    camera_height: Annotated[Optional[float], typer.Option(
        help="Height of the point looked at, metres (default: 0.6 x the robot's height).")] = None,
    urdf: Annotated[Optional[Path], typer.Option(
        "--robot", "--urdf", metavar="URDF",
        help="Robot: a URDF file, or a robot of PyBullet's data such as kuka_iiwa/model.urdf "
             "(default: the shipped HOAP-3-like humanoid). --urdf is an alias.")] = None,
    joint_map: Annotated[Optional[Path], typer.Option(
        "--joint-map", help="TOML file renaming gesturecli joints to the URDF's (see docs/robot.md).")] = None,
    up: Annotated[str, typer.Option(
        "--up", metavar="AXIS", help="The robot's base axis pointing up: +z, or +y for PyBullet's "
                                     "humanoid/humanoid.urdf (+x, -x, +y, -y, +z, -z).")] = "+z",
    ready_given: Optional[dict] = None,  # _READY_OPTIONS, in a dict (ready_option_group)
    quiet: Annotated[bool, typer.Option(
        "--quiet", "-q", help="No summary or progress bar (warnings are still printed).")] = False,
) -> None:
    """Play a gesture on the robot (PyBullet, headless) and write an animation; optionally the hand paths."""
    from gesturecli.robot import render as rr

    width, height = _parse_size(size)
    up_axis = _parse_up(up)
    given = ready_given
    ready_options = None
    if any(v != _READY_OPTIONS[name][1] for name, v in given.items()):  # an option of a reproduction given
        ready_options = _ready_options(urdf, joint_map, **given)
    inputs = (input_path, beside, urdf, joint_map, given["limits"],
              *_posture_files(given["start"], given["via"], given["goal"]))
    rr.check_output(output, [p for p in inputs if p is not None])
    if hand_paths:
        for side in rr.hand_path_files(output):
            check_output(side, *inputs)
    if frames is not None:
        from gesturecli import fileio

        fileio.check_memory(frames * width * height * 4.0, f"--frames {frames} at --size {size}",
                            "use fewer --frames, a smaller --size, or a folder of PNG frames")
    request = rr.RenderRequest(
        input=input_path, output=output, width=width, height=height, fps=fps, n_frames=frames,
        camera=rr.CameraSpec(yaw=camera_yaw, pitch=camera_pitch, distance=camera_distance,
                             height=camera_height),
        beside=beside, hand_paths=hand_paths, urdf=urdf, joint_map=joint_map, steps=steps, ready=ready_options,
        up=up_axis,
    )
    from gesturecli import display

    with display.progress(quiet) as bar:
        result = rr.render_gesture(request, progress=bar.report)
    _report_played(result.motions, quiet)
    what = {"gif": "GIF", "mp4": "MP4", "png": "PNG frames"}[result.kind]
    note(f"wrote {result.output} ({what}): {result.n_frames} frames {width}x{height} at {fps:g} fps "
          f"for {result.duration:.2f} s of gesture, rendered in {result.seconds:.1f} s", quiet)
    for path in result.hand_path_files:
        note(f"wrote {path}", quiet)


@app.command(
    "robot",
    short_help=summary("robot"),
    epilog=(
        "Examples: gesturecli robot --robot kuka_iiwa/model.urdf --model kuka.h5\n\n"
        "gesturecli robot --robot panda.urdf --joint-map panda.toml --model wave.h5\n\n"
        "gesturecli robot --list"
    ),
)
def robot_command(
    urdf: Annotated[Optional[Path], typer.Option(
        "--robot", "--urdf", metavar="URDF", help="A URDF file or a robot of PyBullet's data "
        "(default: the shipped humanoid).")] = None,
    joint_map: Annotated[Optional[Path], typer.Option(
        "--joint-map", help="TOML file renaming the model's joints to the robot's.")] = None,
    model_path: Annotated[Optional[Path], typer.Option(
        "--model", metavar="MODEL", help="A model, trajectory or demonstration whose joints to match.")] = None,
    list_robots: Annotated[bool, typer.Option(
        "--list", help="List the robots of PyBullet's data package and exit.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON for scripts.")] = False,
) -> None:
    """Show a robot's joints, their limits and which model joints drive them (to write a joint map)."""
    from gesturecli import display
    from gesturecli.robot import urdf as ru

    if list_robots:
        names = ru.pybullet_data_robots()
        if not names:
            from gesturecli.errors import InputError

            raise InputError("PyBullet's data package (pybullet_data, installed with pybullet) was not found")
        for name in names:
            typer.echo(name)
        return
    names: tuple[str, ...] = ()
    if model_path is not None:
        from gesturecli.robot.motion import joint_names_of

        names = joint_names_of(model_path)
    jmap = ru.read_joint_map(joint_map) if joint_map is not None else None
    with ru.urdf_file(urdf) as path:
        report = ru.robot_report(ru.read_urdf(path), names, jmap)
    if as_json:
        emit(display.to_json(display.robot_summary(report, str(model_path) if model_path else None)))
    else:
        display.print_robot_report(report, str(model_path) if model_path else None)

