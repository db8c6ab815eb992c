"""Where the paper experiment's CPU time goes, in one fresh process (the section under the table).

``bench_experiment.py`` times the whole experiment against the reference; this splits gesturecli's
own run of it into what a process pays once (imports) and what grows with the work (reading the
60 recordings, the protocol's EM, k-means starts and recognition calibration), so that the
experiment's ratio can be read as a cost model: with ``--jobs N`` the wall time is at least the
imports of one process plus the rest over N.

Run alone: ``python benchmarks/experiment_costs.py`` prints the breakdown as JSON. It measures
CPU seconds (``time.process_time``) of one process, which the machine's load moves less than
wall times; the protocol's parts are timed by wrapping the library's own functions in this
process only (the figures include the wrappers' few microseconds per call).
"""

from __future__ import annotations

import importlib
import json
import subprocess
import sys
import time
import warnings
from pathlib import Path

HERE = Path(__file__).resolve().parent

#: The modules an ingest worker imports before its first recording of the sample data, beyond
#: ``gesturecli.ingest.pipeline`` (which the calling process has imported before it forks).
_READER_IMPORTS = {
    "scipy.spatial (Rotation, Slerp)": ("scipy.spatial.transform",),
    "rosbags' readers": ("rosbags.highlevel", "rosbags.rosbag1", "rosbags.rosbag2"),
    "gesturecli's readers and retargeting": (
        "gesturecli.ingest.bagreader", "gesturecli.ingest.imuraw", "gesturecli.ingest.jointraw",
        "gesturecli.ingest.rosbag", "gesturecli.ingest.xsens", "gesturecli.retarget.stage",
        "gesturecli.robot.urdf"),
}


def _wrap(counters: dict, module, name: str, key: str, count=None) -> None:
    """Replace ``module.name`` wherever gesturecli imported it by a wrapper adding its CPU time to ``counters``."""
    fn = getattr(module, name)

    def timed(*args, **kwargs):
        t0 = time.process_time()
        out = fn(*args, **kwargs)
        counters[key]["seconds"] += time.process_time() - t0
        counters[key]["calls"] += 1
        if count is not None:
            for k, v in count(args, out).items():
                counters[key][k] = counters[key].get(k, 0) + v
        return out

    for mod in list(sys.modules.values()):
        if getattr(mod, "__name__", "").startswith("gesturecli") and getattr(mod, name, None) is fn:
            setattr(mod, name, timed)


def _em_counts(args, results) -> dict:
    """Starts, start-iterations and component-iterations of one ``em_starts`` call."""
    inits = args[1]
    runs = [(g.n_components, r.n_iter) for g, r in zip(inits, results) if hasattr(r, "n_iter")]
    return {"starts": len(inits), "start_iterations": sum(i for _, i in runs),
            "component_iterations": sum(k * i for k, i in runs),
            "lockstep_iterations": max((i for _, i in runs), default=0)}


def cost_breakdown(quick: bool = False) -> dict:
    """CPU seconds of each part of the experiment in this process (call it in a fresh one); ``quick``:
    the first three gestures, as ``bench_experiment.run(quick=True)``."""
    sys.path.insert(0, str(HERE))
    warnings.simplefilter("ignore")
    out: dict = {"imports": {}}
    t0 = time.process_time()
    import gesturecli.ingest.pipeline  # noqa: F401
    out["imports"]["gesturecli.ingest.pipeline (before the pool forks)"] = time.process_time() - t0
    for label, modules in _READER_IMPORTS.items():
        t0 = time.process_time()
        for m in modules:
            importlib.import_module(m)
        out["imports"][label] = time.process_time() - t0
    from bench_experiment import ingest_sample_data

    t0 = time.process_time()
    folders, groups, _ = ingest_sample_data(quick, jobs=1)
    out["read"] = {"seconds": time.process_time() - t0, "recordings": sum(len(d) for d in groups.values())}
    t0 = time.process_time()
    import gesturecli.evaluate_protocol as protocol
    import gesturecli.gmm_em as em
    import gesturecli.gmm_kmeans as kmeans
    import gesturecli.recognition as recognition
    out["imports"]["the protocol (before the pool forks)"] = time.process_time() - t0
    parts = {k: {"seconds": 0.0, "calls": 0} for k in ("EM", "k-means starts", "recognition calibration")}
    _wrap(parts, em, "em_starts", "EM", _em_counts)
    _wrap(parts, kmeans, "kmeans_starts", "k-means starts")
    _wrap(parts, recognition, "predicted_repetition_parts", "recognition calibration")
    t0 = time.process_time()
    protocol.run_protocols(groups, ("batch", "direct", "generative"), protocol.ProtocolSettings(seed=1), jobs=1)
    out["protocol"] = {"seconds": time.process_time() - t0, "gestures": len(groups), "parts": parts}
    return out


def measure(quick: bool = False) -> dict:
    """:func:`cost_breakdown` in a fresh interpreter (so that its imports are counted)."""
    done = subprocess.run([sys.executable, str(Path(__file__).resolve()), *(["--quick"] if quick else [])],
                          capture_output=True, text=True, check=True)
    return json.loads(done.stdout)


def markdown(costs: dict) -> str:
    """The section of docs/benchmarks.md: the breakdown and what it bounds."""
    imports = costs["imports"]
    per_worker = sum(v for k, v in imports.items() if "before the pool forks" not in k)
    read, proto = costs["read"], costs["protocol"]
    em = proto["parts"]["EM"]
    rows = [f"| import: {k} | {v:.3f} |" for k, v in imports.items()]
    rows.append(f"| reading {read['recordings']} recordings (after the imports) | {read['seconds']:.3f} |")
    rows.append(f"| protocol, {proto['gestures']} gestures x 3 methods | {proto['seconds']:.3f} |")
    rows += [f"| - of which {k} ({v['calls']} calls) | {v['seconds']:.3f} |" for k, v in proto["parts"].items()]
    rest = proto["seconds"] - sum(v["seconds"] for v in proto["parts"].values())
    rows.append(f"| - of which the rest (GMR, PCA, tables of L, completion) | {rest:.3f} |")
    floor2 = per_worker + (read["seconds"] + proto["seconds"]) / 2
    return "\n".join([
        "## Where the paper experiment's time goes", "",
        "CPU seconds of gesturecli's run of the experiment in one fresh process "
        "(`benchmarks/experiment_costs.py`, measured in the same `make bench` run as the table):", "",
        "| part | CPU s |", "|---|---:|", *rows, "",
        f"EM: {em.get('starts', 0)} starts in {em['calls']} loops, {em.get('start_iterations', 0):,} "
        f"start-iterations, {em.get('component_iterations', 0):,} component-iterations "
        f"({1e6 * em['seconds'] / max(em.get('component_iterations', 1), 1):.2f} us each).", "",
        f"Each ingest worker imports the readers' libraries itself ({per_worker:.2f} s here), so with "
        f"`--jobs 2` the experiment takes at least {per_worker:.2f} + ({read['seconds']:.2f} + "
        f"{proto['seconds']:.2f}) / 2 = {floor2:.2f} s on this machine, however the work is shared "
        "between the two processes.",
    ]) + "\n"


if __name__ == "__main__":
    print(json.dumps(cost_breakdown(quick="--quick" in sys.argv[1:])))
