"""The ``gesturecli`` command line: parses options, calls the library, prints.

No numerical code lives here. Heavy modules (numpy, h5py and the rest) are
imported inside the commands, so ``gesturecli --help`` starts fast. Errors a
user can cause end in a one-line ``error: ...`` on stderr and the exit code of
:mod:`gesturecli.errors`; set ``GESTURECLI_DEBUG=1`` to see tracebacks.
"""

from __future__ import annotations

import os
import sys
import warnings
from enum import Enum
from pathlib import Path
from typing import Annotated, Optional

import typer
from typer.core import TyperGroup

from gesturecli import __version__
from gesturecli import defaults as D
from gesturecli.errors import (
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_NOT_RECOGNISED,
    GestureError,
    OutputError,
    UsageError,
)

app = typer.Typer(
    name="gesturecli",
    help=(
        "Teach a humanoid robot gestures from demonstrations and keep learning from new ones "
        "without keeping the old data (Calinon & Billard, HRI 2007).\n\n"
        "Typical session: gesturecli fit demo1.h5 -o wave.h5; "
        "gesturecli update wave.h5 demo2.h5 --method direct; "
        "gesturecli reproduce wave.h5 -o wave.csv"
    ),
    no_args_is_help=True,
    add_completion=True,
    rich_markup_mode=None,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _version_callback(value: bool) -> None:
    if value:
        typer.echo(f"gesturecli {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option("--version", callback=_version_callback, is_eager=True,
                     help="Print the version and exit."),
    ] = False,
) -> None:
    """Root options."""


def _info(msg: str, quiet: bool = False) -> None:
    """Print a note on stderr; "wrote ..." and "updated ..." wait until the outputs are committed.

    Control characters (from a file or joint name) are escaped (:func:`_one_line`)."""
    if quiet:
        return
    msg = "\n".join(_one_line(line) for line in msg.split("\n"))
    if msg.startswith(("wrote ", "updated ")):
        from gesturecli import fileio

        if fileio.after_commit(lambda: typer.echo(msg, err=True)):
            return
    typer.echo(msg, err=True)


def _check_output(path: Path, *inputs: Optional[Path], text: bool = False, folder: bool = False) -> None:
    """Refuse early, before any work, an output that could not or must not be written.

    ``inputs`` are the command's inputs: an output that is one of them is refused. ``text``
    accepts ``-`` (standard output); ``folder`` an output folder (see :func:`gesturecli.fileio.check_output`).
    """
    from gesturecli import fileio

    fileio.check_output(path, [p for p in inputs if p is not None], text=text, folder=folder)


def _given(**options) -> dict:
    """The options the user gave (not None), so the library's defaults apply to the others."""
    return {k: v for k, v in options.items() if v is not None}


def _parse_components(text: str) -> Optional[int]:
    """``--components``: None for 'auto' (BIC), else the integer K."""
    from gesturecli.errors import UsageError

    if text == "auto":
        return None
    try:
        return int(text)  # its range: FitSettings (n_components)
    except ValueError:
        raise UsageError(f"--components must be 'auto' or an integer, got {text!r}") from None


class CovarianceKind(str, Enum):
    paper = "paper"
    exact = "exact"


class Ros2Storage(str, Enum):
    mcap = "mcap"
    sqlite3 = "sqlite3"


class Method(str, Enum):
    direct = "direct"
    generative = "generative"


class Alignment(str, Enum):
    none = "none"
    dtw = "dtw"


_ALIGN_HELP = ("Time alignment of a demonstration to the model: 'dtw' (dynamic time warping to its "
               "reproduction) or 'none' (linear resampling only)")


# ----------------------------------------------------------------------------- fit


@app.command(
    short_help="Fit a gesture model (PCA + GMM, K by BIC) on demonstrations.",
    epilog="Example: gesturecli fit demos/wave-1.h5 demos/wave-2.h5 -o wave.h5 --seed 1",
)
def fit(
    demos: Annotated[list[Path], typer.Argument(metavar="DEMO...", help="Demonstration files (.h5 or .csv).")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Model file to write (.h5).")],
    components: Annotated[str, typer.Option(
        "--components", "-k", help="Number of Gaussian components K, or 'auto' for BIC over 1..kmax.")] = "auto",
    kmax: Annotated[int, typer.Option(help="Largest K tried by BIC.")] = D.DEFAULT_KMAX,
    variance: Annotated[float, typer.Option(
        help="Share of posture variance the latent space keeps (paper: 0.98).")] = D.DEFAULT_VARIANCE,
    latent_dims: Annotated[Optional[int], typer.Option(
        "--latent-dims", help="Fixed latent dimension instead of --variance.")] = None,
    steps: Annotated[int, typer.Option(help="T, points each demonstration is resampled to.")] = D.DEFAULT_STEPS,
    seed: Annotated[int, typer.Option(help="Seed of the k-means initialisations.")] = D.DEFAULT_SEED,
    reg_covar: Annotated[Optional[float], typer.Option(
        "--reg-covar", help="Absolute value added to every covariance diagonal (data units squared), "
                            "instead of --reg-fraction.")] = None,
    reg_fraction: Annotated[Optional[float], typer.Option(
        "--reg-fraction", help="Added to every covariance diagonal: this share of the training data's "
                               "variance in each dimension, time included "
                               f"[default: {D.DEFAULT_REG_FRACTION:g}].")] = None,
    n_init: Annotated[Optional[int], typer.Option(
        "--n-init", help="k-means starts per K; the best by log-likelihood is kept "
                         f"[default: {D.DEFAULT_N_INIT}].")] = None,
    tol: Annotated[float, typer.Option(
        help="EM stops when the average log-likelihood changes by less than tol x |L| (paper: 0.01).")] = D.DEFAULT_TOL,
    max_iter: Annotated[int, typer.Option("--max-iter", help="Maximum EM iterations.")] = D.DEFAULT_MAX_ITER,
    gesture: Annotated[Optional[str], typer.Option(help="Gesture label (default: the demonstration's).")] = None,
    joints: Annotated[Optional[str], typer.Option(
        metavar="A,B,...", help="Joints to learn (default: those every demonstration recorded).")] = None,
    align: Annotated[Alignment, typer.Option(help=_ALIGN_HELP + "; the model keeps it for its updates and "
                                             "classifications.")] = Alignment(D.DEFAULT_ALIGNMENT),
    residual: Annotated[bool, typer.Option(
        "--ppca/--no-ppca", help="Probabilistic PCA: keep the residual variance off the latent space, so "
        "that L counts postures off it (--no-ppca: the paper's plain PCA).")] = D.DEFAULT_RESIDUAL,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Print nothing on success.")] = False,
) -> None:
    """Fit a gesture model (PCA latent space + GMM, K by BIC) on demonstrations."""
    from gesturecli import model as gm
    from gesturecli import recognition, storage

    _check_output(output, *demos)
    settings = D.FitSettings(
        steps=steps, variance=variance, n_latent=latent_dims, n_components=_parse_components(components),
        kmax=kmax, seed=seed, reg_covar=reg_covar, tol=tol, max_iter=max_iter, alignment=align.value,
        residual=residual,
        **_given(reg_fraction=reg_fraction, n_init=n_init))
    loaded = [storage.read_demonstration(p) for p in demos]
    model = recognition.calibrated(gm.fit_model(loaded, settings, gesture=gesture,
                                                joints=joints.split(",") if joints is not None else None))
    storage.write_model(model, output)
    _info(
        f"wrote {output}: {len(model.joint_names)} joints, {model.n_latent} latent dims "
        f"({100 * model.latent.retained_variance:.1f}% variance), K = {model.n_components}, "
        f"N = {model.n_points} from {model.n_demonstrations} demonstration(s)",
        quiet,
    )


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
    short_help="Reproduce the gesture by GMR: joint angles and their spread.",
    epilog=(
        "Examples: gesturecli reproduce wave.h5 -o wave-traj.csv --covariance exact\n\n"
        "gesturecli reproduce arm.h5 -o arm.bag --robot kuka_iiwa/model.urdf --joint-map arm.toml\n\n"
        "gesturecli reproduce arm.h5 -o arm-ros2/ --ros2-storage sqlite3"
    ),
)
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
    start: _StartOption = None,
    via: _ViaOption = None,
    goal: _GoalOption = None,
    tolerance: _ToleranceOption = "0",
    at_rest: _AtRestOption = False,
    rejoin: _RejoinOption = None,
    duration: _DurationOption = None,
    speed: _SpeedOption = None,
    retime: _RetimeOption = True,
    limits: _LimitsOption = None,
    max_acceleration: _MaxAccelerationOption = None,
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
    _check_output(output, model_path, limits, *_posture_files(start, via, goal),
                  text=bag is None and output.suffix.lower() not in storage.HDF5_SUFFIXES, folder=bag == "ros2")
    model = storage.read_model(model_path)
    n = steps or model.steps
    conditioned = 12 if (start or via or goal or at_rest) else 0  # the process at 3 times per point (conditioning.py)
    fileio.check_memory((3 + conditioned) * 8 * n * (len(model.joint_names) ** 2 + model.n_latent ** 2),
                        f"--steps {n} with {len(model.joint_names)} joints", "use fewer --steps")
    options = _ready_options(robot, joint_map, start=start, via=via, goal=goal, tolerance=tolerance, rejoin=rejoin,
                             at_rest=at_rest, duration=duration, speed=speed, retime=retime, limits=limits,
                             max_acceleration=max_acceleration)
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
            _info(f"{played.label}: every joint the robot plays stays within its limits", quiet)
    if bag is not None:
        _write_reproduction_bag(traj, output, bag, ros2_storage, quiet)
        return
    storage.write_trajectory(traj, output)
    where = "standard output" if str(output) == "-" else output
    _info(f"wrote {where}: {traj.time.shape[0]} points x {len(traj.joint_names)} joints, "
          f"{traj.time[-1]:.2f} s", quiet)


def _write_reproduction_bag(traj, output: Path, bag: str, ros2_storage: Optional[str], quiet: bool) -> None:
    """Write ``reproduce``'s trajectory as a ROS 1 bag or ROS 2 bag folder and say so."""
    from gesturecli import rosout

    written = rosout.write_bag(
        rosout.BagTrajectory(traj.time, traj.joint_names, traj.angles, traj.velocities, traj.accelerations),
        output, bag, storage=ros2_storage or "mcap")
    what = "ROS 1 bag" if bag == "ros1" else f"ROS 2 bag, {ros2_storage or 'mcap'}"
    _info(f"wrote {written} ({what}): {rosout.TRAJECTORY_TOPIC} (1 JointTrajectory of "
          f"{traj.time.shape[0]} points) and {rosout.STATES_TOPIC} ({traj.time.shape[0]} JointState "
          f"at {(traj.time.shape[0] - 1) / traj.time[-1]:.4g} Hz), {len(traj.joint_names)} joints, "
          f"{traj.time[-1]:.2f} s", quiet)


def _report_ready(result, quiet: bool) -> None:
    """Print the constraints' residuals, the start's rejoin, the timing and each joint's peak rates."""
    import math

    for c in result.constraints:
        bound = f"tolerance {c.tolerance:.3g} rad" if c.tolerance else "exact"
        _info(f"{c.label} ({c.source}) at {c.time:.3f} s as written: residual {c.residual:.3g} rad ({bound})", quiet)
    if result.start_offset is not None:
        _info(f"start: offset {result.start_offset:.4g} rad ({math.degrees(result.start_offset):.3g} deg) from "
              f"the learned start, back on the gesture (within 5%) after {result.rejoin:.3f} s", quiet)
    if not result.limited:
        return
    slower = result.duration / result.requested_duration
    _info(f"duration {result.duration:.3f} s (asked {result.requested_duration:.3f} s"
          + (f", slowed {slower:.4g}x to stay within the limits)" if slower > 1 + 1e-12 else ")"), quiet)
    for r, b in zip(result.rates, result.before):
        _info(f"  {r.name}: peak {r.peak_velocity:.4g} rad/s of {r.velocity_limit:.4g} "
              f"({100 * r.velocity_ratio:.1f}%, asked {100 * b.velocity_ratio:.1f}%), "
              f"{r.peak_acceleration:.4g} rad/s^2 of {r.acceleration_limit:.4g} "
              f"({100 * r.acceleration_ratio:.1f}%, asked {100 * b.acceleration_ratio:.1f}%)", quiet)
    for r in result.violations:
        _info(f"warning: {r.name} exceeds its limits (--no-retime): {100 * r.velocity_ratio:.1f}% of its "
              f"velocity limit, {100 * r.acceleration_ratio:.1f}% of its acceleration limit")


# ----------------------------------------------------------------------------- info


@app.command(
    short_help="Summarise a model: joints, latent space, K, BIC, history.",
    epilog="Example: gesturecli info wave.h5 --json | jq .n_components")
def info(
    model_path: Annotated[Path, typer.Argument(metavar="MODEL", help="Model file (.h5).")],
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON for scripts.")] = False,
) -> None:
    """Summarise a model: joints, latent space, K, BIC table, N, history."""
    from gesturecli import display, storage

    model = storage.read_model(model_path)
    if as_json:
        _emit(display.to_json(display.model_summary(model, str(model_path))))
    else:
        display.print_model_info(model, str(model_path))


# ----------------------------------------------------------------------------- update


@app.command(
    short_help="Refine a model with one new demonstration (paper 2.5).",
    epilog=(
        "Example: gesturecli update wave.h5 kinesthetic-1.h5 --method generative --seed 3\n\n"
        "The model file is locked (MODEL.h5.lock) for the read-modify-write and replaced "
        "atomically, so concurrent updates are all counted."
    )
)
def update(
    model_path: Annotated[Path, typer.Argument(metavar="MODEL", help="Model file to refine (.h5).")],
    demo_path: Annotated[Path, typer.Argument(metavar="DEMO", help="New demonstration (.h5 or .csv).")],
    method: Annotated[Method, typer.Option(
        help="'direct' (EM with the stored E_k held fixed) or 'generative' (EM on GMR samples "
             "plus copies of the demonstration).")] = Method.direct,
    output: Annotated[Optional[Path], typer.Option(
        "-o", "--output", help="Write the updated model here instead of replacing MODEL.")] = None,
    alpha: Annotated[Optional[float], typer.Option(
        help="Fixed learning rate (generative); default the recursion alpha <- alpha/(alpha+1).")] = None,
    samples: Annotated[int, typer.Option(help="n, trajectories of the generative training set.")] = D.DEFAULT_SAMPLES,
    sample_covariance: Annotated[CovarianceKind, typer.Option(
        "--sample-covariance", help="GMR covariance the generative samples are drawn from: 'paper' "
                                    "(sum of beta_k^2 Sigma_k) or the wider 'exact' one.")] = CovarianceKind.paper,
    seed: Annotated[int, typer.Option(help="Seed of the generative sampling.")] = D.DEFAULT_SEED,
    force: Annotated[bool, typer.Option(help="Update even if the model does not recognise the demonstration.")] = False,
    min_loglik: Annotated[Optional[float], typer.Option(
        "--min-loglik", help="Recognition threshold (default: derived from the model's training data).")] = None,
    align: Annotated[Optional[Alignment], typer.Option(
        help=_ALIGN_HELP + " (default: the model's; recorded in its history).")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Print nothing on success.")] = False,
) -> None:
    """Refine a model with one new demonstration, without any past one (paper 2.5)."""
    from gesturecli import incremental, recognition, storage

    target = output if output is not None else model_path
    _check_output(target, demo_path)
    demo = storage.read_demonstration(demo_path)
    with storage.locked(target):  # the file written: with -o, the input's folder may be read-only
        model = storage.read_model(model_path)
        new_model, report = incremental.update_model(
            model, demo, method.value, alpha=alpha, n_samples=samples, seed=seed, force=force,
            min_log_likelihood=min_loglik, sample_covariance=sample_covariance.value,
            alignment=align.value if align is not None else None,
        )
        storage.write_model(recognition.calibrated(new_model), target)
    extra = ""
    if report.alpha is not None:
        copies = f"{report.n_copies} of {report.n_samples}"
        if report.copy_weight != 1.0:
            copies = f"1 of weight {report.copy_weight:.4f} beside {report.n_samples}"
            _info(f"note: n alpha = {samples} x {report.alpha:.4f} rounds to 0 copies; the new demonstration "
                  f"enters as one copy of weight {report.copy_weight:.4f} beside n = {report.n_samples} "
                  "generated trajectories, so that its share is alpha", quiet)
        extra = f", alpha = {report.alpha:.4f}, n1 = {copies}"
    if report.filled_joints:
        extra += f", filled from the model: {', '.join(report.filled_joints)}"
    if report.forced:
        _info(f"warning: forced update: L = {report.log_likelihood_before:.2f} is below the "
              f"threshold {report.threshold:.2f}")
    _info(
        f"updated {target} ({report.method}{extra}): L of the new demonstration "
        f"{report.log_likelihood_before:.3f} -> {report.log_likelihood_after:.3f}; "
        f"N = {new_model.n_points} from {new_model.n_demonstrations} demonstrations",
        quiet,
    )


# ----------------------------------------------------------------------------- classify


@app.command(
    short_help="Score a demonstration under each model (eq. 3), best first.",
    epilog=(
        "Example: gesturecli classify new.h5 models/ --json\n\n"
        f"Exit code 0 when the best model recognises the demonstration, {EXIT_NOT_RECOGNISED} "
        "when no model does."
    )
)
def classify(
    demo_path: Annotated[Path, typer.Argument(metavar="DEMO", help="Demonstration to recognise.")],
    models: Annotated[list[Path], typer.Argument(metavar="MODEL...", help="Model files or folders of them.")],
    min_loglik: Annotated[Optional[float], typer.Option(
        "--min-loglik", help="Threshold for every model (default: each model's own).")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON for scripts.")] = False,
    align: Annotated[Optional[Alignment], typer.Option(help=_ALIGN_HELP + " (default: each model's).")] = None,
) -> None:
    """Score a demonstration under each model (average log-likelihood, eq. 3), best first."""
    from gesturecli import display, recognition, storage

    demo = storage.read_demonstration(demo_path, fingerprint=False)
    paths = storage.find_models(models)
    loaded = [(str(p), storage.read_model(p)) for p in paths]
    scores = recognition.classify(demo, loaded, min_log_likelihood=min_loglik,
                                  alignment=align.value if align is not None else None)
    gestures = {name: m.gesture for name, m in loaded}
    if as_json:
        _emit(display.to_json(display.scores_summary(str(demo_path), scores, gestures)))
    else:
        display.print_scores(str(demo_path), scores, gestures)
    if not scores[0].recognised:
        raise typer.Exit(EXIT_NOT_RECOGNISED)


# ----------------------------------------------------------------------------- spot


@app.command(
    "spot",
    short_help="Find where known gestures happen in a long recording.",
    epilog=(
        "Example: gesturecli spot session.h5 models/ --json\n\n"
        f"Exit code 0 when a gesture is found, {EXIT_NOT_RECOGNISED} when none is."
    ),
)
def spot_command(
    recording: Annotated[Path, typer.Argument(metavar="RECORDING", help="Long demonstration to search "
                                              "(.h5 or .csv; ingest it with --steps 0).")],
    models: Annotated[list[Path], typer.Argument(metavar="MODEL...", help="Model files or folders of them.")],
    min_loglik: Annotated[Optional[float], typer.Option(
        "--min-loglik", help="Threshold for every model (default: each model's own, as classify).")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON for scripts.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No speed note on stderr.")] = False,
) -> None:
    """Find where known gestures happen in a long recording (sliding windows scored with L, eq. 3)."""
    import time

    from gesturecli import display, spotting, storage

    demo = storage.read_demonstration(recording, fingerprint=False)
    loaded = [(str(p), storage.read_model(p)) for p in storage.find_models(models)]
    began = time.perf_counter()
    found, windows = spotting.spot(demo, loaded, min_log_likelihood=min_loglik)
    took = time.perf_counter() - began
    summary = display.detections_summary(str(recording), demo.duration, found, len(loaded), windows)
    if as_json:
        _emit(display.to_json(summary))
    else:
        display.print_detections(summary)
    _info(f"scored {windows} windows of {len(loaded)} model(s) over {demo.duration:.1f} s of recording in "
          f"{took:.2f} s ({demo.duration / max(took, 1e-9):.0f} s of recording per second)", quiet)
    if not found:
        raise typer.Exit(EXIT_NOT_RECOGNISED)


# ----------------------------------------------------------------------------- evaluate


class _EvaluateGroup(TyperGroup):
    """``gesturecli evaluate MODEL DEMO...`` is short for ``gesturecli evaluate model MODEL DEMO...``."""

    def resolve_command(self, ctx, args):
        if args and args[0] not in self.commands and not args[0].startswith("-"):
            args = ["model", *args]
        return super().resolve_command(ctx, args)


evaluate_app = typer.Typer(
    cls=_EvaluateGroup,
    no_args_is_help=True,
    help=(
        "Log-likelihood tables and figures of the paper (3.3, Fig. 3 to 6).\n\n"
        "gesturecli evaluate MODEL.h5 DEMO... scores demonstrations under a model (short for "
        "'evaluate model'); gesturecli evaluate protocol DEMO... runs the paper's experiment."
    ),
)
app.add_typer(evaluate_app, name="evaluate",
              short_help="Log-likelihood tables and figures of the paper (3.3).")


class OutputFormat(str, Enum):
    table = "table"
    csv = "csv"
    json = "json"
    markdown = "markdown"


class FigureFormat(str, Enum):
    png = "png"
    svg = "svg"
    pdf = "pdf"


class Spread(str, Enum):
    variance = "variance"
    std = "std"


#: Options of the protocol's figures, shared by 'evaluate protocol' and 'evaluate merge'.
PlotFormatOption = Annotated[FigureFormat, typer.Option("--plot-format", help="Figure file type.")]
SpreadOption = Annotated[Spread, typer.Option(
    help="Spread over gestures drawn in Fig. 4 and 5 (the paper draws variances).")]


def _emit(text: str, output: Optional[Path] = None, quiet: bool = False) -> None:
    """Write command output to a file (atomically, with the command's other outputs) or to stdout (None, ``-``)."""
    from gesturecli import fileio

    fileio.write_text(fileio.STDOUT if output is None else output, text)
    if output is not None and not fileio.is_stdout(output):
        _info(f"wrote {output}", quiet)


def _check_folder_parent(folder: Path, *inputs: Optional[Path]) -> None:
    """Refuse early an output folder that cannot be created or written into."""
    _check_output(folder, *inputs, folder=True)


@evaluate_app.command(
    "model",
    short_help="Average log-likelihood (eq. 3) of demonstrations under a model.",
    epilog="Example: gesturecli evaluate wave.h5 demos/wave-*.csv --format csv -o scores.csv",
)
def evaluate_model(
    model_path: Annotated[Path, typer.Argument(metavar="MODEL", help="Model file (.h5).")],
    demos: Annotated[list[Path], typer.Argument(metavar="DEMO...", help="Demonstration files (.h5 or .csv).")],
    fmt: Annotated[OutputFormat, typer.Option("--format", "-f", help="Output format.")] = OutputFormat.table,
    output: Annotated[Optional[Path], typer.Option(
        "-o", "--output", help="Write the table here instead of stdout.")] = None,
    min_loglik: Annotated[Optional[float], typer.Option(
        "--min-loglik", help="Recognition threshold (default: the model's own).")] = None,
    plot: Annotated[Optional[Path], typer.Option(
        "--plot", help="Also draw the model's GMR over the demonstrations (Fig. 6 style), .png/.svg/.pdf.")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Print nothing on stderr on success.")] = False,
) -> None:
    """Average log-likelihood (eq. 3) of each demonstration under a model, and their mean."""
    from gesturecli import display, evaluate, storage

    if output is not None:
        _check_output(output, model_path, *demos, text=True)
    if plot is not None:
        from gesturecli.plots import figure_format

        figure_format(plot)
        _check_output(plot, model_path, *demos)
    model = storage.read_model(model_path)
    loaded = [storage.read_demonstration(p, fingerprint=False) for p in demos]  # scored, not learned
    result = evaluate.evaluate_demonstrations(model, loaded, names=[str(p) for p in demos],
                                              min_log_likelihood=min_loglik)
    data = {"model": str(model_path), **result.to_dict()}
    _emit(display.render([display.evaluation_table(result)], fmt.value, data=data), output, quiet)
    if plot is not None:
        from gesturecli import plots

        plots.plot_reproductions({model.gesture or "model": model}, result.data, plot,
                                 title=f"{model_path}: GMR over {len(demos)} demonstration(s)")
        _info(f"wrote {plot}", quiet)


def _protocol_groups(paths: list[Path], gesture_opts: list[str], shard: Optional[tuple[int, int]] = None):
    """Gesture name -> (labels, demonstrations) from the arguments and --gesture options.

    With ``shard`` (I, N) only the gestures of that shard (:func:`gesturecli.cluster.shard_names`),
    sorted, are read, apart from DEMO files grouped by their label, which are all read to know it.
    """
    from gesturecli import evaluate, storage
    from gesturecli.errors import DataError

    def expand(items: list[Path]) -> list[Path]:
        out = []
        for p in items:
            out.extend(storage.find_demonstrations(p) if p.is_dir() else [p])
        return out

    def load(items: list[Path]):
        return [(str(p), storage.read_demonstration(p)) for p in items]

    groups: dict = {}  # name -> a function reading its (label, demonstration) pairs

    def add(name: str, pairs) -> None:
        if name in groups:
            raise UsageError(f"--gesture {name!r} is given twice; give each gesture once")
        groups[name] = pairs

    plain = [g for g in gesture_opts if "=" not in g]
    if len(plain) > 1:
        raise UsageError(f"--gesture NAME without '=' names the DEMO files and may be given once, "
                        f"got {', '.join(plain)}; use --gesture NAME=FILE,FILE for more groups")
    for opt in gesture_opts:
        if "=" in opt:
            name, _, files = opt.partition("=")
            items = [Path(f) for f in files.split(",") if f.strip()]
            if not name.strip() or not items:
                raise UsageError(f"--gesture {opt!r}: expected NAME=FILE[,FILE...]")
            add(name.strip(), lambda items=items: load(expand(items)))
    files = [p for p in paths if not p.is_dir()]
    for folder in (p for p in paths if p.is_dir()):
        add(folder.resolve().name, lambda folder=folder: load(storage.find_demonstrations(folder)))
    if files:
        pairs = load(files)
        if plain:
            add(plain[0], lambda: pairs)
        else:
            for name, grouped in evaluate.group_by_gesture(pairs).items():
                add(name, lambda grouped=grouped: grouped)
    elif plain:
        raise UsageError(f"--gesture {plain[0]} names DEMO files, but none was given "
                        "(folders are named after themselves)")
    if not groups:
        raise DataError("no demonstration given: pass DEMO files, folders, or --gesture NAME=FILE,...")
    return {g: groups[g]() for g in (groups if shard is None else _shard_gestures(list(groups), shard))}


def _shard_gestures(names: list[str], shard: tuple[int, int]) -> list[str]:
    """The gestures of ``--shard I/N``; refused when the shard is empty."""
    from gesturecli.cluster import shard_names
    from gesturecli.errors import UsageError

    kept = shard_names(names, *shard)
    if not kept:
        raise UsageError(f"--shard {shard[0]}/{shard[1]}: {len(names)} gesture(s) leave this shard empty; "
                         f"use at most {len(names)} shards")
    return kept


def _check_protocol_outputs(groups, method_list, plot: Optional[Path], save_models: Optional[Path]) -> None:
    """Refuse, before the work, figure and model names that clash or land on something else."""
    from gesturecli import storage
    from gesturecli.errors import UsageError
    from gesturecli.fileio import safe_name

    names: dict[str, str] = {}
    for g in groups:
        other = names.setdefault(safe_name(g), g)
        if other != g and (plot is not None or save_models is not None):
            raise UsageError(f"gestures {other!r} and {g!r} would write the same files ({safe_name(g)}); "
                             "rename one with --gesture NAME=FILE,...")
    if save_models is not None:
        for g in names.values():
            sub = storage.model_set_folder(save_models, g)
            if sub.exists() and not sub.is_dir():
                raise UsageError(f"--save-models {save_models}: {sub} exists and is not a folder")
            if sub.is_dir():
                for m in method_list:
                    _check_output(storage.model_set_path(save_models, g, m, 1))


@evaluate_app.command(
    "protocol",
    short_help="The paper's experiment: batch, direct and generative, Fig. 3-6.",
    epilog=(
        "Examples: gesturecli evaluate protocol data/wave/ data/stop/ --seed 1 --plot figs/\n\n"
        "gesturecli evaluate protocol d1.csv d2.csv d3.csv --gesture wave --format json -o wave.json\n\n"
        "gesturecli evaluate protocol --gesture wave=w1.csv,w2.csv --gesture stop=s1.csv,s2.csv"
    ),
)
def evaluate_protocol(
    paths: Annotated[Optional[list[Path]], typer.Argument(
        metavar="DEMO...", help="Demonstration files in protocol order, or folders (one gesture each, "
                                "files in name order).")] = None,
    methods: Annotated[str, typer.Option(
        help="Comma-separated methods to compare: batch, direct, generative.")] = "batch,direct,generative",
    gesture: Annotated[Optional[list[str]], typer.Option(
        "--gesture", help="NAME: the gesture the DEMO files show (default: their gesture label, one "
                          "group per label); NAME=FILE[,FILE...]: a group of its own. Repeatable.")] = None,
    seed: Annotated[int, typer.Option(
        help="Seed of the k-means starts and of the generative sampling.")] = D.DEFAULT_SEED,
    steps: Annotated[int, typer.Option(help="T, points each demonstration is resampled to.")] = D.DEFAULT_STEPS,
    variance: Annotated[float, typer.Option(
        help="PCA variance threshold of model 1 (paper: 0.98).")] = D.DEFAULT_VARIANCE,
    latent_dims: Annotated[Optional[int], typer.Option(
        "--latent-dims", help="Fixed latent dimension instead of --variance.")] = None,
    components: Annotated[str, typer.Option(
        "--components", "-k", help="K of model 1, or 'auto' for BIC over 1..kmax.")] = "auto",
    kmax: Annotated[int, typer.Option(help="Largest K tried by BIC.")] = D.DEFAULT_KMAX,
    samples: Annotated[int, typer.Option(help="n, trajectories of the generative training set.")] = D.DEFAULT_SAMPLES,
    sample_covariance: Annotated[CovarianceKind, typer.Option(
        "--sample-covariance", help="GMR covariance of the generative samples: 'paper' or 'exact'.")
    ] = CovarianceKind.paper,
    tol: Annotated[float, typer.Option(help="EM convergence tolerance (paper: 0.01).")] = D.DEFAULT_TOL,
    reg_covar: Annotated[Optional[float], typer.Option(
        "--reg-covar", help="Absolute value added to every covariance diagonal, instead of --reg-fraction.")
    ] = None,
    reg_fraction: Annotated[Optional[float], typer.Option(
        "--reg-fraction", help="Regulariser of model 1 (shared by every model): this share of "
                               "demonstration 1's variance in each dimension "
                               f"[default: {D.DEFAULT_REG_FRACTION:g}].")] = None,
    n_init: Annotated[Optional[int], typer.Option(
        "--n-init", help=f"k-means starts of every batch fit [default: {D.DEFAULT_N_INIT}].")] = None,
    fmt: Annotated[OutputFormat, typer.Option(
        "--format", "-f", help="table/markdown: every table; json: everything; csv: one row per "
                               "gesture, method, model and demonstration.")] = OutputFormat.table,
    output: Annotated[Optional[Path], typer.Option(
        "-o", "--output", help="Write the tables here instead of stdout.")] = None,
    plot: Annotated[Optional[Path], typer.Option(
        "--plot", help="Folder to write the figures in (fig3-GESTURE, fig4, fig5, fig6-GESTURE).")] = None,
    plot_format: PlotFormatOption = FigureFormat.png,
    fig3_method: Annotated[str, typer.Option(
        "--fig3-method", help="Method whose updates Fig. 3 shows.")] = "direct",
    fig3_dim: Annotated[int, typer.Option("--fig3-dim", help="Latent dimension Fig. 3 shows (1-based).")] = 1,
    spread: SpreadOption = Spread.variance,
    save_models: Annotated[Optional[Path], typer.Option(
        "--save-models", help="Folder to write every model in, as GESTURE/METHOD-K.h5.")] = None,
    jobs: Annotated[Optional[int], typer.Option(
        "--jobs", "-j", min=1, help="Gestures run at the same time, one process each; results "
                                    "as with 1 [default: the number of cores].")] = None,
    executor: Annotated[str, typer.Option(
        "--executor", metavar="local|dask://HOST:PORT", help="Where the gestures run: 'local', "
        "--jobs processes here, or the Dask cluster whose scheduler is HOST:PORT (needs "
        "gesturecli[dask]); results as with --jobs 1.")] = "local",
    shard: Annotated[Optional[str], typer.Option(
        "--shard", metavar="I/N", help="Run only shard I of N: the I-th of N contiguous blocks of "
        "the gestures sorted by name (for job arrays; 'evaluate merge' the N results).")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar or summary on stderr.")] = False,
) -> None:
    """Run the paper's experiment: batch vs direct vs generative, -L of every model on every demonstration."""
    from gesturecli import cluster, display, evaluate, fileio, parallel, storage

    _check_executor(executor, jobs)
    shard_of = None if shard is None else cluster.parse_shard(shard)
    method_list = evaluate.parse_methods(methods)
    if plot is not None and fig3_method not in method_list:
        raise UsageError(f"--fig3-method {fig3_method} is not among --methods {','.join(method_list)}")
    settings = evaluate.ProtocolSettings(
        steps=steps, variance=variance, n_latent=latent_dims, n_components=_parse_components(components),
        kmax=kmax, n_samples=samples, sample_covariance=sample_covariance.value, seed=seed,
        reg_covar=reg_covar, tol=tol, **_given(reg_fraction=reg_fraction, n_init=n_init))
    named = [Path(f) for g in gesture or [] for f in g.partition("=")[2].split(",") if f.strip()]
    if output is not None:
        _check_output(output, *(paths or []), *named, text=True)
    for folder in (plot, save_models):
        if folder is not None:
            _check_folder_parent(folder, *(paths or []), *named)
    groups = _protocol_groups(list(paths or []), list(gesture or []), shard_of)
    _check_protocol_outputs(groups, method_list, plot, save_models)
    with _protocol_executor(executor) as pool, display.progress(quiet) as bar:  # reports its steps
        summary = evaluate.run_protocols(
            {g: [d for _, d in pairs] for g, pairs in groups.items()}, method_list, settings,
            names={g: [label for label, _ in pairs] for g, pairs in groups.items()}, progress=bar.report,
            jobs=parallel.available_cores() if jobs is None else jobs, executor=pool)
    _emit_summary(summary, fmt, output, quiet)
    if plot is not None:
        from gesturecli import plots

        fileio.make_output_folder(plot)
        written = plots.plot_protocol(summary, plot, fmt=plot_format.value, fig3_method=fig3_method,
                                      dim=fig3_dim, spread=spread.value)
        _info(f"wrote {len(written)} figures in {plot}", quiet)
    if save_models is not None:
        from gesturecli.recognition import calibrated

        count = storage.write_model_sets(save_models, {g: {m: [calibrated(x) for x in r.models[m]]
                                                           for m in r.methods}
                                                       for g, r in summary.results.items()})
        _info(f"wrote {count} models in {save_models}", quiet)
    timings = summary.timings()
    _info("; ".join(f"{m}: {t['update_seconds']:.3f} s for {t['n_updates']} updates"
                    for m, t in timings.items()), quiet)


def _check_executor(executor: str, jobs: Optional[int]) -> None:
    """Refuse, before any work, an --executor that is neither local nor dask://HOST:PORT, or one with --jobs."""
    from gesturecli import cluster
    from gesturecli.errors import UsageError

    if cluster.scheduler_address(executor) is not None and jobs is not None:
        raise UsageError(f"--jobs {jobs} sets the local processes; with --executor {executor} the "
                         "cluster's workers run the gestures: leave --jobs out")


def _protocol_executor(executor: str):
    """The context of ``--executor``: None (the local pool of --jobs), or a Dask cluster's executor."""
    from contextlib import nullcontext

    from gesturecli import cluster

    return nullcontext(None) if cluster.scheduler_address(executor) is None else cluster.dask_executor(executor)


def _emit_summary(summary, fmt: OutputFormat, output: Optional[Path], quiet: bool) -> None:
    """The protocol's tables (or JSON, or CSV) to a file or stdout."""
    from gesturecli import display

    text = display.render(display.protocol_tables(summary), fmt.value, data=summary.to_dict(),
                          csv_table=display.protocol_long_table(summary))
    _emit(text, output, quiet)


@evaluate_app.command(
    "merge",
    short_help="Merge the JSON results of protocol runs on some gestures each into one.",
    epilog=(
        "Example: gesturecli evaluate merge results/*.json -o all.json --plot figs/\n\n"
        "Each input is the --format json output of 'gesturecli evaluate protocol' on one or more "
        "gestures, run with the same settings and methods (see docs/scaling.md)."
    ),
)
def evaluate_merge(
    results: Annotated[list[Path], typer.Argument(
        metavar="RESULTS...", help="JSON results of 'evaluate protocol --format json'.")],
    fmt: Annotated[OutputFormat, typer.Option(
        "--format", "-f", help="json: the results one run over all the gestures writes; table, "
                               "markdown, csv: as 'evaluate protocol'.")] = OutputFormat.json,
    output: Annotated[Optional[Path], typer.Option(
        "-o", "--output", help="Write the results here instead of stdout.")] = None,
    plot: Annotated[Optional[Path], typer.Option(
        "--plot", help="Folder to write the figures over gestures in (fig4, fig5).")] = None,
    plot_format: PlotFormatOption = FigureFormat.png,
    spread: SpreadOption = Spread.variance,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Print nothing on stderr on success.")] = False,
) -> None:
    """Merge per-gesture results of 'evaluate protocol' into those of one run over all the gestures."""
    from gesturecli import evaluate, fileio, storage

    if output is not None:
        _check_output(output, *results, text=True)
    if plot is not None:
        _check_folder_parent(plot, *results)
    summary = evaluate.merge_summaries([
        (str(p), evaluate.summary_from_results(str(p), storage.read_protocol_results(p))) for p in results])
    _emit_summary(summary, fmt, output, quiet)
    if plot is not None:
        from gesturecli import plots

        fileio.make_output_folder(plot)
        written = plots.plot_over_gestures(summary, plot, fmt=plot_format.value, spread=spread.value)
        _info(f"wrote {len(written)} figures in {plot}", quiet)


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
            _info(f"note: {m.label}: robot joints not in the input stay at zero: {', '.join(m.undriven)}",
                  quiet)
        if m.clamped:
            parts = ", ".join(
                f"{c.name} {100 * c.share:.1f}% of frames (up to {math.degrees(c.max_excess):.1f} deg "
                f"beyond [{math.degrees(c.lower):.0f}, {math.degrees(c.upper):.0f}] deg)"
                for c in m.clamped)
            _info(f"warning: {m.label}: clamped to the robot's joint limits: {parts}")
        if m.ignored:
            _info(f"warning: {m.label}: joints the robot does not have, ignored: {', '.join(m.ignored)}")
        if m.filled:
            _info(f"warning: {m.label}: missing values held at zero for: {', '.join(m.filled)}")


@app.command(
    short_help="Play a gesture on a robot, headless, as an animation.",
    epilog=(
        "Examples: gesturecli render wave.h5 -o wave.gif --hand-paths\n\n"
        "gesturecli render wave.h5 -o wave.mp4 --beside wave-1.csv --size 640x360\n\n"
        "gesturecli render wave-traj.csv -o frames/ --fps 10 --camera-yaw 30"
    ),
)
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
    start: _StartOption = None,
    via: _ViaOption = None,
    goal: _GoalOption = None,
    tolerance: _ToleranceOption = "0",
    at_rest: _AtRestOption = False,
    rejoin: _RejoinOption = None,
    duration: _DurationOption = None,
    speed: _SpeedOption = None,
    retime: _RetimeOption = True,
    limits: _LimitsOption = None,
    max_acceleration: _MaxAccelerationOption = None,
    quiet: Annotated[bool, typer.Option(
        "--quiet", "-q", help="No summary or progress bar (warnings are still printed).")] = False,
) -> None:
    """Play a gesture on the robot (PyBullet, headless) and write an animation; optionally the hand paths."""
    from gesturecli.robot import render as rr

    width, height = _parse_size(size)
    up_axis = _parse_up(up)
    ready_given = dict(start=start, via=via, goal=goal, rejoin=rejoin, duration=duration, speed=speed,
                       limits=limits, max_acceleration=max_acceleration)
    ready_options = None
    if any(v is not None for v in ready_given.values()) or tolerance != "0" or not retime or at_rest:
        ready_options = _ready_options(urdf, joint_map, tolerance=tolerance, retime=retime, at_rest=at_rest,
                                       **ready_given)
    inputs = (input_path, beside, urdf, joint_map, limits, *_posture_files(start, via, goal))
    rr.check_output(output, [p for p in inputs if p is not None])
    if hand_paths:
        for side in rr.hand_path_files(output):
            _check_output(side, *inputs)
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
    _info(f"wrote {result.output} ({what}): {result.n_frames} frames {width}x{height} at {fps:g} fps "
          f"for {result.duration:.2f} s of gesture, rendered in {result.seconds:.1f} s", quiet)
    for path in result.hand_path_files:
        _info(f"wrote {path}", quiet)


@app.command(
    "robot",
    short_help="Show a robot's joints, their limits and the joint mapping.",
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
        _emit(display.to_json(display.robot_summary(report, str(model_path) if model_path else None)))
    else:
        display.print_robot_report(report, str(model_path) if model_path else None)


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
    short_help="Turn sensor or robot joint recordings into a demonstration.",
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
             "mapping sensors to segments and joints.")] = None,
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

    _check_output(output, *inputs, *(calibration or []),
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
    _info(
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
    short_help="Cut a take into one demonstration per repetition.",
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

    _check_output(output, take_path, example, folder=True)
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
            _check_output(path, take_path, example)
    fileio.make_output_folder(output)
    for demo, path in zip(segmentation.repetitions_as_demonstrations(take, seg), files):
        storage.write_demonstration(demo, path)
    summary = display.segmentation_summary(str(take_path), seg, time, [str(f) for f in files])
    if as_json:
        _emit(display.to_json(summary))
    elif not quiet:
        display.print_segmentation(summary)
    _info(f"wrote {len(files)} demonstration(s) to {output}", quiet)


@app.command(
    "inspect",
    short_help="Show what recordings hold: topics, streams, rates, calibration.",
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
        _emit(display.to_json(reports))
    else:
        _emit(display.to_text([t for r in reports for t in display.inspect_tables(r)]))


@app.command(
    "plot",
    short_help="Draw demonstrations' joint angles over time (PNG, SVG), a model's GMR over them.",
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
    _check_output(output, *demos, model_path)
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
    _info(f"wrote {output}", quiet)


@app.command(
    "skeleton",
    short_help="Show a skeleton: segments, sensors, joint-angle mapping.",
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


# ----------------------------------------------------------------------------- sample-data


@app.command(
    "sample-data",
    short_help="Simulate ten referee signals (motion sensors, kinesthetic).",
    epilog=(
        "Examples: gesturecli sample-data sample_data --seed 0\n\n"
        "gesturecli sample-data /tmp/two --gestures cancel-score,time-in\n\n"
        "gesturecli sample-data out/heldback --held-back\n\n"
        "gesturecli sample-data /tmp/styles --styles\n\n"
        "Gestures, formats and the simulation: docs/sample-data.md."
    ),
)
def sample_data_command(
    out_dir: Annotated[Path, typer.Argument(metavar="OUT_DIR", help="Folder to write (created if missing).")],
    seed: Annotated[int, typer.Option(help="Seed of every random draw; the same seed writes the same bytes.")] = 0,
    gestures: Annotated[Optional[str], typer.Option(
        help="Comma-separated gesture names or IDs (default: all ten).")] = None,
    held_back: Annotated[bool, typer.Option(
        "--held-back", help="Write the held-back demonstration of each gesture (slot 7) instead of the "
        "six training ones.")] = False,
    styles: Annotated[bool, typer.Option(
        "--styles", help="Each demonstration in a style of its own: tempo 0.6x-1.6x, amplitude "
        "0.7x-1.3x, pauses, larger posture offsets (docs/sample-data.md#styles).")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Print nothing on success.")] = False,
) -> None:
    """Simulate ten basketball officials' signals, recorded by motion sensors and kinesthetically."""
    from gesturecli.sampledata.generate import generate

    _check_output(out_dir, folder=True)
    wanted = [g.strip() for g in gestures.split(",") if g.strip()] if gestures else None
    _check_gesture_names(wanted or [])
    from gesturecli import display

    with display.progress(quiet) as bar:
        entries = generate(out_dir, seed=seed, gestures=wanted, held_back=held_back, progress=bar.report,
                           styles=styles)
    n_gestures = len({e["gesture"] for e in entries})
    _info(f"wrote {len(entries)} demonstrations of {n_gestures} gesture(s) to {out_dir} "
          f"(seed {seed}); see {out_dir / 'README.md'}", quiet)


def _check_gesture_names(names: list[str]) -> None:
    """Refuse a ``sample-data --gestures`` value that names no gesture (usage, exit 2)."""
    from gesturecli.errors import DataError, UsageError
    from gesturecli.sampledata.gestures import get_gesture

    for name in names:
        try:
            get_gesture(name)
        except DataError as exc:
            raise UsageError(f"--gestures: {exc}") from None


# ----------------------------------------------------------------------------- entry point


def _one_line(message: object) -> str:
    """A message as one printable line: control characters (from a file's bytes) escaped.

    An error or warning may quote text read from a damaged file; a raw control character would
    break the one-line ``error: ...`` rule (``\\x1e`` is a line break to ``str.splitlines``) or
    drive the user's terminal.
    """
    text = str(message)
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def _show_warning(message, category, filename, lineno, file=None, line=None):  # noqa: ARG001
    sys.stderr.write(f"warning: {_one_line(message)}\n")


#: Bounds of numeric options, by option name, then (command, name): what each command can do.
#: Documented in docs/cli.md#limits; a value outside is a usage error (exit 2). Every float
#: option must also be finite.
#: The bounds of the numeric options that no settings object checks (the options of ``fit`` and
#: ``evaluate protocol`` that :class:`~gesturecli.defaults.FitSettings` and
#: ``evaluate.ProtocolSettings`` hold are checked there, :data:`_SETTINGS_OPTIONS`).
_LIMITS: dict = {
    "seed": (0, 2**64 - 1),
    "samples": (1, 1_000),
    "alpha": (1e-9, 1.0),
    "fps": (0.01, 1_000.0),
    "frames": (1, 100_000),
    "fig3_dim": (1, 1_000),
    "camera_pitch": (-90.0, 90.0),
    "camera_yaw": (-360.0, 360.0),
    "camera_distance": (1e-3, 1e3),
    "camera_height": (-1e3, 1e3),
    "rest_speed": (0.0, 1e6),
    "rest_time": (0.0, 3600.0),
    "min_duration": (0.0, 86_400.0),
    ("render", "steps"): (2, 100_000),
    ("reproduce", "steps"): (2, 100_000),
    ("reproduce", "duration"): (1e-3, 86_400.0),
    ("reproduce", "speed"): (1e-3, 1e3),
    ("reproduce", "rejoin"): (1e-6, 86_400.0),
    ("render", "duration"): (1e-3, 86_400.0),
    ("render", "speed"): (1e-3, 1e3),
    ("render", "rejoin"): (1e-6, 86_400.0),
}


#: The options of each command that its settings object validates (``_bounded`` leaves them be).
_SETTINGS_OPTIONS: dict[str, frozenset] = {
    "fit": frozenset({"steps", "variance", "latent_dims", "kmax", "seed", "reg_covar", "tol", "max_iter",
                      "reg_fraction", "n_init"}),
    "protocol": frozenset({"steps", "variance", "latent_dims", "kmax", "seed", "reg_covar", "tol",
                           "reg_fraction", "n_init", "samples"}),
    "ingest": frozenset({"steps", "calibration_frames", "max_gap", "rate", "jobs", "start", "end"}),
}

#: The command line's option of each setting whose name is not the option's
#: (:class:`~gesturecli.errors.SettingError` names settings; the others are ``--`` + the name).
_OPTION_OF_SETTING = {"n_latent": "--latent-dims", "n_components": "--components", "n_samples": "--samples",
                      "fmt": "--format", "calibration_mode": "--calibration"}


def _option_of(setting: str) -> str:
    """The command-line option a setting comes from: ``n_latent`` -> ``--latent-dims``."""
    return _OPTION_OF_SETTING.get(setting, "--" + setting.replace("_", "-"))


def _limits_for(command: str, name: str):
    return _LIMITS.get((command, name), _LIMITS.get(name))


def _bounded(command: str, param) -> None:
    """Make ``param`` (a click parameter) refuse non-finite floats and values outside :data:`_LIMITS`."""
    import math

    from gesturecli.errors import UsageError

    if (param.name or "") in _SETTINGS_OPTIONS.get(command, ()):
        return
    limits = _limits_for(command, param.name or "")
    previous = param.callback

    def check(ctx, par, value):
        values = value if isinstance(value, (list, tuple)) else [value]
        opt = max(getattr(par, "opts", None) or [par.name or "?"], key=len)
        for v in values:
            if isinstance(v, float) and not math.isfinite(v):
                raise UsageError(f"{opt} {v}: must be a finite number")
            if limits is not None and isinstance(v, (int, float)) and not isinstance(v, bool):
                lo, hi = limits
                if not lo <= v <= hi:
                    raise UsageError(f"{opt} {v}: must be between {lo:g} and {hi:g}" if isinstance(lo, float)
                                     else f"{opt} {v}: must be between {lo} and {hi}")
        return previous(ctx, par, value) if previous is not None else value

    param.callback = check


def _app_for(args: list[str]) -> typer.Typer:
    """:data:`app` with only the command ``args`` run, when they name one: building every command
    costs a short command as much as its own work. The whole tree for anything else (the root's
    help and options, an unknown command, shell completion)."""
    import copy

    name = _command_name(args)
    if name is None or any(k.startswith("_GESTURECLI_COMPLETE") for k in os.environ):
        return app
    commands = [c for c in app.registered_commands
                if (c.name or typer.main.get_command_name(c.callback.__name__)) == name]
    groups = [g for g in app.registered_groups if g.name == name]
    if not commands and not groups:
        return app
    only = copy.copy(app)
    only.registered_commands, only.registered_groups = commands, groups
    return only


def _command_name(args: list[str]) -> Optional[str]:
    """The command ``args`` run (their first word that is not an option), or None."""
    return next((a for a in args if not a.startswith("-")), None)


def _command(args: Optional[list[str]] = None):
    """The click command tree of :data:`app` (only the command ``args`` name, see :func:`_app_for`),
    every numeric option bounded (see :data:`_LIMITS`)."""
    cmd = typer.main.get_command(_app_for(args) if args is not None else app)

    def walk(group, name: str) -> None:
        for sub_name, sub in getattr(group, "commands", {}).items():
            walk(sub, sub_name)
        for param in getattr(group, "params", []):
            if not getattr(param, "is_eager", False):
                _bounded(name, param)

    walk(cmd, "")
    return cmd


class _PipeClosed(Exception):
    """The reader of standard output went away (``| head -1``): ``main`` ends quietly.

    Not an :class:`OSError`, so that click does not turn it into its own exit code 1.
    """


class _Stdout:
    """Standard output that turns a failed write (closed, disk full) into an :class:`OutputError`.

    A closed pipe becomes :class:`_PipeClosed`, which ``main`` ends quietly.
    """

    def __init__(self, stream) -> None:
        self._stream = stream

    def _fail(self, exc: Optional[OSError]):
        why = "it is closed" if exc is None else (exc.strerror or str(exc))
        return OutputError(f"cannot write to standard output: {why}")

    def write(self, text: str) -> int:
        if self._stream is None:
            raise self._fail(None)
        try:
            return self._stream.write(text)
        except BrokenPipeError:
            raise _PipeClosed() from None
        except (OSError, ValueError) as exc:
            raise self._fail(exc if isinstance(exc, OSError) else None) from exc

    def flush(self) -> None:
        if self._stream is None:
            return
        try:
            self._stream.flush()
        except BrokenPipeError:
            raise _PipeClosed() from None
        except (OSError, ValueError) as exc:
            raise self._fail(exc if isinstance(exc, OSError) else None) from exc

    def isatty(self) -> bool:
        return self._stream is not None and self._stream.isatty()

    def fileno(self) -> int:
        if self._stream is None:
            raise OSError(9, "standard output is closed")
        return self._stream.fileno()

    def __getattr__(self, name):
        return getattr(self._stream, name)


def _quiet_stdout() -> None:
    """Point file descriptor 1 at /dev/null so the interpreter's last flush cannot fail again."""
    import contextlib

    with contextlib.suppress(OSError, ValueError):
        fd = os.open(os.devnull, os.O_WRONLY)
        os.dup2(fd, 1)
        os.close(fd)


class _Failed(Exception):
    """A command returned a non-zero exit code: its outputs are not committed."""

    def __init__(self, code: int) -> None:
        super().__init__(code)
        self.code = code


_LOST_INTERRUPTS: list = []


def _unraisable(args) -> None:
    """A Ctrl-C that landed where Python cannot raise it (a finaliser): remember it, print nothing."""
    if isinstance(args.exc_value, KeyboardInterrupt):
        _LOST_INTERRUPTS.append(args.exc_value)
        return
    sys.__unraisablehook__(args)


def _show_click_error(exc) -> None:
    """A usage error of the option parser as one ``error:`` line, with where to find help."""
    ctx = getattr(exc, "ctx", None)
    hint = f" (see '{ctx.command_path} -h')" if ctx is not None else ""
    message = _one_line(" ".join(exc.format_message().split()))
    sys.stderr.write(f"error: {message}{hint}\n")


def _catch_interrupts() -> None:
    """Ctrl-C raises KeyboardInterrupt as usual, and is remembered even if a library swallows it."""
    import signal

    if signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        return  # ignored (a background job) or handled by whoever embeds us

    def on_interrupt(signum, frame):  # noqa: ARG001
        _LOST_INTERRUPTS.append(KeyboardInterrupt())
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, on_interrupt)


_PATH_OPTIONS = ("-o", "--output", "--plot", "--save-models", "--beside", "--urdf", "--joint-map",
                 "--calibration")


def _refuse_empty_paths(args: list[str]) -> None:
    """Refuse ``-o ''`` (click would read an empty path as the current folder)."""
    from gesturecli.errors import UsageError

    for prev, arg in zip(["", *args], args):
        name, eq, value = arg.partition("=")
        if (arg == "" and prev in _PATH_OPTIONS) or (eq and name in _PATH_OPTIONS and value == ""):
            raise UsageError(f"{prev if arg == '' else name} needs a file name, got ''")


_NUMPY_WARNINGS = r"(invalid value|divide by zero|overflow|underflow) encountered"


#: The environment variables OpenBLAS reads its number of threads from, in its order.
_BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS")


def _one_blas_thread() -> bool:
    """Run numpy's BLAS (OpenBLAS) on one thread, unless the user chose a number of threads.

    gesturecli's matrices are small (D + 1 <= 11 rows): OpenBLAS's thread pool costs more than it
    gives, at start-up (about 50 ms to start the pool when numpy is imported) and in every product
    (its threads spin between calls), and ``--jobs`` already runs one process per core. Results
    are the same either way. Only possible before numpy is imported; the worker processes inherit it.

    Returns
    -------
    bool
        Whether it set ``OPENBLAS_NUM_THREADS`` (:func:`main` removes it again when it returns).
    """
    if "numpy" not in sys.modules and not any(v in os.environ for v in _BLAS_THREAD_VARIABLES):
        os.environ["OPENBLAS_NUM_THREADS"] = "1"
        return True
    return False


def main(argv: list[str] | None = None) -> None:
    """Run the command line; exit with the documented code.

    Every command runs in one :func:`gesturecli.fileio.transaction`: its outputs appear together
    at its end, and none when it fails or is interrupted. numpy's BLAS runs on one thread
    (:func:`_one_blas_thread`). Called as a library, ``main`` leaves the process as it found it
    when it returns or raises :class:`SystemExit`: the SIGINT handler, ``warnings.showwarning``
    and the warning filters, ``sys.unraisablehook``, ``sys.stdout`` and the environment
    (``OPENBLAS_NUM_THREADS``) are restored.
    """
    import signal
    import threading

    set_blas = _one_blas_thread()
    sigint = signal.getsignal(signal.SIGINT)
    unraisablehook = sys.unraisablehook
    _LOST_INTERRUPTS.clear()
    try:
        with warnings.catch_warnings():  # restores showwarning and the filters
            try:
                _main(argv)
            except KeyboardInterrupt:  # before the command's own handling was in place, or after it
                sys.stderr.write("interrupted: no output was written\n")
                sys.exit(EXIT_INTERRUPTED)
    finally:
        sys.unraisablehook = unraisablehook
        if sigint is not None and threading.current_thread() is threading.main_thread() \
                and signal.getsignal(signal.SIGINT) is not sigint:
            signal.signal(signal.SIGINT, sigint)
        if set_blas:
            os.environ.pop("OPENBLAS_NUM_THREADS", None)


def _main(argv: list[str] | None) -> None:
    """Run the command in a transaction, with gesturecli's warnings, interrupts and standard output."""
    warnings.showwarning = _show_warning
    sys.unraisablehook = _unraisable
    _catch_interrupts()
    # numpy's floating-point warnings say nothing a user can act on: the values they flag are
    # checked where they matter (finite data, models checked on read) and refused with a reason.
    warnings.filterwarnings("ignore", message=_NUMPY_WARNINGS, category=RuntimeWarning)
    debug = bool(os.environ.get("GESTURECLI_DEBUG"))
    original_stdout = sys.stdout
    sys.stdout = _Stdout(sys.stdout)  # type: ignore[assignment]
    try:
        code = _run(sys.argv[1:] if argv is None else list(argv))
    except (Exception, KeyboardInterrupt) as exc:
        code = _failure_code(exc, debug)
    if isinstance(sys.stdout, _Stdout):
        sys.stdout = original_stdout
    sys.exit(code)


def _run(args: list[str]) -> int:
    """The command's exit code; its outputs are committed only when it succeeds."""
    from gesturecli import fileio

    _refuse_empty_paths(args)
    with fileio.transaction():
        rv = _command(args)(args=args, prog_name="gesturecli", standalone_mode=False)
        code = rv if isinstance(rv, int) else 0
        if _LOST_INTERRUPTS:
            raise KeyboardInterrupt
        if code != 0:  # typer returns Ctrl-C as 130: no output is committed
            raise _Failed(code)
    sys.stdout.flush()
    return code


def _interrupted() -> int:
    sys.stderr.write("interrupted: no output was written\n")
    return EXIT_INTERRUPTED


def _failure_code(exc: BaseException, debug: bool) -> int:
    """Say in one line why the command failed (re-raise with ``debug`` for a traceback); its exit code."""
    from typer import Abort, Exit

    ClickException = _click_exception()

    if isinstance(exc, _Failed):
        return _interrupted() if exc.code == EXIT_INTERRUPTED else exc.code
    if isinstance(exc, Exit):
        return exc.exit_code
    if isinstance(exc, ClickException):
        if type(exc).__name__ == "NoArgsIsHelpError":  # no arguments: the help, on stdout as with --help
            sys.stdout.write(exc.ctx.get_help() + "\n")
        else:
            _show_click_error(exc)
        return exc.exit_code
    if isinstance(exc, GestureError):
        return _gesture_error_code(exc, debug)
    if isinstance(exc, (KeyboardInterrupt, Abort)):
        return _interrupted()
    if isinstance(exc, (BrokenPipeError, _PipeClosed)):
        _quiet_stdout()
        return 0
    if isinstance(exc, MemoryError):
        sys.stderr.write("error: out of memory\n")
        return EXIT_INTERNAL
    if _LOST_INTERRUPTS:  # Ctrl-C turned into another exception by a library (matplotlib does)
        return _interrupted()
    if debug:
        raise exc
    sys.stderr.write(
        f"internal error: {type(exc).__name__}: {_one_line(exc)} "
        "(a bug in gesturecli; rerun with GESTURECLI_DEBUG=1 for the traceback and report it)\n"
    )
    return EXIT_INTERNAL


def _click_exception() -> type:
    """The base class of the option parser's errors: ``typer.TyperException``, from which the
    click that typer (0.27.2 to 0.28, pyproject.toml) carries inside derives its errors."""
    return typer.TyperException


def _gesture_error_code(exc: GestureError, debug: bool) -> int:
    """An error the user can cause: ``error: ...`` and its documented exit code."""
    if _LOST_INTERRUPTS:  # Ctrl-C turned into an error by a reader that catches everything
        code = _interrupted()
    elif debug:
        raise exc
    else:
        from gesturecli.errors import SettingError

        said = f"{_option_of(exc.parameter)} {exc.value}: {exc.reason}" if isinstance(exc, SettingError) else exc
        sys.stderr.write(f"error: {_one_line(said)}\n")
        code = exc.exit_code
    if isinstance(exc, OutputError) and "standard output" in str(exc):
        _quiet_stdout()
    return code
