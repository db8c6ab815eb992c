"""Benchmark harness: `make bench` runs every benchmarks/bench_*.py and writes docs/benchmarks.md.

Each module exposes ``run(quick: bool) -> list[dict]`` and optionally ``markdown() -> str``, a
section appended after the table (see benchmarks/README.md). Every row
compares gesturecli with an alternative measured in the same run; the ratio column is oriented so
that a value above 1 means gesturecli is better (faster, higher rate, less memory).
"""

from __future__ import annotations

import argparse
import datetime as dt
import importlib.util
import os
import platform
import statistics
import sys
import time
import traceback
from collections.abc import Callable
from pathlib import Path

HERE = Path(__file__).resolve().parent
# The benchmarks share the test suite's synthetic demonstrations (tests/synthetic.py).
sys.path.insert(0, str(HERE.parent / "tests"))


def timeit(fn: Callable[[], object], repeat: int = 5, warmup: int = 1) -> float:
    """Median wall time of ``fn()`` in seconds over ``repeat`` runs after ``warmup`` runs."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def ratio(row: dict) -> float:
    """Ratio oriented so that > 1 means gesturecli is better."""
    ours, theirs = float(row["ours"]), float(row["theirs"])
    if row.get("higher_is_better", False):
        return ours / theirs if theirs else float("inf")
    return theirs / ours if ours else float("inf")


def _fmt(value: float) -> str:
    if value == 0:
        return "0"
    if abs(value) >= 1000:
        return f"{value:,.0f}"
    if abs(value) >= 10:
        return f"{value:.1f}"
    if abs(value) >= 0.01:
        return f"{value:.3f}"
    return f"{value:.2e}"


def machine_description() -> list[str]:
    import numpy
    import scipy

    lines = [
        f"- date: {dt.datetime.now(dt.UTC).strftime('%Y-%m-%d %H:%M UTC')}",
        f"- machine: {platform.machine()}, {os.cpu_count()} cores, {platform.platform()}",
        f"- python {platform.python_version()}, numpy {numpy.__version__}, scipy {scipy.__version__}",
    ]
    from importlib.metadata import PackageNotFoundError, version

    for dist in ("scikit-learn", "h5py", "rosbags", "pybullet", "gesturecli"):
        try:
            lines[-1] += f", {dist} {version(dist)}"
        except PackageNotFoundError:
            pass
    try:
        from threadpoolctl import threadpool_info

        blas = {i.get("internal_api"): i.get("num_threads") for i in threadpool_info()}
        lines.append(f"- BLAS: {blas}")
    except Exception:  # noqa: BLE001 - optional
        pass
    return lines


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--output", type=Path, default=None, help="markdown file to write")
    parser.add_argument("--quick", action="store_true", help="smaller sizes, for a smoke run")
    parser.add_argument("--only", default="", help="comma-separated module names (e.g. core,ingest)")
    args = parser.parse_args()
    sys.path.insert(0, str(HERE))
    wanted = {w.strip() for w in args.only.split(",") if w.strip()}
    rows: list[dict] = []
    failures: list[str] = []
    sections: list[str] = []
    t_start = time.perf_counter()
    for path in sorted(HERE.glob("bench_*.py")):
        name = path.stem.removeprefix("bench_")
        if wanted and name not in wanted:
            continue
        print(f"== {path.name}", file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        try:
            spec = importlib.util.spec_from_file_location(path.stem, path)
            mod = importlib.util.module_from_spec(spec)
            sys.modules[path.stem] = mod  # so that process pools can pickle its functions
            spec.loader.exec_module(mod)
            got = mod.run(quick=args.quick)
            if hasattr(mod, "markdown"):
                sections.append(mod.markdown())
        except Exception:  # noqa: BLE001 - report and go on with the other benchmarks
            failures.append(f"{path.name}: {traceback.format_exc(limit=3)}")
            print(failures[-1], file=sys.stderr)
            continue
        for row in got:
            row.setdefault("module", name)
            rows.append(row)
            print(f"   {row['benchmark']}: {_fmt(row['ours'])} {row['unit']} vs "
                  f"{_fmt(row['theirs'])} ({row['alternative']}) -> x{ratio(row):.2f}",
                  file=sys.stderr, flush=True)
        print(f"   ({time.perf_counter() - t0:.1f} s)", file=sys.stderr)
    total = time.perf_counter() - t_start

    out = ["# Benchmarks", "",
           "Written by `make bench` (`benchmarks/run.py`); each figure is the median of several runs "
           "after a warm-up, and each is compared with an alternative measured in the same run. "
           "**ratio > 1 means gesturecli is better** (faster, higher rate or less memory).", "",
           *machine_description(), f"- total benchmark time: {total:.0f} s"
           + (" (quick mode)" if args.quick else ""), "",
           "| benchmark | gesturecli | alternative | alternative's figure | unit | ratio | note |",
           "|---|---:|---|---:|---|---:|---|"]
    for row in rows:
        out.append(f"| {row['benchmark']} | {_fmt(row['ours'])} | {row['alternative']} | "
                   f"{_fmt(row['theirs'])} | {row['unit']} | {ratio(row):.2f} | {row.get('note', '')} |")
    for section in filter(None, sections):
        out += ["", section.rstrip("\n")]
    if failures:
        out += ["", "## Failed benchmarks", ""] + [f"```\n{f}\n```" for f in failures]
    text = "\n".join(out) + "\n"
    print(text)
    if args.output:
        args.output.write_text(text)
        print(f"wrote {args.output}", file=sys.stderr)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
