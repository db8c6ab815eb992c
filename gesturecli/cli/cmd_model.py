"""The commands on models: ``fit``, ``info``, ``update``, ``classify``, ``spot``.

Options, help, calling the library, printing; heavy modules are imported inside the commands.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from gesturecli import defaults as D
from gesturecli.cli.common import (
    ALIGN_HELP,
    Alignment,
    CovarianceKind,
    Method,
    app,
    check_input,
    check_output,
    emit,
    given_options,
    note,
    option_group,
    parse_components,
    summary,
)
from gesturecli.errors import EXIT_NOT_RECOGNISED

# ----------------------------------------------------------------------------- fit


@app.command(
    short_help=summary("fit"),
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
    align: Annotated[Alignment, typer.Option(help=ALIGN_HELP + "; the model keeps it for its updates and "
                                             "classifications.")] = Alignment(D.DEFAULT_ALIGNMENT),
    residual: Annotated[bool, typer.Option(
        "--ppca/--no-ppca", help="Probabilistic PCA: keep the residual variance off the latent space, so "
        "that L counts postures off it (--no-ppca: the paper's plain PCA).")] = D.DEFAULT_RESIDUAL,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Print nothing on success.")] = False,
) -> None:
    """Fit a gesture model (PCA latent space + GMM, K by BIC) on demonstrations."""
    from gesturecli import model as gm
    from gesturecli import recognition, storage

    check_output(output, *demos)
    settings = D.FitSettings(
        steps=steps, variance=variance, n_latent=latent_dims, n_components=parse_components(components),
        kmax=kmax, seed=seed, reg_covar=reg_covar, tol=tol, max_iter=max_iter, alignment=align.value,
        residual=residual,
        **given_options(reg_fraction=reg_fraction, n_init=n_init))
    loaded = [storage.read_demonstration(p) for p in demos]
    model = recognition.calibrated(gm.fit_model(loaded, settings, gesture=gesture,
                                                joints=joints.split(",") if joints is not None else None))
    storage.write_model(model, output)
    note(
        f"wrote {output}: {len(model.joint_names)} joints, {model.n_latent} latent dims "
        f"({100 * model.latent.retained_variance:.1f}% variance), K = {model.n_components}, "
        f"N = {model.n_points} from {model.n_demonstrations} demonstration(s)",
        quiet,
    )


# ----------------------------------------------------------------------------- info


@app.command(
    short_help=summary("info"),
    epilog="Example: gesturecli info wave.h5 --json | jq .n_components")
def info(
    model_path: Annotated[Path, typer.Argument(metavar="MODEL", help="Model file (.h5).")],
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON for scripts.")] = False,
) -> None:
    """Summarise a model: joints, latent space, K, BIC table, N, history."""
    from gesturecli import display, storage

    model = storage.read_model(model_path)
    if as_json:
        emit(display.to_json(display.model_summary(model, str(model_path))))
    else:
        display.print_model_info(model, str(model_path))


# ----------------------------------------------------------------------------- update


@app.command(
    short_help=summary("update"),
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
        help=ALIGN_HELP + " (default: the model's; recorded in its history).")] = None,
    grow: Annotated[bool, typer.Option(
        "--grow/--no-grow", help="Add components, as many as BIC says, to learn a demonstration the model "
                                 "does not recognise (with --force; not when fit fixed K); recorded in the "
                                 "history.")] = D.DEFAULT_GROW,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Print nothing on success.")] = False,
) -> None:
    """Refine a model with one new demonstration, without any past one (paper 2.5)."""
    from gesturecli import incremental, recognition, storage

    target = output if output is not None else model_path
    if output is None:  # MODEL is read before it is replaced: an unusable one is an input error (exit 3)
        check_input(model_path, "model")
    check_output(target, demo_path, option="-o" if output is not None else "MODEL")
    demo = storage.read_demonstration(demo_path)
    with storage.locked(target):  # the file written: with -o, the input's folder may be read-only
        model = storage.read_model(model_path)
        new_model, report = incremental.update_model(
            model, demo, method.value, alpha=alpha, n_samples=samples, seed=seed, force=force,
            min_log_likelihood=min_loglik, sample_covariance=sample_covariance.value,
            alignment=align.value if align is not None else None, grow=grow,
        )
        storage.write_model(recognition.calibrated(new_model), target)
    extra = ""
    if report.alpha is not None:
        copies = f"{report.n_copies} of {report.n_samples}"
        if report.copy_weight != 1.0:
            copies = f"1 of weight {report.copy_weight:.4f} beside {report.n_samples}"
            note(f"note: n alpha = {samples} x {report.alpha:.4f} rounds to 0 copies; the new demonstration "
                  f"enters as one copy of weight {report.copy_weight:.4f} beside n = {report.n_samples} "
                  "generated trajectories, so that its share is alpha", quiet)
        extra = f", alpha = {report.alpha:.4f}, n1 = {copies}"
    if report.filled_joints:
        extra += f", filled from the model: {', '.join(report.filled_joints)}"
    if report.components_added:
        extra += f", K {report.components_before} -> {new_model.n_components} (components grown, BIC)"
    if report.forced:
        note(f"warning: forced update: L = {report.log_likelihood_before:.2f} is below the "
              f"threshold {report.threshold:.2f}")
    note(
        f"updated {target} ({report.method}{extra}): L of the new demonstration "
        f"{report.log_likelihood_before:.3f} -> {report.log_likelihood_after:.3f}; "
        f"N = {new_model.n_points} from {new_model.n_demonstrations} demonstrations",
        quiet,
    )


# ----------------------------------------------------------------------------- batches of classify and spot

BatchOption = Annotated[Optional[list[Path]], typer.Option(
    "--batch", metavar="FILE|FOLDER", help="Score every recording of FILE or FOLDER (repeatable) instead "
    "of one: the arguments are then all models, the output one row (or --json line) per recording, "
    "sorted by path.")]
JobsOption = Annotated[Optional[int], typer.Option(
    "--jobs", "-j", min=1, help="With --batch: recordings scored at the same time, one process each; "
    "results as with 1 [default: the number of cores].")]
ExecutorOption = Annotated[str, typer.Option(
    "--executor", metavar="local|dask://HOST:PORT", help="With --batch: where the recordings are scored: "
    "'local', --jobs processes here, or the Dask cluster whose scheduler is HOST:PORT (needs "
    "gesturecli[dask]); results as with --jobs 1.")]
ShardOption = Annotated[Optional[str], typer.Option(
    "--shard", metavar="I/N", help="With --batch: score only shard I of N, the I-th of N contiguous blocks "
    "of the recordings sorted by path (for job arrays; the N outputs in order are the whole run's).")]
OutputOption = Annotated[Optional[Path], typer.Option(
    "-o", "--output", help="With --batch: write the output here (atomically) instead of stdout.")]


#: The options above, declared once for ``classify`` and ``spot`` (``batch_given`` in their signatures).
_BATCH_OPTIONS = {
    "batch": (BatchOption, None), "jobs": (JobsOption, None), "executor": (ExecutorOption, "local"),
    "shard": (ShardOption, None), "output": (OutputOption, None),
}
batch_option_group = option_group("batch_given", _BATCH_OPTIONS)


def _single(paths: list[Path], what: str, given: dict) -> tuple[Path, list[Path]]:
    """Without --batch: the recording and the models of the arguments; the batch options refused."""
    from gesturecli.errors import UsageError

    refused = [f"{name} {given[key]}" for name, key in (("--jobs", "jobs"), ("--shard", "shard"), ("-o", "output"))
               if given[key] is not None]
    refused += [f"--executor {given['executor']}"] if given["executor"] != "local" else []
    if refused:
        raise UsageError(f"{', '.join(refused)}: only with --batch (many recordings); one {what} is "
                         "scored here, in this process")
    if len(paths) < 2:
        raise UsageError(f"give the {what} then at least one MODEL (file or folder), or --batch "
                         f"FILE|FOLDER and the models")
    return paths[0], paths[1:]


def _batch_plan(given: dict, models: list[Path]):
    """With --batch, before any work: the options checked, the recordings (of this shard), the models read."""
    from gesturecli import batch as batching
    from gesturecli import cluster, storage

    shard, output = given["shard"], given["output"]
    cluster.check_executor(given["executor"], given["jobs"])
    shard_of = None if shard is None else cluster.parse_shard(shard)
    recordings = batching.recordings(given["batch"])
    if shard_of is not None:
        recordings = batching.shard(recordings, *shard_of)
    model_paths = storage.find_models(models)
    if output is not None:
        check_output(output, *recordings, *model_paths, text=True)
    return recordings, [(str(p), storage.read_model(p)) for p in model_paths]


def _jobs(jobs: Optional[int]) -> int:
    """--jobs, or the number of cores."""
    from gesturecli import parallel

    return parallel.available_cores() if jobs is None else jobs


# ----------------------------------------------------------------------------- classify


@app.command(
    short_help=summary("classify"),
    epilog=(
        "Example: gesturecli classify new.h5 models/ --json\n\n"
        "Many: gesturecli classify --batch demos/ models/ --json -o scores.jsonl\n\n"
        f"Exit code 0 when the best model recognises the demonstration, {EXIT_NOT_RECOGNISED} "
        "when no model does (--batch: for at least one demonstration)."
    )
)
@batch_option_group
def classify(
    paths: Annotated[list[Path], typer.Argument(
        metavar="DEMO MODEL...", help="The demonstration to recognise, then model files or folders of them "
        "(with --batch: models only).")],
    min_loglik: Annotated[Optional[float], typer.Option(
        "--min-loglik", help="Threshold for every model (default: each model's own).")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON for scripts (with --batch: one line per "
                                          "demonstration).")] = False,
    align: Annotated[Optional[Alignment], typer.Option(help=ALIGN_HELP + " (default: each model's).")] = None,
    batch_given: Optional[dict] = None,  # _BATCH_OPTIONS, in a dict (batch_option_group)
) -> None:
    """Score a demonstration under each model (average log-likelihood, eq. 3), best first."""
    from gesturecli import display, recognition, storage

    alignment = align.value if align is not None else None
    if batch_given["batch"] is not None:
        return _classify_batch(batch_given, paths, min_loglik, alignment, as_json)
    demo_path, models = _single(paths, "DEMO", batch_given)
    demo = storage.read_demonstration(demo_path, fingerprint=False)
    loaded = [(str(p), storage.read_model(p)) for p in storage.find_models(models)]
    scores = recognition.classify(demo, loaded, min_log_likelihood=min_loglik, alignment=alignment)
    gestures = {name: m.gesture for name, m in loaded}
    if as_json:
        emit(display.to_json(display.scores_summary(str(demo_path), scores, gestures)))
    else:
        display.print_scores(str(demo_path), scores, gestures)
    if not scores[0].recognised:
        raise typer.Exit(EXIT_NOT_RECOGNISED)


def _classify_batch(given: dict, models, min_loglik, alignment, as_json) -> None:
    """``classify --batch``: every recording scored (in --jobs processes or on the cluster), one row or line each."""
    from gesturecli import batch as batching
    from gesturecli import cluster, display, display_batch

    recordings, loaded = _batch_plan(given, models)
    with cluster.executor_context(given["executor"]) as pool:
        results = batching.classify_recordings(recordings, loaded, min_loglik, alignment,
                                               jobs=_jobs(given["jobs"]), executor=pool)
    gestures = {name: m.gesture for name, m in loaded}
    summaries = [display.scores_summary(str(p), scores, gestures) for p, scores in zip(recordings, results)]
    emit(display_batch.json_lines(summaries) if as_json else display_batch.classify_batch_text(summaries),
         given["output"])
    if not all(scores[0].recognised for scores in results):
        raise typer.Exit(EXIT_NOT_RECOGNISED)


# ----------------------------------------------------------------------------- spot


@app.command(
    "spot",
    short_help=summary("spot"),
    epilog=(
        "Example: gesturecli spot session.h5 models/ --json\n\n"
        "Many: gesturecli spot --batch takes/ models/ --shard 3/10 --json -o spot-3.jsonl\n\n"
        f"Exit code 0 when a gesture is found, {EXIT_NOT_RECOGNISED} when none is (--batch: in "
        "at least one recording)."
    ),
)
@batch_option_group
def spot_command(
    paths: Annotated[list[Path], typer.Argument(
        metavar="RECORDING MODEL...", help="Long demonstration to search (.h5 or .csv; ingest it with "
        "--steps 0), then model files or folders of them (with --batch: models only).")],
    min_loglik: Annotated[Optional[float], typer.Option(
        "--min-loglik", help="Threshold for every model (default: each model's own, as classify).")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON for scripts (with --batch: one line per "
                                          "recording).")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No speed note on stderr.")] = False,
    batch_given: Optional[dict] = None,  # _BATCH_OPTIONS, in a dict (batch_option_group)
) -> None:
    """Find where known gestures happen in a long recording (sliding windows scored with L, eq. 3)."""
    import time

    from gesturecli import display, spotting, storage

    if batch_given["batch"] is not None:
        return _spot_batch(batch_given, paths, min_loglik, as_json, quiet)
    recording, models = _single(paths, "RECORDING", batch_given)
    demo = storage.read_demonstration(recording, fingerprint=False)
    loaded = [(str(p), storage.read_model(p)) for p in storage.find_models(models)]
    began = time.perf_counter()
    found, windows = spotting.spot(demo, loaded, min_log_likelihood=min_loglik)
    took = time.perf_counter() - began
    summary = display.detections_summary(str(recording), demo.duration, found, len(loaded), windows)
    if as_json:
        emit(display.to_json(summary))
    else:
        display.print_detections(summary)
    note(f"scored {windows} windows of {len(loaded)} model(s) over {demo.duration:.1f} s of recording in "
          f"{took:.2f} s ({demo.duration / max(took, 1e-9):.0f} s of recording per second)", quiet)
    if not found:
        raise typer.Exit(EXIT_NOT_RECOGNISED)


def _spot_batch(given: dict, models, min_loglik, as_json, quiet) -> None:
    """``spot --batch``: every recording searched (in --jobs processes or on the cluster), one table or line each."""
    import time

    from gesturecli import batch as batching
    from gesturecli import cluster, display, display_batch

    recordings, loaded = _batch_plan(given, models)
    began = time.perf_counter()
    with cluster.executor_context(given["executor"]) as pool:
        results = batching.spot_recordings(recordings, loaded, min_loglik, jobs=_jobs(given["jobs"]),
                                           executor=pool)
    took = time.perf_counter() - began
    summaries = [display.detections_summary(r.recording, r.duration, r.detections, len(loaded), r.windows)
                 for r in results]
    emit(display_batch.json_lines(summaries) if as_json else display_batch.spot_batch_text(summaries),
         given["output"], quiet)
    seconds = sum(r.duration for r in results)
    note(f"scored {sum(r.windows for r in results)} windows of {len(loaded)} model(s) over {len(results)} "
          f"recording(s), {seconds:.1f} s in all, in {took:.2f} s ({seconds / max(took, 1e-9):.0f} s of "
          "recording per second)", quiet)
    if not all(r.detections for r in results):
        raise typer.Exit(EXIT_NOT_RECOGNISED)
