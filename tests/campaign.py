"""The bad-input campaign (issue 16): a table of cases through the real CLI, and how each is judged.

Each :class:`Case` runs ``python -m gesturecli ARGS`` in a fresh copy of a small work folder
(:func:`build_fixture`) and is judged by :func:`judge`:

* the exit code is the expected one; no traceback, no "internal error", no numpy warning;
* an error is one line on stderr starting with ``error:``;
* no file that was there before changed, except the declared outputs (files damaged);
* a failed command leaves no new file, a successful one only its declared outputs (partial outputs);
* no hidden temporary (``.NAME.XXXXXXXX.tmp``) stays;
* none of issue 29's classes (:func:`campaign_hostile.hostile_classes`): no crash by a signal,
  no hang, no "out of memory", no file disclosed, no NaN written, no PyBullet line on stdout.

Issue 29's hostile files (models and demonstrations reading other files, robots PyBullet would
crash or hang on, sizes declared inside files, the internal errors left) and their cases live in
``tests/campaign_hostile.py``; :func:`build_fixture` writes them too, and they are the ``... file:``,
``robot ...``, ``declared ...``, ``internal: ...``, ``usage: ...`` and ``smaller: ...`` rows.

``tests/test_campaign.py`` runs the table in CI; ``benchmarks/campaign.py`` prints the figures
(cases per command, failures of each kind, stray temporaries after kill trials).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import shutil
import socket
import stat
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gesturecli.errors import EXIT_DATA, EXIT_INPUT, EXIT_OUTPUT, EXIT_USAGE

IS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0
TEMP = re.compile(r"^\..+\.[0-9a-f]{8}p\d+\.[0-9a-f]{8}(\.d|\.old)?\.tmp$")
#: Entries that may appear without being an output: lock files of models.
IGNORED = re.compile(r".*\.lock$")


def _write_models(d: Path) -> None:
    import h5py
    from synthetic import synthetic_demonstration

    from gesturecli import storage
    from gesturecli.model import fit_model

    demos = [synthetic_demonstration(0, seed=i, n_samples=60) for i in range(3)]
    for i, demo in enumerate(demos, start=1):
        storage.write_demonstration(demo, d / f"d{i}.h5")
        storage.write_demonstration(demo, d / f"d{i}.csv")
    other = synthetic_demonstration(3, seed=9, n_samples=60)
    storage.write_demonstration(other, d / "other.csv")
    model = fit_model(demos[:2], steps=30, n_components=2, seed=0)
    storage.write_model(model, d / "m.h5")

    def variant(name: str, edit: Callable) -> None:
        shutil.copyfile(d / "m.h5", d / name)
        with h5py.File(d / name, "a") as f:
            edit(f)

    def set_data(f, key, value):
        del f[key]
        f.create_dataset(key, data=value)

    k = model.n_components
    variant("nan_duration.h5", lambda f: f.attrs.__setitem__("mean_duration", np.nan))
    variant("zero_priors.h5", lambda f: set_data(f, "gmm/priors", np.zeros(k)))
    variant("neg_priors.h5", lambda f: set_data(f, "gmm/priors", np.r_[-0.5, 1.5, np.zeros(k - 2)]))
    variant("not_spd.h5", lambda f: set_data(f, "gmm/covariances", -np.asarray(f["gmm/covariances"])))
    variant("ragged.h5", lambda f: set_data(f, "history/n_points", np.r_[f["history/n_points"][()], 1, 2]))
    variant("no_threshold.h5", lambda f: f["latent"].attrs.__delitem__("variance_threshold"))
    variant("huge_means.h5", lambda f: set_data(f, "gmm/means", np.full(f["gmm/means"].shape, 1e300)))


def _write_csvs(d: Path) -> None:
    lines = (d / "d1.csv").read_text().splitlines()
    data = [i for i, ln in enumerate(lines) if ln and not ln.startswith("#")][1:]
    cells = lines[data[3]].split(",")
    cells[2] = "1e308"
    huge = list(lines)
    huge[data[3]] = ",".join(cells)
    (d / "huge.csv").write_text("\n".join(huge) + "\n")
    big = list(lines)
    for i in data:
        c = big[i].split(",")
        big[i] = ",".join([c[0], *(repr(float(v) * 1e300) for v in c[1:])])
    (d / "big.csv").write_text("\n".join(big) + "\n")
    (d / "fake.h5").write_text("not an HDF5 file\n")


def _write_bag_and_frames(d: Path) -> None:
    from gesturecli.sampledata.writers import write_imu_bag

    t = np.linspace(0.0, 1.0, 20)
    q = np.tile([0.0, 0.0, 0.0, 1.0], (20, 1))
    write_imu_bag(d / "rec.bag", t, {"torso": q}, start_ns=1_700_000_000_000_000_000,
                  topics={"torso": "/imu/torso"}, frame_ids={"torso": "torso"}, noise_deg=1.0, ros=1)
    frames = d / "frames"
    frames.mkdir()
    (frames / "frame_00000.png").write_bytes(b"old frame")
    user = d / "mine"
    user.mkdir()
    (user / "frame_00000.png").write_bytes(b"an old frame")
    (user / "keep").mkdir()
    (user / "keep" / "notes.txt").write_text("the user's own file\n")
    (d / "ro").mkdir()
    (d / "side-hand-paths.csv").mkdir()
    (d / "sm1").mkdir()
    (d / "sm1" / "synthetic-0").write_text("a file where a folder of models would go\n")
    (d / "sm2" / "synthetic-0" / "direct-2.h5").mkdir(parents=True)
    (d / "protected.txt").write_text("keep me\n")


def build_fixture(d: Path) -> Path:
    """Write the campaign's inputs into folder ``d`` (regular files and folders only)."""
    d.mkdir(parents=True, exist_ok=True)
    import campaign_hostile

    _write_models(d)
    campaign_hostile.write_fixture(d)
    _write_csvs(d)
    _write_bag_and_frames(d)
    return d


def special_files(d: Path) -> None:
    """The entries that cannot be copied: FIFOs, a socket, links (made in each case's folder)."""
    os.mkfifo(d / "fifo.h5")
    os.mkfifo(d / "fifo.csv")
    os.mkfifo(d / "fifo.obj")
    with socket.socket(socket.AF_UNIX) as s:
        s.bind(str(d / "sock.csv"))
    os.symlink("d1.h5", d / "link.h5")
    os.link(d / "d1.csv", d / "hard.csv")
    os.symlink("frames", d / "framelink")
    shutil.copyfile(d / "m.h5", d / "real.h5")
    os.symlink("real.h5", d / "mlink.h5")


@dataclass(frozen=True)
class Case:
    """One command line and what must come of it.

    ``outputs``: entries that may change or appear (on success only). ``stdout``: ``"pipe"``
    (captured), ``"full"`` (``/dev/full``), ``"closed"`` or ``"broken"`` (a pipe closed before
    the command writes). ``check``: an extra assertion on (folder, process), returning a
    problem or None.
    """

    name: str
    args: tuple[str, ...]
    code: int
    outputs: tuple[str, ...] = ()
    stdout: str = "pipe"
    check: Callable | None = None
    root_skip: bool = False
    env: tuple[tuple[str, str], ...] = ()
    setup: Callable | None = None
    teardown: Callable | None = None

    @property
    def command(self) -> str:
        if self.args[0] == "evaluate" and len(self.args) > 1 and self.args[1] == "protocol":
            return "evaluate protocol"
        return self.args[0]


@dataclass
class Verdict:
    """What was wrong with one case (empty lists when nothing)."""

    case: Case
    code: int
    stderr: str
    problems: list[str] = field(default_factory=list)
    stdout: str = ""
    #: Issue 29's classes seen: "segfault", "hang", "out of memory", "disclosure", "NaN output",
    #: "stdout pollution" (:func:`campaign_hostile.hostile_classes`).
    classes: list[str] = field(default_factory=list)
    tracebacks: int = 0
    damaged: list[str] = field(default_factory=list)
    partial: list[str] = field(default_factory=list)
    temporaries: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not (self.problems or self.tracebacks or self.damaged or self.partial or self.temporaries
                    or self.classes)


def snapshot(d: Path) -> dict[str, str]:
    """Relative path -> content hash (or kind) of every entry under ``d``, links not followed."""
    out = {}
    for root, dirs, files in os.walk(d):
        for name in dirs + files:
            p = Path(root) / name
            rel = str(p.relative_to(d))
            st = os.lstat(p)
            if stat.S_ISLNK(st.st_mode):
                out[rel] = "link:" + os.readlink(p)
            elif stat.S_ISREG(st.st_mode):
                out[rel] = hashlib.sha256(p.read_bytes()).hexdigest()
            elif stat.S_ISDIR(st.st_mode):
                out[rel] = "dir"
            else:
                out[rel] = f"special:{stat.S_IFMT(st.st_mode)}"
    return out


def _env(case: Case) -> dict[str, str]:
    e = dict(os.environ)
    e.pop("GESTURECLI_DEBUG", None)
    e["PYTHONWARNINGS"] = "default"  # a leaked warning would show
    e.update(case.env)
    return e


def run(case: Case, d: Path, timeout: float = 60) -> subprocess.CompletedProcess:
    """Run one case in folder ``d``."""
    cmd = [sys.executable, "-m", "gesturecli", *case.args]
    if case.stdout == "broken":
        r, w = os.pipe()
        os.close(r)
        try:
            proc = subprocess.run(cmd, cwd=d, stdout=w, stderr=subprocess.PIPE, text=True, env=_env(case),
                                  timeout=timeout)
        finally:
            os.close(w)
        return subprocess.CompletedProcess(proc.args, proc.returncode, "", proc.stderr)
    if case.stdout == "full":
        with open("/dev/full", "w") as full:
            proc = subprocess.run(cmd, cwd=d, stdout=full, stderr=subprocess.PIPE, text=True, env=_env(case),
                                  timeout=timeout)
        return subprocess.CompletedProcess(proc.args, proc.returncode, "", proc.stderr)
    if case.stdout == "closed":
        proc = subprocess.run(cmd, cwd=d, stderr=subprocess.PIPE, text=True, env=_env(case), timeout=timeout,
                              preexec_fn=lambda: os.close(1))
        return subprocess.CompletedProcess(proc.args, proc.returncode, "", proc.stderr)
    return subprocess.run(cmd, cwd=d, capture_output=True, text=True, env=_env(case), timeout=timeout)


def judge(case: Case, d: Path, timeout: float = 60) -> Verdict:
    """Run a case in folder ``d`` (already holding the inputs) and list what went wrong."""
    ro = d / "ro"
    if ro.is_dir():
        os.chmod(ro, 0o555)
    if case.setup is not None:
        case.setup(d)
    before = snapshot(d)
    try:
        proc = run(case, d, timeout)
    except subprocess.TimeoutExpired:
        v = Verdict(case, -1, "")
        v.problems.append(f"no answer within {timeout:g} s (hang)")
        v.classes.append("hang")
        return v
    finally:
        if ro.is_dir():
            os.chmod(ro, 0o755)
        if case.teardown is not None:
            case.teardown(d)
    after = snapshot(d)
    from campaign_hostile import hostile_classes

    v = Verdict(case, proc.returncode, proc.stderr, stdout=proc.stdout or "")
    v.classes = hostile_classes(d, v)
    if "Traceback" in proc.stderr or "internal error" in proc.stderr:
        v.tracebacks = 1
    if proc.returncode != case.code:
        v.problems.append(f"exit code {proc.returncode}, expected {case.code}")
    if "encountered in" in proc.stderr or "RuntimeWarning" in proc.stderr:
        v.problems.append("a numpy warning leaked")
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    if proc.returncode not in (0, 6) and case.stdout != "broken":
        errors = [ln for ln in lines if ln.startswith("error:")]
        if len(errors) != 1 or lines[-1] != errors[0]:
            v.problems.append("not one 'error:' line at the end of stderr")
    if case.stdout == "broken" and lines:
        v.problems.append("a closed pipe was not quiet")
    allowed = {o.rstrip("/") for o in case.outputs} if proc.returncode == 0 else set()
    for o in list(allowed):  # an output that is a link is written where it points
        with contextlib.suppress(OSError, ValueError):
            if (d / o).is_symlink():
                allowed.add(os.path.relpath(os.path.realpath(d / o), os.path.realpath(d)))

    def is_allowed(rel: str) -> bool:
        return any(rel == a or rel.startswith(a + "/") for a in allowed) or bool(IGNORED.match(rel))

    for rel, digest in before.items():
        if after.get(rel) != digest and not is_allowed(rel):
            v.damaged.append(rel)
    for rel in after:
        name = Path(rel).name
        if TEMP.match(name):
            v.temporaries.append(rel)
        elif rel not in before and not is_allowed(rel):
            v.partial.append(rel)
    if case.check is not None and proc.returncode == case.code:
        problem = case.check(d, proc)
        if problem:
            v.problems.append(problem)
    return v


def prepare(base: Path, d: Path) -> Path:
    """A fresh work folder ``d``: a copy of ``base`` plus :func:`special_files`."""
    shutil.copytree(base, d, symlinks=True)
    special_files(d)
    return d


# ----------------------------------------------------------------------------- checks


def _json_parses(_d: Path, proc) -> str | None:
    import json

    try:
        json.loads(proc.stdout, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))
    except ValueError as exc:
        return f"stdout is not strict JSON: {exc}"
    return None


def _json_has_null(_d: Path, proc) -> str | None:
    problem = _json_parses(_d, proc)
    return problem or (None if "null" in proc.stdout else "no null in the JSON")


def _link_kept_and_target_updated(d: Path, _proc) -> str | None:
    if not (d / "mlink.h5").is_symlink():
        return "the link was replaced by a file"
    from gesturecli import storage

    n = storage.read_model(d / "real.h5").n_demonstrations
    return None if n == 3 else f"the real model has {n} demonstrations, expected 3"


def _user_folder_kept(d: Path, _proc) -> str | None:
    return None if (d / "mine" / "keep" / "notes.txt").is_file() else "the user's subfolder was deleted"


def _frames_through_link(d: Path, _proc) -> str | None:
    if not (d / "framelink").is_symlink():
        return "the link to the frames folder was replaced"
    n = len(list((d / "frames").glob("frame_*.png")))
    return None if n == 2 else f"{n} frames in the linked folder, expected 2"


def _says_memory(_d: Path, proc) -> str | None:
    return None if "memory" in proc.stderr else "no memory estimate in the message"


def _stdout_csv(_d: Path, proc) -> str | None:
    return None if proc.stdout.startswith("# gesturecli") and "time," in proc.stdout else "no CSV on stdout"


def _chattr(flag: str) -> Callable:
    def run_chattr(d: Path) -> None:
        subprocess.run(["chattr", flag, str(d / "protected.txt")], capture_output=True)

    return run_chattr


def immutable_supported(d: Path) -> bool:
    """Whether ``chattr +i`` works in folder ``d`` (root on ext4, say)."""
    probe = d / ".immutable-probe"
    probe.write_text("x")
    try:
        ok = subprocess.run(["chattr", "+i", str(probe)], capture_output=True).returncode == 0
    except OSError:
        ok = False
    if ok:
        subprocess.run(["chattr", "-i", str(probe)], capture_output=True)
    probe.unlink()
    return ok


# ----------------------------------------------------------------------------- the table


FIT = ("-k", "2", "--steps", "30", "-q")
SMALL = ("--size", "32x24", "--frames", "2", "-q")
PROTO = ("evaluate", "protocol", "d1.csv", "d2.csv", "d3.csv", "-k", "1", "--steps", "20",
         "--methods", "batch,direct", "-q")
LONG = "n" * 252 + ".h5"  # 255 bytes: the longest legal name


def _cases() -> list[Case]:
    import campaign_hostile

    c = Case
    cases = [
        # 1. an output never destroys an input
        c("evaluate -o model", ("evaluate", "m.h5", "d1.h5", "-f", "csv", "-o", "m.h5"), EXIT_USAGE),
        c("reproduce -o model", ("reproduce", "m.h5", "-o", "m.h5"), EXIT_USAGE),
        c("fit -o demo", ("fit", "d1.h5", "-o", "d1.h5", *FIT), EXIT_USAGE),
        c("fit -o link to demo", ("fit", "d1.h5", "-o", "link.h5", *FIT), EXIT_USAGE),
        c("fit -o hard link to demo", ("fit", "d1.csv", "-o", "hard.csv", *FIT), EXIT_USAGE),
        c("update -o demo", ("update", "m.h5", "d3.h5", "-o", "d3.h5"), EXIT_USAGE),
        c("ingest -o bag", ("ingest", "rec.bag", "-o", "rec.bag"), EXIT_USAGE),
        c("ingest -o csv", ("ingest", "d1.csv", "-o", "d1.csv"), EXIT_USAGE),
        c("protocol -o demo", (*PROTO, "-f", "csv", "-o", "d1.csv"), EXIT_USAGE),
        c("evaluate --plot demo", ("evaluate", "m.h5", "d1.csv", "--plot", "d1.csv"), EXIT_OUTPUT),
        c("render -o input", ("render", "d1.csv", "-o", "d1.csv"), EXIT_OUTPUT),
        c("fit -o FIFO", ("fit", "d1.h5", "-o", "fifo.h5", *FIT), EXIT_OUTPUT),
        c("evaluate -o socket", ("evaluate", "m.h5", "d1.h5", "-f", "csv", "-o", "sock.csv"), EXIT_OUTPUT),
        c("reproduce -o FIFO", ("reproduce", "m.h5", "-o", "fifo.csv"), EXIT_OUTPUT),
        c("evaluate -o -", ("evaluate", "m.h5", "d1.h5", "-f", "json", "-o", "-"), 0, check=_json_parses),
        c("reproduce -o -", ("reproduce", "m.h5", "-o", "-", "--steps", "5"), 0, check=_stdout_csv),
        c("fit -o -", ("fit", "d1.h5", "-o", "-", *FIT), EXIT_USAGE),
        c("render -o -", ("render", "d1.csv", "-o", "-", *SMALL), EXIT_USAGE),
        c("update symlinked model", ("update", "mlink.h5", "d3.h5", "-q"), 0, outputs=("real.h5",),
          check=_link_kept_and_target_updated),
        c("render -o folder with a user's subfolder", ("render", "d1.csv", "-o", "mine/", *SMALL),
          EXIT_OUTPUT, check=_user_folder_kept),
        c("render -o link to frames", ("render", "d1.csv", "-o", "framelink/", *SMALL), 0,
          outputs=("frames",), check=_frames_through_link),
        # 2. a failed command leaves nothing
        c("protocol bad --fig3-dim", (*PROTO, "-f", "json", "-o", "p.json", "--plot", "figs",
                                      "--fig3-dim", "0"), EXIT_USAGE),
        c("protocol --save-models GESTURE is a file", (*PROTO, "-f", "json", "-o", "p.json", "--plot", "figs",
                                                       "--save-models", "sm1"), EXIT_USAGE),
        c("protocol fails late on the last model", (*PROTO, "-f", "json", "-o", "p.json", "--plot", "figs",
                                                    "--save-models", "sm2"), EXIT_OUTPUT),
        c("protocol --plot in read-only folder", (*PROTO, "-f", "json", "-o", "p.json", "--plot", "ro/figs"),
          EXIT_OUTPUT, root_skip=True),
        c("protocol gestures with one file name", (*PROTO[:2], "-k", "1", "--steps", "20", "-q", "-o", "p.txt",
                                                   "--save-models", "sm", "--gesture", "a b=d1.csv,d2.csv",
                                                   "--gesture", "a/b=d3.csv,d1.csv"), EXIT_USAGE),
        c("protocol --save-models is a file", (*PROTO, "-o", "p.txt", "--save-models", "protected.txt"),
          EXIT_OUTPUT),
        c("protocol all outputs", (*PROTO, "-f", "json", "-o", "p.json", "--plot", "figs", "--save-models",
                                   "sm"), 0, outputs=("p.json", "figs", "sm")),
        c("render --hand-paths sidecar is a folder", ("render", "d1.csv", "-o", "side.gif", "--hand-paths",
                                                      *SMALL), EXIT_OUTPUT),
        # 3. a model is checked when read
        *(c(f"{cmd} {bad}", (cmd, f"{bad}.h5", *rest), EXIT_DATA)
          for bad in ("nan_duration", "zero_priors", "neg_priors", "not_spd", "ragged")
          for cmd, rest in (("info", ()), ("reproduce", ("-o", "r.csv")), ("update", ("d3.h5", "-q")))),
        c("classify bad model", ("classify", "d1.h5", "zero_priors.h5"), EXIT_DATA),
        c("evaluate bad model", ("evaluate", "nan_duration.h5", "d1.h5"), EXIT_DATA),
        c("render bad model", ("render", "not_spd.h5", "-o", "r.gif", *SMALL), EXIT_DATA),
        # 4. no internal error: option values
        *(c(f"{' '.join(a[:2])} {opt} {val}", (*a, opt, val), EXIT_USAGE)
          for a in (("fit", "d1.h5", "-o", "o.h5", *FIT), ("update", "m.h5", "d3.h5", "--method", "generative"),
                    PROTO, ("sample-data", "sd", "--gestures", "1"))
          for opt, val in (("--seed", "-1"), ("--seed", str(2**64)))),
        c("fit --seed 2^64-1", ("fit", "d1.h5", "-o", "o.h5", *FIT, "--seed", str(2**64 - 1)), 0,
          outputs=("o.h5",)),
        *(c(f"fit {opt} {val}", ("fit", "d1.h5", "-o", "o.h5", *FIT, opt, val), EXIT_USAGE)
          for opt, val in (("--max-iter", "0"), ("--max-iter", "-3"), ("--tol", "nan"), ("--reg-covar", "inf"),
                           ("--variance", "nan"), ("--kmax", "0"), ("--steps", "1"), ("--components", "0"))),
        c("render --fps nan", ("render", "d1.csv", "-o", "r.gif", *SMALL, "--fps", "nan"), EXIT_USAGE),
        c("render --camera-yaw inf", ("render", "d1.csv", "-o", "r.gif", *SMALL, "--camera-yaw", "inf"),
          EXIT_USAGE),
        c("update --alpha nan", ("update", "m.h5", "d3.h5", "--method", "generative", "--alpha", "nan"),
          EXIT_USAGE),
        c("update --min-loglik nan", ("update", "m.h5", "d3.h5", "--min-loglik", "nan"), EXIT_USAGE),
        c("classify --min-loglik -inf", ("classify", "d1.h5", "m.h5", "--min-loglik", "-inf"), EXIT_USAGE),
        # 4. data
        c("fit CSV cell 1e308", ("fit", "huge.csv", "-o", "o.h5", *FIT), EXIT_DATA),
        c("fit angles x 1e300", ("fit", "big.csv", "-o", "o.h5", *FIT), EXIT_DATA),
        c("generative update angles x 1e300", ("update", "m.h5", "big.csv", "--method", "generative",
                                              "--force"), EXIT_DATA),
        c("ingest CSV cell 1e308", ("ingest", "huge.csv", "-o", "o.h5", "-q"), EXIT_DATA),
        # 4. JSON: strict, null for NaN
        c("info --json NaN -> null", ("info", "no_threshold.h5", "--json"), 0, check=_json_has_null),
        c("classify --json", ("classify", "other.csv", "m.h5", "--json", "--min-loglik", "1e9"), 6,
          check=_json_parses),
        c("evaluate -f json", ("evaluate", "m.h5", "other.csv", "d1.h5", "-f", "json"), 0, check=_json_parses),
        # 4. paths
        c("fit -o folder", ("fit", "d1.h5", "-o", "frames", *FIT), EXIT_OUTPUT),
        c("fit -o ''", ("fit", "d1.h5", "-o", "", *FIT), EXIT_USAGE),
        c("fit -o 255-character name", ("fit", "d1.h5", "-o", LONG, *FIT), 0, outputs=(LONG,)),
        c("fit -o 256-character name", ("fit", "d1.h5", "-o", "n" + LONG, *FIT), EXIT_OUTPUT),
        c("evaluate -o folder", ("evaluate", "m.h5", "d1.h5", "-o", "frames"), EXIT_OUTPUT),
        c("render not HDF5", ("render", "fake.h5", "-o", "r.gif", *SMALL), EXIT_INPUT),
        c("sample-data into read-only folder", ("sample-data", "ro", "--gestures", "1", "-q"), EXIT_OUTPUT,
          root_skip=True),
        c("sample-data onto a file", ("sample-data", "protected.txt", "--gestures", "1", "-q"), EXIT_OUTPUT),
        c("reproduce over an immutable file", ("reproduce", "m.h5", "-o", "protected.txt", "-q"), EXIT_OUTPUT,
          setup=_chattr("+i"), teardown=_chattr("-i")),
        c("reproduce into missing folder", ("reproduce", "m.h5", "-o", "no/r.csv"), EXIT_OUTPUT),
        # 4. output streams
        c("info --json > /dev/full", ("info", "m.h5", "--json"), EXIT_OUTPUT, stdout="full"),
        c("evaluate > /dev/full", ("evaluate", "m.h5", "d1.h5"), EXIT_OUTPUT, stdout="full"),
        c("info stdout closed", ("info", "m.h5"), EXIT_OUTPUT, stdout="closed"),
        c("reproduce -o - stdout closed", ("reproduce", "m.h5", "-o", "-"), EXIT_OUTPUT, stdout="closed"),
        c("info | closed pipe", ("info", "m.h5", "--json"), 0, stdout="broken"),
        c("skeleton --toml | closed pipe", ("skeleton", "--toml"), 0, stdout="broken"),
        # 5. no hang, no runaway
        *(c(f"{a[0]} FIFO input", a, EXIT_INPUT)
          for a in (("info", "fifo.h5"), ("fit", "fifo.csv", "-o", "o.h5"), ("reproduce", "fifo.h5", "-o", "r.csv"),
                    ("update", "m.h5", "fifo.csv"), ("classify", "fifo.csv", "m.h5"),
                    ("evaluate", "m.h5", "fifo.csv"), ("render", "fifo.csv", "-o", "r.gif"),
                    ("ingest", "fifo.csv", "-o", "o.h5"), ("skeleton", "fifo.csv"))),
        c("fit /dev/zero", ("fit", "/dev/zero", "-o", "o.h5"), EXIT_INPUT),
        c("ingest /dev/zero", ("ingest", "/dev/zero", "-o", "o.h5"), EXIT_INPUT),
        c("fit socket input", ("fit", "sock.csv", "-o", "o.h5"), EXIT_INPUT),
        c("reproduce --steps 1e9", ("reproduce", "m.h5", "-o", "r.csv", "--steps", "1000000000"), EXIT_USAGE),
        c("fit --steps 1e9", ("fit", "d1.h5", "-o", "o.h5", "--steps", "1000000000"), EXIT_USAGE),
        c("ingest --steps 1e9", ("ingest", "rec.bag", "-o", "o.h5", "--steps", "1000000000"), EXIT_USAGE),
        c("render --frames 1e8", ("render", "d1.csv", "-o", "r.gif", "--frames", "100000000"), EXIT_USAGE),
        c("update --samples 1e5", ("update", "m.h5", "d3.h5", "--method", "generative", "--samples",
                                   "100000"), EXIT_USAGE),
        c("protocol --samples 1e5", (*PROTO, "--samples", "100000"), EXIT_USAGE),
        c("reproduce memory estimate", ("reproduce", "m.h5", "-o", "r.h5", "--steps", "100000"), EXIT_USAGE,
          env=(("GESTURECLI_MAX_MEMORY", "1e8"),), check=_says_memory),
        *campaign_hostile.cases(),
        # the ordinary paths still work and write only their outputs
        c("fit", ("fit", "d1.h5", "d2.h5", "-o", "o.h5", *FIT), 0, outputs=("o.h5",)),
        c("update in place", ("update", "m.h5", "d3.h5", "-q"), 0, outputs=("m.h5",)),
        c("reproduce", ("reproduce", "m.h5", "-o", "r.csv", "-q"), 0, outputs=("r.csv",)),
        c("evaluate -o", ("evaluate", "m.h5", "d1.h5", "-f", "csv", "-o", "e.csv", "-q"), 0, outputs=("e.csv",)),
        c("render --hand-paths", ("render", "d1.csv", "-o", "r.gif", "--hand-paths", *SMALL), 0,
          outputs=("r.gif", "r-hand-paths.csv", "r-hand-paths.png")),
    ]
    return cases


CASES = _cases()
