"""The whole paper experiment end to end on the committed sample data.

Ten gestures, six demonstrations each (three motion-sensor recordings, three kinesthetic ones, in
their real formats), ingested by the real readers as ``make demo`` does, then the evaluation
protocol with the three methods (batch, direct, generative) on every core
(``evaluate protocol --jobs``, the default). Compared in the same run with the same experiment
written the obvious way (benchmarks/reference_experiment.py: rosbags' AnyReader for reading,
scikit-learn's GaussianMixture for every batch model, one process), and with gesturecli on one
process (``--jobs 1``).
"""

from __future__ import annotations

import os
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SAMPLE = ROOT / "sample_data"
#: The figure before issue 14 (docs/benchmarks.md of 2026-12-13, with n_init 1): ingest 5.7 s +
#: protocol 6.4 s.
BEFORE_SECONDS = 12.0
#: Whether the last :func:`run` was the quick one (:func:`markdown` measures the same gestures).
_QUICK = False


def _inputs(folder: Path) -> list[tuple[list[Path], dict]]:
    """The six recordings of a gesture folder and their ingest options, as in mk/demo.mk."""
    sensors = {"trim_still": True, "calibration_frames": 40, "heading": "world"}
    xsens = dict(sensors, skeleton=SAMPLE / "xsens-sensors.toml")
    return [
        ([folder / "1-imu"], sensors),
        ([folder / "2-xsens"], xsens),
        ([folder / "3-imu.bag"], sensors),
        ([folder / "4-joints.bag"], {"trim_still": True}),
        ([folder / "5-joints"], {"trim_still": True}),
        ([folder / "6-joints.bag"], {"trim_still": True}),
    ]


def ingest_one(job: tuple[list[Path], dict, str]):
    """One recording's demonstration (a module-level function: the process pool pickles it)."""
    from gesturecli.ingest.pipeline import ingest

    paths, opts, gesture = job
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ingest(paths, gesture=gesture, **opts).demonstration


def ingest_sample_data(quick: bool = False, jobs: int = 1) -> tuple[list[Path], dict, float]:
    """The gesture folders, their ingested demonstrations and the ingest's wall time.

    ``jobs`` recordings at a time, each in its own process (what ``make -j`` does with
    mk/demo.mk's one ``gesturecli ingest`` per recording).
    """
    from gesturecli.parallel import ordered_map

    folders = sorted(p for p in SAMPLE.glob("[0-9][0-9]-*") if p.is_dir())[: 3 if quick else None]
    work = [(paths, opts, f.name) for f in folders for paths, opts in _inputs(f)]
    demos: list = []
    t0 = time.perf_counter()
    # Imported here, once, as `gesturecli ingest --jobs` has it when it forks its workers (and as the
    # reference imports rosbags once, inside its time); else each worker would import it again.
    import gesturecli.ingest.pipeline  # noqa: F401
    ordered_map(ingest_one, work, jobs, lambda _, d: demos.append(d))
    seconds = time.perf_counter() - t0
    groups = {f.name: [d for (_, _, g), d in zip(work, demos) if g == f.name] for f in folders}
    return folders, groups, seconds


def cpu_seconds() -> float:
    """CPU time of this process and of its finished children (the worker processes), seconds."""
    import resource

    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + children.ru_utime + children.ru_stime


def _protocol_seconds(groups: dict, settings, jobs: int):
    """Wall and CPU seconds of the three-method protocol, and its summary."""
    from gesturecli.evaluate import run_protocols

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0, c0 = time.perf_counter(), cpu_seconds()
        summary = run_protocols(groups, ("batch", "direct", "generative"), settings, jobs=jobs)
        return time.perf_counter() - t0, cpu_seconds() - c0, summary


def run(quick: bool = False) -> list[dict]:
    from reference_experiment import run_reference

    from gesturecli.evaluate import ProtocolSettings
    from gesturecli.parallel import available_cores

    global _QUICK
    _QUICK = quick  # for markdown(): the same gestures
    cores = available_cores()
    folders, groups, t_ingest = ingest_sample_data(quick, jobs=cores)
    if not folders:
        return []
    c0 = cpu_seconds()
    ingest_sample_data(quick, jobs=1)  # the CPU row's: one process, as the reference
    t_ingest_cpu = cpu_seconds() - c0
    settings = ProtocolSettings(seed=1)
    load = os.getloadavg()[0]
    t_all, _, summary = _protocol_seconds(groups, settings, cores)
    t_one, cpu_one, _ = _protocol_seconds(groups, settings, 1)
    c0 = cpu_seconds()
    ref = run_reference(folders, groups, settings)
    cpu_ref = cpu_seconds() - c0
    same_k = sum(ref["results"][g]["K"] == r.n_components for g, r in summary.results.items())
    n, n_files = len(folders), sum(len(d) for d in groups.values())
    ours = t_ingest + t_all
    return [
        {"benchmark": f"paper experiment: ingest {n_files} recordings + protocol, {n} gestures x 6 demos, "
                      f"3 methods (--jobs {cores})", "ours": ours,
         "alternative": "the same written with rosbags AnyReader + scikit-learn GaussianMixture "
                        "(benchmarks/reference_experiment.py)",
         "theirs": ref["read"] + ref["protocol"], "unit": "s",
         "note": f"ingest {t_ingest:.1f} s ({cores} recordings at a time), protocol {t_all:.1f} s; "
                 f"reference: reading only {ref['read']:.1f} s ({ref['messages']} messages), "
                 f"protocol {ref['protocol']:.1f} s; "
                 f"same K by BIC for {same_k}/{n} gestures; before issue 14: {BEFORE_SECONDS} s "
                 f"(n_init 1), now {ours / BEFORE_SECONDS:.2f}x that"},
        {"benchmark": f"paper experiment's protocol, {n} gestures, 3 methods: --jobs {cores}",
         "ours": t_all, "alternative": "--jobs 1 (one process)", "theirs": t_one, "unit": "s",
         "note": f"results identical (tests/test_evaluate_parallel.py); load average {load:.1f} on "
                 f"{cores} cores at the start (other work on the machine takes the second core)"},
        {"benchmark": f"paper experiment's reading + protocol, {n} gestures, 3 methods: CPU time, one process",
         "ours": t_ingest_cpu + cpu_one, "alternative": "the reference's CPU time (one process)",
         "theirs": cpu_ref, "unit": "s",
         "note": "CPU seconds do not depend on the machine's load as wall times do"},
    ]


def markdown() -> str:
    """The section under the table: where gesturecli's run of the experiment spends its CPU
    (benchmarks/experiment_costs.py, in a fresh process)."""
    import experiment_costs

    return experiment_costs.markdown(experiment_costs.measure(_QUICK))
