"""Issue 29's part of the bad-input campaign: hostile files, through the real CLI.

Models, demonstrations, URDFs and maps are files people exchange. :func:`write_fixture` writes,
into the campaign's work folder, files whose reads would leave them (external storage, virtual
datasets, external links, soft-link loops: the secret file's content must never show), robots
PyBullet would crash or hang on, sizes declared inside files, the inputs that were internal
errors, and those of the smaller items; :func:`cases` are their rows of the table
(``tests/campaign.py``), and :func:`hostile_classes` the defect classes every verdict counts.
"""

from __future__ import annotations

import re
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
from campaign import FIT, PROTO, SMALL, Case, Verdict, _json_parses

from gesturecli.errors import EXIT_DATA, EXIT_INPUT, EXIT_OUTPUT, EXIT_USAGE


def write_fixture(d: Path) -> None:
    """Issue 29's inputs, in folder ``d`` beside the campaign's models ``m.h5`` and ``d1.h5``
    (``fifo.obj`` is made by :func:`campaign.special_files`)."""
    _write_foreign(d)
    _write_robots(d)
    _write_bvhs(d)
    _write_declared(d)
    _write_internal(d)
    _write_smaller(d)


def cases() -> list[Case]:
    """Issue 29's rows of the campaign's table."""
    return [*_foreign_cases(), *_robot_cases(), *_declared_cases(), *_internal_cases(), *_smaller_cases()]


#: What the campaign's secret file holds: a file disclosure shows it in an output or a message.
SECRET = "SECRET-1f0e-of-the-user"


def _write_foreign(d: Path) -> None:
    """Files whose reads would leave them (issue 29.1): the joint names of a model (``fx_*``) and of
    a demonstration (``dfx_*``) in external storage pointing at ``secret.txt``, a virtual dataset and
    an external link to ``vsrc.h5``, soft links that loop or point nowhere."""
    import h5py

    (d / "secret.txt").write_text("".join(f"{SECRET}:{i:04d}:x:/home/u:/bin/sh\n" for i in range(40)))
    with h5py.File(d / "vsrc.h5", "w") as f:
        f.create_dataset("names", data=np.array([SECRET.encode()] * 16, dtype="S40"))

    def external(f, key, values):
        n = len(values)  # a relative name: resolved in the folder the command runs in
        f.create_dataset(key, shape=(n,), dtype="S40", external=[("secret.txt", 0, 40 * n)])

    def virtual(f, key, values):
        n = len(values)
        layout = h5py.VirtualLayout(shape=(n,), dtype="S40")
        layout[:] = h5py.VirtualSource("vsrc.h5", "names", shape=(n,))
        f.create_virtual_dataset(key, layout)

    def extlink(f, key, _values):
        f[key] = h5py.ExternalLink("vsrc.h5", "names")

    def loop(f, key, _values):
        f[key] = h5py.SoftLink(f"/{key}.2")
        f[f"{key}.2"] = h5py.SoftLink(f"/{key}")

    def dangling(f, key, _values):
        f[key] = h5py.SoftLink("/nowhere")

    def inside(f, key, values):  # a soft link that stays in the file, and a hard-link cycle: both fine
        f.create_dataset(f"{key}.kept", data=values)
        f[key] = h5py.SoftLink(f"/{key}.kept")
        f["latent/cycle"] = f["latent"]

    for name, src, key in (("fx", "m.h5", "joints/names"), ("dfx", "d1.h5", "joint_names")):
        for make in (external, virtual, extlink, loop, dangling, *((inside,) if name == "fx" else ())):
            out = d / f"{name}_{make.__name__}.h5"
            shutil.copyfile(d / src, out)
            with h5py.File(out, "a") as f:
                values = f[key][()]
                del f[key]
                make(f, key, values)


def _urdf(joints: list[tuple[str, str, str]], link_extra: str = "", lower: str = "-2", axis: str = "0 1 0",
          head: str = '<?xml version="1.0"?>') -> str:
    """A small URDF: ``joints`` as (name, parent, child) revolute joints, ``link_extra`` in link "b"."""
    links = dict.fromkeys(x for _, p, c in joints for x in (p, c))
    box = '<visual><geometry><box size="0.05 0.05 0.2"/></geometry></visual>'
    body = "".join(f'<link name="{n}">{link_extra if n == "b" else box}</link>' for n in links)
    body += "".join(f'<joint name="{n}" type="revolute"><parent link="{p}"/><child link="{c}"/>'
                    f'<origin xyz="0 0 0.2" rpy="0 0 0"/><axis xyz="{axis}"/>'
                    f'<limit lower="{lower}" upper="2" effort="1" velocity="1"/></joint>' for n, p, c in joints)
    return f'{head}<robot name="arm">{body}</robot>'


#: The robots of :func:`_write_robots` that PyBullet would crash on, hang on or misread (issue 29.2).
BAD_ROBOTS = ("dup_joint", "two_roots", "two_parents", "long_name", "face_index", "fifo_mesh", "outside_mesh",
              "latin1", "nan_lower", "inf_axis", "zero_axis", "big_stl")


def _write_robots(d: Path) -> None:
    """URDFs whose joints are the model's elbows: one PyBullet loads with warnings (no inertia), and
    :data:`BAD_ROBOTS`. ``fifo.obj`` is made by :func:`special_files`."""
    arm = [("l_elbow_flexion", "a", "b"), ("r_elbow_flexion", "b", "c")]
    mesh = '<visual><geometry><mesh filename="{}"/></geometry></visual>'
    (d / "face.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 1000000000\n")
    (d / "big.stl").write_bytes(b"\0" * 80 + (10**9).to_bytes(4, "little") + b"\0" * 50)
    texts = {
        "noinertia": _urdf(arm),
        "dup_joint": _urdf([arm[0], ("l_elbow_flexion", "b", "c")]),
        "two_roots": _urdf([arm[0], ("r_elbow_flexion", "c", "d")]),
        "two_parents": _urdf([arm[0], ("r_elbow_flexion", "c", "b"), ("x", "a", "c")]),
        "long_name": _urdf([*arm, ("j" * 100_000, "c", "d")]),
        "face_index": _urdf(arm, mesh.format("face.obj")),
        "fifo_mesh": _urdf(arm, mesh.format("fifo.obj")),
        "outside_mesh": _urdf(arm, mesh.format("../../../../../../../../etc/hostname")),
        "nan_lower": _urdf(arm, lower="nan"),
        "inf_axis": _urdf(arm, axis="0 inf 0"),
        "zero_axis": _urdf(arm, axis="0 0 0"),
        "big_stl": _urdf(arm, mesh.format("big.stl")),
    }
    for name, text in texts.items():
        (d / f"{name}.urdf").write_text(text)
    latin1 = _urdf([("l_elbow_flexion", "a", "b"), ("coud\u00e9", "b", "c")],
                   head='<?xml version="1.0" encoding="ISO-8859-1"?>')
    (d / "latin1.urdf").write_bytes(latin1.encode("latin-1"))


def _write_declared(d: Path) -> None:
    """Models (``sz_*``) and demonstrations (``dsz_*``) of a few kilobytes declaring absurd sizes
    (issue 29.3): chunked datasets whose chunks were never written (HDF5 returns the fill value)."""
    import h5py

    def resize(f, key, shape, dtype=None):
        dtype = dtype or f[key].dtype
        del f[key]
        if shape == ():
            f[key] = np.zeros((), dtype=dtype)
        else:
            chunks = (1, *shape[1:]) if len(shape) > 1 else (min(shape[0], 1024),)
            f.create_dataset(key, shape=shape, dtype=dtype, chunks=chunks)

    def history(f):
        for name in list(f["history"]):
            resize(f, f"history/{name}", (10**7,))

    def components(f):  # consistent, 8 GB of covariances
        for key, shape in (("gmm/priors", (1000,)), ("gmm/cumulated_posteriors", (1000,)),
                           ("gmm/means", (1000, 1001)), ("gmm/covariances", (1000, 1001, 1001)),
                           ("latent/projection", (1000, 16))):
            resize(f, key, shape)

    edits = {
        "sz_history": history,
        "sz_cov": lambda f: resize(f, "gmm/covariances", (10**9, 5, 5)),
        "sz_names": lambda f: resize(f, "joints/names", (10**9,)),
        "sz_k": lambda f: resize(f, "gmm/priors", (3,)),
        "sz_components": components,
        "sz_zero_d": lambda f: resize(f, "gmm/priors", ()),
        "dsz_time": lambda f: (resize(f, "time", (10**12,)), resize(f, "angles", (10**12, 16))),
        "dsz_names": lambda f: resize(f, "joint_names", (10**9,)),
        "dsz_zero_d": lambda f: resize(f, "angles", ()),
    }
    for name, edit in edits.items():
        shutil.copyfile(d / ("m.h5" if name.startswith("sz") else "d1.h5"), d / f"{name}.h5")
        with h5py.File(d / f"{name}.h5", "a") as f:
            edit(f)


_BVH = ("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation "
        "Yrotation\n  JOINT Chest\n  {\n    OFFSET 0 10 0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n"
        "    End Site\n    {\n      OFFSET 0 5 0\n    }\n  }\n}\nMOTION\nFrames: {frames}\nFrame Time: {dt}\n")
#: BVH files declaring what they cannot hold (issue 29.3): name -> (Frames, Frame Time, a value of frame 2).
BAD_BVHS = {"bvh_tiny_frame_time": ("3", "5e-324", "1"), "bvh_frames_1e300": ("1e300", "0.01", "1"),
            "bvh_frames_1e12": ("1000000000000", "0.01", "1"), "bvh_nan_value": ("3", "0.01", "nan"),
            "bvh_inf_value": ("3", "0.01", "-inf"), "bvh_huge_frame_time": ("3", "1e300", "1")}


def _write_bvhs(d: Path) -> None:
    """A 3-frame BVH (``ok.bvh``) and :data:`BAD_BVHS`."""
    for name, (frames, dt, value) in {"ok": ("3", "0.01", "1"), **BAD_BVHS}.items():
        rows = ["0 0 0 0 0 0 0 0 0", f"0 0 0 0 0 0 0 {value} 0", "0 0 0 1 2 3 4 5 6"]
        (d / f"{name}.bvh").write_text(_BVH.replace("{frames}", frames).replace("{dt}", dt) + "\n".join(rows) + "\n")


def _write_internal(d: Path) -> None:
    """Inputs that were internal errors (issue 29.4): TOML nested 5,000 deep, a DOT log whose
    OutputRate is ``....``, a model lasting 1e308 s, damaged HDF5 files, a joint log to rename."""
    import h5py

    (d / "deep_map.toml").write_text("[joints]\nx = " + "[" * 5000 + "]" * 5000 + "\n")
    (d / "deep_sensors.toml").write_text("[sensors]\nx = " + "{a = " * 3000 + "1" + "}" * 3000 + "\n")
    rows = "".join(f"{10_000_000 + 16_667 * i},1,0,0,0,0,0,0,0\n" for i in range(120))
    header = ("DeviceTag: Xsens DOT,FirmwareVersion: 3.0.0,OutputRate: ....,FilterProfile: General\n"
              "SampleTimeFine,Quat_W,Quat_X,Quat_Y,Quat_Z,FreeAcc_X,FreeAcc_Y,FreeAcc_Z,Status\n")
    (d / "dot.csv").write_text(header + rows)
    shutil.copyfile(d / "m.h5", d / "long_duration.h5")
    with h5py.File(d / "long_duration.h5", "a") as f:
        f.attrs["mean_duration"] = 1e308
    data = (d / "m.h5").read_bytes()
    (d / "truncated.h5").write_bytes(data[: len(data) // 3])
    damaged = bytearray(data)
    for i in range(2000, len(damaged), 7):
        damaged[i] ^= 0x55
    (d / "corrupt.h5").write_bytes(bytes(damaged))
    (d / "log.csv").write_text("time,foo,bar\n" + "".join(f"{0.1 * i:.1f},0.{i},0.2\n" for i in range(5)))


def _write_smaller(d: Path) -> None:
    """Issue 29.5's inputs: a model without its training L, models whose attributes are arrays or
    text, a BVH joint named with a terminal escape, a model in a folder without its lock."""
    import h5py

    for name, key, value in (("no_refs", None, None), ("attr_steps", "steps", np.array([30, 31])),
                             ("attr_duration", "mean_duration", "3 s"), ("attr_reg", "reg_covar", "x")):
        shutil.copyfile(d / "m.h5", d / f"{name}.h5")
        with h5py.File(d / f"{name}.h5", "a") as f:
            if key is None:
                del f["recognition/reference_log_likelihoods"]
                f["recognition/reference_log_likelihoods"] = np.zeros(0)
            else:
                f.attrs[key] = value
    text = (d / "ok.bvh").read_text().replace("JOINT Chest", "JOINT Ch\x1b[31mest\x07")
    (d / "escape.bvh").write_text(text)
    (d / "lockless").mkdir()
    shutil.copyfile(d / "m.h5", d / "lockless" / "m.h5")


def hostile_classes(d: Path, v: Verdict) -> list[str]:
    """Issue 29's defect classes in one run: a crash by a signal, out of memory, the secret file's
    content in a message or any file but its own, NaN in a declared output or on stdout, PyBullet's
    lines on stdout."""
    out = []
    if v.code < 0 or v.code >= 128 and v.code != 130:
        out.append("segfault")
    if "out of memory" in v.stderr:
        out.append("out of memory")
    files = [p for p in d.rglob("*") if p.is_file() and not p.is_symlink()]
    if SECRET in v.stdout + v.stderr or any(SECRET.encode() in p.read_bytes() for p in files
                                            if p.name not in ("secret.txt", "vsrc.h5")):
        out.append("disclosure")
    written = [p for p in files if p.suffix == ".csv"]  # the inputs hold no "nan" cell
    if re.search(r"(^|,)nan(,|$)", v.stdout + "".join(p.read_text(errors="replace") for p in written), re.M):
        out.append("NaN output")
    if "b3Warning" in v.stdout or "b3Error" in v.stdout:
        out.append("stdout pollution")
    return out


def _no_disclosure(d: Path, proc) -> str | None:
    """The secret file's content is in no message and no file but its own (issue 29.1)."""
    if SECRET in proc.stdout or SECRET in proc.stderr:
        return "the secret file's content is in the command's output"
    for p in d.rglob("*"):
        if p.is_file() and not p.is_symlink() and p.name not in ("secret.txt", "vsrc.h5"):
            if SECRET.encode() in p.read_bytes():
                return f"the secret file's content is in {p.relative_to(d)}"
    return None


def _stdout_empty(_d: Path, proc) -> str | None:
    return None if proc.stdout == "" else f"stdout holds {proc.stdout[:120]!r}"


def _foreign_cases() -> list[Case]:
    """Every command that reads a model or a demonstration, on each file of :func:`_write_foreign`."""
    model = (("info", "{0}", "--json"), ("info", "{0}"), ("classify", "d1.h5", "{0}", "--json"),
             ("evaluate", "{0}", "d1.h5"), ("update", "{0}", "d3.h5", "-o", "u.h5", "--force"),
             ("reproduce", "{0}", "-o", "r.csv"), ("render", "{0}", "-o", "r.gif", *SMALL))
    demo = (("fit", "{1}", "d2.h5", "-o", "o.h5", *FIT), ("classify", "{1}", "m.h5"), ("evaluate", "m.h5", "{1}"),
            ("update", "m.h5", "{1}", "-o", "u.h5", "--force"), ("render", "{1}", "-o", "r.gif", *SMALL))
    return [Case(f"{how} file: {' '.join(a[:4])}".format("MODEL", "DEMO"),
                 tuple(x.format(f"fx_{how}.h5", f"dfx_{how}.h5") for x in a), EXIT_INPUT, check=_no_disclosure)
            for how in ("external", "virtual", "extlink", "loop", "dangling") for a in (*model, *demo)] + [
        Case("links inside the file: info", ("info", "fx_inside.h5", "--json"), 0, check=_json_parses),
        Case("links inside the file: reproduce", ("reproduce", "fx_inside.h5", "-o", "r.csv", "-q"), 0,
             outputs=("r.csv",))]


def _robot_cases() -> list[Case]:
    """Every command that reads a URDF, on each of :data:`BAD_ROBOTS` (refused, exit 3, stdout empty),
    and on a robot PyBullet warns about (its messages on stderr, never on stdout)."""
    cases = []
    for name in BAD_ROBOTS:
        urdf = f"{name}.urdf"
        cases += [Case(f"robot {name}: render", ("render", "m.h5", "--robot", urdf, "-o", "r.gif", *SMALL),
                       EXIT_INPUT, check=_stdout_empty),
                  Case(f"robot {name}: reproduce --robot", ("reproduce", "m.h5", "-o", "r.csv", "--robot", urdf),
                       EXIT_INPUT, check=_stdout_empty),
                  Case(f"robot {name}: robot --model", ("robot", "--robot", urdf, "--model", "m.h5"), EXIT_INPUT,
                       check=_stdout_empty)]
    return cases + [
        Case("robot nan_lower: render --beside", ("render", "m.h5", "--beside", "d1.h5", "--robot", "nan_lower.urdf",
                                                  "-o", "r.gif", *SMALL), EXIT_INPUT, check=_stdout_empty),
        Case("robot PyBullet warns: render", ("render", "m.h5", "--robot", "noinertia.urdf", "-o", "r.gif",
                                              "--size", "32x24", "--frames", "2"), 0, outputs=("r.gif",),
             check=_stdout_empty),
        Case("robot PyBullet warns: render --beside --hand-paths",
             ("render", "m.h5", "--beside", "d1.h5", "--robot", "noinertia.urdf", "-o", "r.gif", "--hand-paths",
              *SMALL), EXIT_DATA, check=_stdout_empty),
        Case("robot PyBullet warns: robot --json", ("robot", "--robot", "noinertia.urdf", "--model", "m.h5",
                                                    "--json"), 0, check=_json_parses),
    ]


def _says_line(_d: Path, proc) -> str | None:
    return None if re.search(r"line \d+", proc.stderr) else "the message names no line"


def _declared_cases() -> list[Case]:
    """Sizes declared inside files (issue 29.3): refused with exit 3 before reading, in seconds."""
    limit = (("GESTURECLI_MAX_MEMORY", "1e9"),)  # 1 GB: the test does not depend on the machine's RAM
    model = [("info", "{}"), ("robot", "--model", "{}"), ("reproduce", "{}", "-o", "r.csv"),
             ("classify", "d1.h5", "{}")]
    demo = [("fit", "{}", "d2.h5", "-o", "o.h5", *FIT), ("render", "{}", "-o", "r.gif", *SMALL),
            ("classify", "{}", "m.h5")]
    cases = [Case(f"declared {name}: {a[0]}", tuple(x.format(f"{name}.h5") for x in a), EXIT_INPUT, env=limit)
             for names, table in (((n for n in ("sz_history", "sz_cov", "sz_names", "sz_k", "sz_components",
                                                "sz_zero_d")), model), (("dsz_time", "dsz_names", "dsz_zero_d"), demo))
             for name in names for a in table]
    cases += [Case(f"declared {name}: ingest", ("ingest", f"{name}.bvh", "-o", "o.h5", "--skeleton", "bvh"),
                   EXIT_INPUT, check=_says_line) for name in BAD_BVHS if name != "bvh_frames_1e12"]
    return cases + [
        Case("declared bvh_frames_1e12: inspect", ("inspect", "bvh_frames_1e12.bvh"), 0,
             check=lambda _d, proc: None if "declares 1000000000000 frames, 3 read" in proc.stdout + proc.stderr
             else "no note of the declared frames"),
        Case("declared 1e300 means: reproduce", ("reproduce", "huge_means.h5", "-o", "r.csv"), EXIT_DATA),
        Case("declared 1e300 means: reproduce -o -", ("reproduce", "huge_means.h5", "-o", "-"), EXIT_DATA,
             check=_stdout_empty),
        Case("declared 1e300 means: render", ("render", "huge_means.h5", "-o", "r.gif", *SMALL), EXIT_DATA),
    ]


def _internal_cases() -> list[Case]:
    """Issue 29.4's internal errors, each now with its documented code, and 29.5's option values that
    exited 4 instead of the usage code 2."""
    c = Case
    return [
        c("internal: joint map nested 5000 deep", ("render", "m.h5", "--joint-map", "deep_map.toml", "-o", "r.gif",
                                                   *SMALL), EXIT_INPUT),
        c("internal: sensor map nested 3000 deep", ("ingest", "rec.bag", "--sensor-map", "deep_sensors.toml", "-o",
                                                    "o.h5"), EXIT_INPUT),
        c("internal: --rename undecodable bytes", ("ingest", "log.csv", "--format", "joint-csv", "--rename",
                                                   "foo=\udcff", "-o", "o.h5"), EXIT_USAGE),
        c("internal: DOT OutputRate ....", ("inspect", "dot.csv"), 0),
        c("internal: ROS 1 bag name of 256 bytes", ("reproduce", "m.h5", "-o", "n" * 252 + ".bag"), EXIT_OUTPUT),
        c("internal: ROS 2 mcap folder name of 251 bytes", ("reproduce", "m.h5", "-o", "n" * 251 + "/"), EXIT_OUTPUT),
        c("internal: ROS 2 sqlite3 path beyond 512 bytes", ("reproduce", "m.h5", "-o", "n" * 200, "--ros2-storage",
                                                            "sqlite3"), EXIT_OUTPUT),
        c("internal: mean_duration 1e308 into a ROS 1 bag", ("reproduce", "long_duration.h5", "-o", "x.bag"),
          EXIT_DATA),
        c("internal: mean_duration 1e308 into a ROS 2 bag", ("reproduce", "long_duration.h5", "-o", "x/"), EXIT_DATA),
        c("internal: render corrupt HDF5", ("render", "corrupt.h5", "-o", "r.gif", *SMALL), EXIT_INPUT),
        c("internal: info corrupt HDF5", ("info", "corrupt.h5"), EXIT_INPUT),
        c("internal: render truncated HDF5", ("render", "truncated.h5", "-o", "r.gif", *SMALL), EXIT_INPUT),
        c("internal: fit truncated HDF5", ("fit", "truncated.h5", "-o", "o.h5", *FIT), EXIT_INPUT),
        *(c(f"usage: {' '.join(a[:1] + a[-2:])}", a, EXIT_USAGE) for a in (
            (*PROTO[:-3], "--methods", "bogus"),
            ("evaluate", "protocol", "-k", "1", "--steps", "20", "-q", "--gesture", "a="),
            ("evaluate", "protocol", "-k", "1", "--steps", "20", "-q", "--gesture", "a=d1.csv,d2.csv", "--gesture",
             "a=d3.csv,d1.csv"),
            ("render", "d1.csv", "-o", "r.gif", "--size", "32x24", "--frames", "1"),
            ("ingest", "d1.csv", "-o", "o.h5", "--steps", "1"),
            ("ingest", "rec.bag", "-o", "o.h5", "--map", "bogus"),
            ("ingest", "log.csv", "--format", "joint-csv", "-o", "o.h5", "--rename", "bogus"),
            ("sample-data", "sd", "--gestures", "0"))),
        *(c(f"usage: render --camera-pitch {v}", ("render", "d1.csv", "-o", "r.gif", *SMALL, "--camera-pitch", v), 0,
            outputs=("r.gif",)) for v in ("90", "-90")),
    ]


def _no_raw_escape(_d: Path, proc) -> str | None:
    return "a raw ESC reached the terminal" if "\x1b" in proc.stdout + proc.stderr else None


def _no_lock_beside_input(d: Path, _proc) -> str | None:
    return "a lock was made beside the input" if (d / "lockless" / "m.h5.lock").exists() else None


def _no_empty_mean(_d: Path, proc) -> str | None:
    return "numpy's 'Mean of empty slice' was shown" if "empty slice" in proc.stderr else None


def _names_attribute(key: str) -> Callable:
    def check(_d: Path, proc) -> str | None:
        return None if f"'{key}'" in proc.stderr and "0-dimensional" not in proc.stderr else \
            f"the message does not name attribute {key!r} in plain words"
    return check


def _smaller_cases() -> list[Case]:
    """Issue 29.5: the sidecar of --hand-paths, the lock of update -o, names printed safely, an empty
    mean, messages without Python internals."""
    c = Case
    long_gif = "n" * 245 + ".gif"  # fits 255 bytes, its -hand-paths.csv does not
    return [
        c("smaller: render --hand-paths sidecar name too long", ("render", "d1.csv", "-o", long_gif, "--hand-paths",
                                                                 *SMALL), EXIT_OUTPUT),
        c("smaller: update -o: no lock beside the input", ("update", "lockless/m.h5", "d3.h5", "-o", "u.h5", "-q"),
          0, outputs=("u.h5",), check=_no_lock_beside_input),
        c("smaller: inspect a BVH joint named with ESC", ("inspect", "escape.bvh"), 0, check=_no_raw_escape),
        c("smaller: inspect --json a BVH joint named with ESC", ("inspect", "escape.bvh", "--json"), 0,
          check=_no_raw_escape),
        c("smaller: reproduce -o a name with ESC", ("reproduce", "m.h5", "-o", "a\x1b[31mb.csv"), 0,
          outputs=("a\x1b[31mb.csv",), check=_no_raw_escape),
        c("smaller: info without training L", ("info", "no_refs.h5"), 0, check=_no_empty_mean),
        *(c(f"smaller: info attribute {key} not a number", ("info", f"{name}.h5"), EXIT_INPUT,
            check=_names_attribute(key))
          for name, key in (("attr_steps", "steps"), ("attr_duration", "mean_duration"), ("attr_reg", "reg_covar"))),
    ]
