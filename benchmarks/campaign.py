"""The bad-input campaign's figures (issue 16): ``python benchmarks/campaign.py [--random N] [--kills 50]``.

Runs every case of ``tests/campaign.py`` through the real CLI (plus ``--random`` generated
option-value and output-name cases), then kill trials: ``--kills`` times ``kill -9`` of a running
``update`` (then one more update, which takes the model's lock and removes stale temporaries)
and of a running ``evaluate protocol`` with JSON, figures and saved models. Prints, per command,
the cases run and the cases with a traceback or internal error, a damaged input, a partial
output, a stray temporary or another problem (wrong code, message, leaked warning). Not part
of ``make bench``: it measures correctness, not speed. Issue 29's columns count the runs that
crashed by a signal, did not answer (hang), ran out of memory, showed the secret file's content
(disclosure), wrote NaN, or had PyBullet's lines on standard output.
"""

from __future__ import annotations

import argparse
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter, defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from campaign import CASES, IS_ROOT, TEMP, Case, build_fixture, judge, prepare  # noqa: E402

NUMBERS = ["-1", "0", "1", "2", "-0", "nan", "inf", "-inf", "1e400", "1e308", str(2**64), str(2**64 - 1),
           "1000000000", "0.5", "x", ""]
OPTIONS = {
    "fit": (("fit", "d1.h5", "d2.h5", "-o", "o.h5", "--steps", "30", "-q"),
            ("--seed", "--max-iter", "--tol", "--reg-covar", "--variance", "--kmax", "--steps", "--latent-dims",
             "--components")),
    "update": (("update", "m.h5", "d3.h5", "--method", "generative", "-q", "-o", "o.h5"),
               ("--seed", "--samples", "--alpha", "--min-loglik")),
    "reproduce": (("reproduce", "m.h5", "-o", "r.csv", "-q"), ("--steps",)),
    "render": (("render", "d1.csv", "-o", "r.gif", "--size", "32x24", "--frames", "2", "-q"),
               ("--fps", "--frames", "--camera-yaw", "--camera-pitch", "--camera-distance", "--camera-height",
                "--steps", "--size")),
    "classify": (("classify", "d1.h5", "m.h5"), ("--min-loglik",)),
    "ingest": (("ingest", "d1.csv", "-o", "o.h5", "-q", "--format", "joint-csv"),
               ("--steps", "--max-gap", "--rate", "--calibration-frames")),
}
NAMES = ["", "-", ".", "..", "m.h5", "d1.csv", "link.h5", "hard.csv", "fifo.csv", "sock.csv", "frames", "frames/",
         "no/x.csv", "n" * 255, "n" * 256, " ", "a\nb.csv", "ü.csv", "ro/x.csv", "mine", "protected.txt"]


def random_cases(n: int, seed: int) -> list[Case]:
    rng = random.Random(seed)
    out = []
    for i in range(n):
        if rng.random() < 0.75:
            cmd = rng.choice(sorted(OPTIONS))
            base, opts = OPTIONS[cmd]
            opt, val = rng.choice(opts), rng.choice(NUMBERS)
            out.append(Case(f"random {i}: {cmd} {opt} {val!r}", (*base, opt, val), -1, outputs=("o.h5", "r.csv",
                                                                                                 "r.gif")))
        else:
            name = rng.choice(NAMES)
            cmd = rng.choice([("reproduce", "m.h5", "-q", "-o"), ("evaluate", "m.h5", "d1.h5", "-q", "-o"),
                              ("fit", "d1.h5", "--steps", "30", "-q", "-o")])
            out.append(Case(f"random {i}: {cmd[0]} -o {name!r}", (*cmd, name), -1, outputs=(name.rstrip("/"),)))
    return out


def _kill_trials(base: Path, work: Path, n: int, args: tuple[str, ...], delays: tuple[float, float],
                 seed: int, sig: int = signal.SIGKILL) -> dict:
    rng = random.Random(seed)
    prepare(base, work)
    env = dict(os.environ)
    env.pop("GESTURECLI_DEBUG", None)
    temps_seen = 0
    damaged = 0
    partial = 0
    tracebacks = 0
    codes: Counter = Counter()
    for _ in range(n):
        proc = subprocess.Popen([sys.executable, "-m", "gesturecli", *args], cwd=work, env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        time.sleep(rng.uniform(*delays))
        proc.send_signal(sig)
        _, err = proc.communicate()
        if sig == signal.SIGINT:
            codes[proc.returncode] += 1
            tracebacks += "Traceback" in err or "internal error" in err
        temps_seen += sum(1 for e in os.listdir(work) if TEMP.match(e))
        check = subprocess.run([sys.executable, "-m", "gesturecli", "info", "m.h5", "--json"], cwd=work,
                               capture_output=True, text=True, env=env)
        damaged += check.returncode != 0
        if args[0] == "evaluate":
            outs = [o for o in ("p.json", "figs", "sm") if (work / o).exists()]
            partial += 0 < len(outs) < 3
            for o in outs:
                shutil.rmtree(work / o) if (work / o).is_dir() else (work / o).unlink()
    # one more run to its end (it takes the model's lock, or writes the same outputs):
    # it removes the temporaries the killed runs left beside its outputs
    subprocess.run([sys.executable, "-m", "gesturecli", *args], cwd=work, env=env, capture_output=True)
    stray = sum(1 for e in os.listdir(work) if TEMP.match(e))
    out = {"trials": n, "temporaries right after the signal (sum)": temps_seen, "models damaged": damaged,
           "partial outputs": partial, "stray temporaries at the end": stray}
    if sig == signal.SIGINT:
        out.update({"exit codes": dict(codes), "tracebacks": tracebacks})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--random", type=int, default=0, help="extra random cases (option values, output names)")
    ap.add_argument("--kills", type=int, default=50, help="kill -9 trials of update and of evaluate protocol")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        base = build_fixture(Path(tmp) / "base")
        cases = [c for c in CASES if not (c.root_skip and IS_ROOT)] + random_cases(args.random, args.seed)
        per: dict[str, Counter] = defaultdict(Counter)
        failures = []
        for i, case in enumerate(cases):
            work = prepare(base, Path(tmp) / f"w{i}")
            v = judge(case, work)
            if case.code == -1:  # a random case: any documented code but 1, and clean
                v.problems = [p for p in v.problems if not p.startswith("exit code")]
                if v.code in (1, -1) or v.code > 7 and v.code != 130:
                    v.problems.append(f"exit code {v.code}")
            c = per[case.command]
            c["cases"] += 1
            c["tracebacks"] += bool(v.tracebacks)
            c["damaged"] += bool(v.damaged)
            c["partial"] += bool(v.partial)
            c["temporaries"] += bool(v.temporaries)
            c["other problems"] += bool(v.problems)
            for k in v.classes:  # issue 29's classes
                c[k] += 1
            if not v.ok:
                failures.append(v)
            shutil.rmtree(work, ignore_errors=True)
        cols = ["cases", "tracebacks", "damaged", "partial", "temporaries", "other problems", "segfault", "hang",
                "out of memory", "disclosure", "NaN output", "stdout pollution"]
        print(f"{'command':<20}" + "".join(f"{c:>15}" for c in cols))
        total: Counter = Counter()
        for cmd in sorted(per):
            total.update(per[cmd])
            print(f"{cmd:<20}" + "".join(f"{per[cmd][c]:>15}" for c in cols))
        print(f"{'total':<20}" + "".join(f"{total[c]:>15}" for c in cols))
        if IS_ROOT:
            print("(run as root: the read-only-folder cases are skipped)")
        for v in failures:
            print(f"FAIL {v.case.name}: code {v.code}; {v.problems} damaged={v.damaged} partial={v.partial} "
                  f"temporaries={v.temporaries}; {v.stderr.strip()[-300:]!r}")
        if args.kills:
            upd = _kill_trials(base, Path(tmp) / "k1", args.kills,
                               ("update", "m.h5", "d3.h5", "--method", "generative", "--samples", "30", "-q"),
                               (0.25, 0.9), args.seed)
            print("kill -9 of update:", upd)
            pro = _kill_trials(base, Path(tmp) / "k2", args.kills,
                               ("evaluate", "protocol", "d1.csv", "d2.csv", "d3.csv", "--steps", "60", "-f", "json",
                                "-o", "p.json", "--plot", "figs", "--save-models", "sm", "-q"),
                               (0.3, 3.0), args.seed + 1)
            print("kill -9 of evaluate protocol:", pro)
            ctrl_c = _kill_trials(base, Path(tmp) / "k3", args.kills,
                                  ("evaluate", "protocol", "d1.csv", "d2.csv", "d3.csv", "--steps", "60", "-f",
                                   "json", "-o", "p.json", "--plot", "figs", "--save-models", "sm", "-q"),
                                  (0.3, 3.0), args.seed + 2, signal.SIGINT)
            print("Ctrl-C (SIGINT) of evaluate protocol:", ctrl_c)


if __name__ == "__main__":
    main()
