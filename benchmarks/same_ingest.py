"""Whether this tree ingests the 60 sample recordings to the same bits as a git revision.

    .venv/bin/python benchmarks/same_ingest.py [REV]     (default main)

The sample data's recordings with bench_experiment.py's options, ingested by this tree's code and
by REV's (``git archive`` into a temporary folder, run in a child process), compared field by field:
time, angles, joint names, recorded, modality, gesture, source, every metadata entry (the package's
own path written as ``ROOT``) and the warnings. Prints each difference (the largest absolute one for
arrays of one shape) and exits 1 when there is any. A check for speed work that must not change a
result; not part of ``make bench``.
"""

from __future__ import annotations

import dataclasses
import pickle
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def dump(root: str, out: str) -> None:
    """Ingest the sample recordings with the code under ``root`` (this tree's sample data), pickle them."""
    sys.path[:0] = [root, root + "/benchmarks"]
    import bench_experiment as be

    from gesturecli.ingest.pipeline import ingest

    be.SAMPLE = ROOT / "sample_data"
    demos = []
    for folder in sorted(p for p in be.SAMPLE.glob("[0-9][0-9]-*") if p.is_dir()):
        for paths, opts in be._inputs(folder):
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                d = ingest(paths, gesture=folder.name, **opts).demonstration
            rec = {f.name: getattr(d, f.name) for f in dataclasses.fields(d)}
            rec["metadata"] = {k: v.replace(root + "/gesturecli", "ROOT") if isinstance(v, str) else v
                               for k, v in rec["metadata"].items()}
            rec["warnings"] = [f"{w.category.__name__}: {w.message}" for w in caught]
            demos.append((str(paths[0]), rec))
    Path(out).write_bytes(pickle.dumps(demos))


def differences(a: list, b: list) -> list[str]:
    """Each field of each demonstration that is not the same bits."""
    import numpy as np

    out = [] if len(a) == len(b) else [f"{len(a)} demonstrations against {len(b)}"]
    for (name, x), (_, y) in zip(a, b):
        for key in x:
            u, v = x[key], y[key]
            if isinstance(u, np.ndarray):
                if u.dtype != v.dtype or u.shape != v.shape or u.tobytes() != v.tobytes():
                    big = (f", max abs difference {np.nanmax(np.abs(u.astype(float) - v.astype(float))):.3g}"
                           if u.shape == v.shape else "")
                    out.append(f"{name}: {key}{big}")
            elif isinstance(u, dict):
                out += [f"{name}: metadata {k}: {u.get(k)!r} != {v.get(k)!r}" for k in sorted(set(u) | set(v))
                        if u.get(k) != v.get(k)]
            elif u != v:
                out.append(f"{name}: {key}: {u!r} != {v!r}")
    return out


def main(rev: str) -> int:
    with tempfile.TemporaryDirectory() as tmp:
        old = Path(tmp) / "rev"
        old.mkdir()
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(old)], input=archive, check=True)
        results = []
        for root in (str(old), str(ROOT)):
            out = str(Path(tmp) / f"{len(results)}.pkl")
            subprocess.run([sys.executable, __file__, "--dump", root, out], check=True)
            results.append(pickle.loads(Path(out).read_bytes()))
    diff = differences(*results)
    print("\n".join(diff) if diff else f"{len(results[1])} demonstrations: the same bits as {rev}")
    return 1 if diff else 0


if __name__ == "__main__":
    if sys.argv[1:2] == ["--dump"]:
        dump(sys.argv[2], sys.argv[3])
    else:
        sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else "main"))
