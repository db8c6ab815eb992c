"""The ``evaluate`` group: ``evaluate model``, ``evaluate protocol``, ``evaluate merge``.

Options, help, calling the library, printing; heavy modules are imported inside the commands.
"""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Annotated, Optional

import typer
from typer.core import TyperGroup

from gesturecli import defaults as D
from gesturecli.cli.common import (
    CovarianceKind,
    app,
    check_output,
    emit,
    given_options,
    note,
    parse_components,
    summary,
)
from gesturecli.errors import DataError, UsageError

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
              short_help=summary("evaluate"))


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


def _check_folder_parent(folder: Path, *inputs: Optional[Path], option: str = "--plot") -> None:
    """Refuse early an output folder that cannot be created or written into (``option`` names it)."""
    check_output(folder, *inputs, folder=True, option=option)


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
        check_output(output, model_path, *demos, text=True)
    if plot is not None:
        from gesturecli.plots import figure_format

        figure_format(plot)
        check_output(plot, model_path, *demos, option="--plot")
    model = storage.read_model(model_path)
    loaded = [storage.read_demonstration(p, fingerprint=False) for p in demos]  # scored, not learned
    result = evaluate.evaluate_demonstrations(model, loaded, names=[str(p) for p in demos],
                                              min_log_likelihood=min_loglik)
    data = {"model": str(model_path), **result.to_dict()}
    emit(display.render([display.evaluation_table(result)], fmt.value, data=data), output, quiet)
    if plot is not None:
        from gesturecli import plots

        plots.plot_reproductions({model.gesture or "model": model}, result.data, plot,
                                 title=f"{model_path}: GMR over {len(demos)} demonstration(s)")
        note(f"wrote {plot}", quiet)


def _gesture_options(gesture_opts: list[str]) -> tuple[list[tuple[str, list[Path]]], Optional[str]]:
    """``--gesture NAME=FILE,...`` options as (name, files) pairs, and the one ``--gesture NAME``
    that names the DEMO files (None without it): the options' syntax, checked here."""
    plain = [g for g in gesture_opts if "=" not in g]
    if len(plain) > 1:
        raise UsageError(f"--gesture NAME without '=' names the DEMO files and may be given once, "
                         f"got {', '.join(plain)}; use --gesture NAME=FILE,FILE for more groups")
    named = []
    for opt in gesture_opts:
        if "=" in opt:
            name, _, files = opt.partition("=")
            items = [Path(f) for f in files.split(",") if f.strip()]
            if not name.strip() or not items:
                raise UsageError(f"--gesture {opt!r}: expected NAME=FILE[,FILE...]")
            named.append((name.strip(), items))
    return named, plain[0] if plain else None


def _check_protocol_outputs(groups, method_list, plot: Optional[Path], save_models: Optional[Path]) -> None:
    """Refuse, before the work, figure and model names that clash or land on something else."""
    from gesturecli import modelsets

    if plot is not None or save_models is not None:
        modelsets.check_file_names(groups)
    if save_models is not None:
        modelsets.check_model_sets(save_models, list(groups), method_list)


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
    from gesturecli import cluster, display, evaluate, fileio, modelsets, parallel, protocol_inputs

    cluster.check_executor(executor, jobs)
    shard_of = None if shard is None else cluster.parse_shard(shard)
    method_list = evaluate.parse_methods(methods)
    if plot is not None and fig3_method not in method_list:
        raise UsageError(f"--fig3-method {fig3_method} is not among --methods {','.join(method_list)}")
    settings = evaluate.ProtocolSettings(
        steps=steps, variance=variance, n_latent=latent_dims, n_components=parse_components(components),
        kmax=kmax, n_samples=samples, sample_covariance=sample_covariance.value, seed=seed,
        reg_covar=reg_covar, tol=tol, **given_options(reg_fraction=reg_fraction, n_init=n_init))
    named = [Path(f) for g in gesture or [] for f in g.partition("=")[2].split(",") if f.strip()]  # inputs
    if output is not None:
        check_output(output, *(paths or []), *named, text=True)
    for folder, option in ((plot, "--plot"), (save_models, "--save-models")):
        if folder is not None:
            _check_folder_parent(folder, *(paths or []), *named, option=option)
    named_groups, label = _gesture_options(list(gesture or []))  # after the outputs' checks, as always
    if not paths and not named_groups and label is None:
        raise DataError("no demonstration given: pass DEMO files, folders, or --gesture NAME=FILE,...")
    groups = protocol_inputs.protocol_groups(list(paths or []), named_groups, gesture=label, shard=shard_of)
    _check_protocol_outputs(groups, method_list, plot, save_models)
    with cluster.executor_context(executor) as pool, display.progress(quiet) as bar:  # reports its steps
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
        note(f"wrote {len(written)} figures in {plot}", quiet)
    if save_models is not None:
        from gesturecli.recognition import calibrated

        count = modelsets.write_model_sets(save_models, {g: {m: [calibrated(x) for x in r.models[m]]
                                                           for m in r.methods}
                                                       for g, r in summary.results.items()})
        note(f"wrote {count} models in {save_models}", quiet)
    timings = summary.timings()
    note("; ".join(f"{m}: {t['update_seconds']:.3f} s for {t['n_updates']} updates"
                    for m, t in timings.items()), quiet)


def _emit_summary(summary, fmt: OutputFormat, output: Optional[Path], quiet: bool) -> None:
    """The protocol's tables (or JSON, or CSV) to a file or stdout."""
    from gesturecli import display

    text = display.render(display.protocol_tables(summary), fmt.value, data=summary.to_dict(),
                          csv_table=display.protocol_long_table(summary))
    emit(text, output, quiet)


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
        check_output(output, *results, text=True)
    if plot is not None:
        _check_folder_parent(plot, *results)
    summary = evaluate.merge_summaries([
        (str(p), evaluate.summary_from_results(str(p), storage.read_protocol_results(p))) for p in results])
    _emit_summary(summary, fmt, output, quiet)
    if plot is not None:
        from gesturecli import plots

        fileio.make_output_folder(plot)
        written = plots.plot_over_gestures(summary, plot, fmt=plot_format.value, spread=spread.value)
        note(f"wrote {len(written)} figures in {plot}", quiet)

