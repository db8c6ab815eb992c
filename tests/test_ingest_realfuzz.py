"""``gesturecli ingest`` on every real recording and on mutations of them: never a traceback.

Controls: each file of ``../shared/realdata`` ingested unmutated, with the options it needs,
ends as expected (written, or the documented refusal). Property: a real file truncated, with
bytes flipped, with a topic (bags) or a column (text exports) removed, ingested with options drawn
among the documented ones, ends with exit code 0 or a documented error code (2, 3, 4, 5) and a
one-line ``error:`` message, never ``internal error`` or a traceback. The command line is run
in-process through :func:`gesturecli.cli.main` (argument parsing, error mapping and exit codes
are the real ones; a process per case would cost a second of start-up each). The number of cases
is ``FUZZ_REAL_EXAMPLES`` (default 30, about 30 s).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest
from helpers import run_in_process
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import REALDATA, run_cli

FUZZ = settings(max_examples=int(os.environ.get("FUZZ_REAL_EXAMPLES", 30)), deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
#: Exit codes ingest may end with (docs/cli.md#exit-codes): success, usage, input, data, numerical.
DOCUMENTED = {0, 2, 3, 4, 5}

SKELETONS = {
    "one.toml": """name = "one"
[calibration]
heading = "world"
[segments.torso]
aliases = ["torso", "imu"]
[[joints]]
name = "waist"
proximal = "world"
distal = "torso"
dofs = [{ angle = "z", robot_joint = "waist_yaw" }, { angle = "y", robot_joint = "waist_pitch" },
        { angle = "x", robot_joint = "waist_roll" }]
""",
    "kuka.toml": 'extends = "default"\n[kinesthetic.rename]\n' + "".join(
        f'lwr_arm_{i}_joint = "{j}"\n' for i, j in enumerate(
            ["r_shoulder_flexion", "r_shoulder_abduction", "r_shoulder_rotation", "r_elbow_flexion",
             "r_wrist_rotation", "r_hand", "waist_yaw"])),
    "servo.toml": 'extends = "default"\n[kinesthetic.rename]\nq0 = "head_pan"\nq1 = "head_tilt"\nq2 = "head_roll"\n',
}

#: Every real input: (path under realdata, options, expected exit codes unmutated).
MT = "xsens-mtmanager/"
CASES = [
    ((MT + "MT_012005D6_031-000_00B421AF.txt", MT + "MT_012005D6_031-000_00B4227B.txt"),
     ("--skeleton", "leg", "--map", "00B421AF=shank", "--map", "00B4227B=thigh"), {0}),
    ((MT + "MT_012005D6-000_sit_to_stand-000_00B421ED.txt",), ("--map", "00B421ED=torso"), {0}),
    ((MT + "test1_00B421E6.txt",), ("--map", "00B421E6=torso"), {0}),
    ((MT + "MT46_01-000_00B42D4D.txt",), ("--map", "00B42D4D=torso"), {0}),
    ((MT + "MT46_01-000_00B42D4E.txt",), ("--map", "00B42D4E=torso"), {0}),
    ((MT + "MT_01200312-002-000_00B474BA.txt",), ("--map", "00B474BA=torso"), {0}),
    ((MT + "MT_01200454_000-000_00B40DE4.txt",), ("--map", "00B40DE4=torso"), {0}),
    ((MT + "MT2022_ACC_GYRO_ROT_ALL_TAB_NAN_00B42D4B.txt",), ("--map", "00B42D4B=torso"), {0}),
    ((MT + "MT2022_ACC_GYRO_ROT_EULER_TAB_00B42D4F.txt",), ("--map", "00B42D4F=torso"), {0}),
    ((MT + "MT2022_ACC_GYRO_ROT_MAT_COMMA_00B42D4B.txt",), ("--map", "00B42D4B=torso"), {0}),
    ((MT + "MT2022_ACC_GYRO_ROT_MAT_SEMICOLON_00B42D4B.txt",), ("--map", "00B42D4B=torso"), {0}),
    ((MT + "MT2022_ACC_GYRO_ROT_MAT_SPACE_00B42D4B.txt",), ("--map", "00B42D4B=torso"), {0}),
    ((MT + "MT2022_ACC_00B42D4B.txt",), ("--map", "00B42D4B=torso"), {3}),  # no orientation columns
    ((MT + "apdm_format7.csv",), ("--map", "Lumbar=torso"), {0}),
    ((MT + "imuData01.csv",), ("--map", "Upper=torso"), {0}),
    ((MT + "myIMUMappings.xml",), (), {3}),
    (("mvnx/test_mocap.mvnx",), ("--skeleton", "mvn"), {0}),
    (("mvnx/Meri-020.mvnx",), ("--skeleton", "mvn"), {0}),
    (("rosbag1/test2.bag",), ("--map", "/imu/data=torso"), {0}),
    (("rosbag1/phidgets_imu_upside_down.bag",), ("--map", "/imu/data_raw=torso"), {4}),  # no orientation
    (("jointstate/kuka_honeypot_test.bag",), ("--skeleton", "kuka.toml"), {0}),
    (("rosbag2-jointstate/ats_ros2bag_ats_2025-12-02_12-44-28",),
     ("--skeleton", "servo.toml", "--topic", "/servo/out/state"), {0}),
    (("pose/rbm_test.bag",), ("--map", "/vicon/t265_tracker/t265_tracker=torso"), {0}),
    (("xsensdot/kashyap_logfile_D4-22-CD-00-8C-B7.csv",), ("--map", "D4-22-CD-00-8C-B7=torso"), {0}),
    (("bvh/pymo_AV_8Walk_Meredith_HVHA_Rep1.bvh",), ("--skeleton", "bvh"), {0}),
    (("bvh/mvn_test_mocap.bvh",), (), {0}),  # any exporter's BVH: no skeleton needed
]
#: Options that need the single-segment skeleton when none is given.
ONE = ("--skeleton", "one.toml")

OPTIONS = st.lists(st.sampled_from([
    ("--steps", "0"), ("--steps", "2"), ("--steps", "1"), ("--trim-still",), ("--max-gap", "0.01"),
    ("--max-gap", "2"), ("--calibration-frames", "0"), ("--calibration-frames", "1"),
    ("--calibration", "file"), ("--calibration", "first-frames"), ("--calibration", "tpose"),
    ("--calibration", "npose"), ("--heading", "auto"), ("--heading", "hinge"), ("--heading", "world"),
    ("--heading", "torso:x"), ("--clock", "header"), ("--clock", "record"), ("--rate", "15"),
    ("--rate", "100"), ("--allow-constant",), ("--modality", "kinesthetic"), ("--modality", "other"),
    ("--format", "xsens"), ("--format", "mvnx"), ("--format", "rosbag"), ("--format", "csv"),
    ("--format", "joint-csv"), ("--format", "bvh"), ("--format", "xsensdot"), ("--format", "apdm"),
    ("--topic", "/servo/out/state"), ("--rename", "q0=head_pan"),
]), max_size=3)


def _args(case, folder: Path, inputs: list[Path], extra=()) -> list[str]:
    paths, opts, _ = case
    opts = list(opts)
    if "--skeleton" not in opts and "--map" in opts and "torso" in " ".join(opts) \
            and not any("leg" in o for o in opts):
        opts = list(ONE) + opts
    opts = [str(folder / o) if o.endswith(".toml") else o for o in opts]
    return ["ingest", *map(str, inputs), "-o", str(folder / "out.h5"), "-q", *opts,
            *(a for group in extra for a in group)]


def _run(argv: list[str]) -> tuple[int, str]:
    """``gesturecli ARGV`` in-process: (exit code, stderr)."""
    code, _, err = run_in_process(*argv)
    return code, err


def _folder(tmp: Path) -> Path:
    for name, text in SKELETONS.items():
        (tmp / name).write_text(text)
    return tmp


def _check(code: int, stderr: str, argv) -> None:
    assert "Traceback" not in stderr and "internal error" not in stderr, (argv, stderr)
    assert code in DOCUMENTED, (argv, code, stderr)
    if code:
        lines = [ln for ln in stderr.splitlines() if ln.strip()]
        assert lines and (lines[-1].startswith("error:") or code == 2), (argv, stderr)


#: What each unmutated input gives, from ../shared/realdata/README.md (format, rate, rows) and the
#: case's skeleton (the robot joints it drives: one.toml 3, leg 6, kuka.toml 7 renamed, servo.toml 3,
#: MVN and BVH the 16): (reader, modality, recorded joints, sample rate Hz and its relative
#: tolerance, duration s or None). Durations are (rows - 1) / rate, within one sample.
#: A refusal: the words of its reason.
MT_SNIPPET = ("xsens", "sensors", 3, 100.0, 0.01, None)  # the 5-row snippets, 100 Hz
EXPECTED = {
    MT + "MT_012005D6_031-000_00B421AF.txt": ("xsens", "sensors", 6, 100.0, 0.01, 3368 / 100),
    MT + "MT_012005D6-000_sit_to_stand-000_00B421ED.txt": ("xsens", "sensors", 3, 40.0, 0.01, None),
    **{MT + name: MT_SNIPPET for name in (
        "test1_00B421E6.txt", "MT46_01-000_00B42D4D.txt", "MT46_01-000_00B42D4E.txt",
        "MT_01200312-002-000_00B474BA.txt", "MT_01200454_000-000_00B40DE4.txt",
        "MT2022_ACC_GYRO_ROT_ALL_TAB_NAN_00B42D4B.txt", "MT2022_ACC_GYRO_ROT_EULER_TAB_00B42D4F.txt",
        "MT2022_ACC_GYRO_ROT_MAT_COMMA_00B42D4B.txt", "MT2022_ACC_GYRO_ROT_MAT_SEMICOLON_00B42D4B.txt",
        "MT2022_ACC_GYRO_ROT_MAT_SPACE_00B42D4B.txt")},
    MT + "MT2022_ACC_00B42D4B.txt": "no orientation columns",
    MT + "apdm_format7.csv": ("apdm", "sensors", 3, 128.0, 0.01, None),
    MT + "imuData01.csv": ("csv", "sensors", 3, 128.0, 0.01, None),  # APDM columns, no Format=7 line
    MT + "myIMUMappings.xml": "unknown format",
    "mvnx/test_mocap.mvnx": ("mvnx", "sensors", 16, 60.0, 0.01, 111 / 60),  # 112 normal frames, as its BVH
    "mvnx/Meri-020.mvnx": ("mvnx", "sensors", 16, 240.0, 0.01, None),
    "rosbag1/test2.bag": ("rosbag", "sensors", 3, 50.0, 0.01, 3060 / 50),
    "rosbag1/phidgets_imu_upside_down.bag": "carries no orientation",
    "jointstate/kuka_honeypot_test.bag": ("rosbag", "kinesthetic", 7, 100.0, 0.01, 4100 / 100),
    "rosbag2-jointstate/ats_ros2bag_ats_2025-12-02_12-44-28": ("rosbag", "kinesthetic", 3, 15.0, 0.1, None),
    "pose/rbm_test.bag": ("rosbag", "sensors", 3, 50.0, 0.01, 56 / 50),
    "xsensdot/kashyap_logfile_D4-22-CD-00-8C-B7.csv": ("xsensdot", "sensors", 3, 60.0, 0.01, None),
    "bvh/pymo_AV_8Walk_Meredith_HVHA_Rep1.bvh": ("bvh", "sensors", 16, 120.0, 0.01, 1063 / 120),
    "bvh/mvn_test_mocap.bvh": ("bvh", "sensors", 16, 60.0, 0.01, 111 / 60),
}


def test_every_case_has_its_expected_output():
    assert sorted(EXPECTED) == sorted(c[0][0] for c in CASES)


@pytest.mark.parametrize("case", CASES, ids=lambda c: Path(c[0][0]).name)
def test_real_files_unmutated(realdata, tmp_path, case):
    """Each real input ends as expected, and gives what it should: the demonstration its format,
    rate and length make (the defaults resample it to ``DEFAULT_STEPS`` points), or the refusal
    naming the file and why, with no output left."""
    from gesturecli import storage
    from gesturecli.defaults import DEFAULT_STEPS

    folder = _folder(tmp_path)
    argv = _args(case, folder, [realdata / p for p in case[0]])
    code, stderr = _run(argv)
    _check(code, stderr, argv)
    assert code in case[2], (argv, code, stderr)
    expected = EXPECTED[case[0][0]]
    if code:
        assert not (folder / "out.h5").exists() and expected in stderr, stderr
        assert str(realdata / case[0][0]) in stderr, stderr  # the message names the file
        return
    reader, modality, n_recorded, rate, rel, duration = expected
    demo = storage.read_demonstration(folder / "out.h5")
    assert (demo.metadata["reader"], demo.modality) == (reader, modality)
    assert demo.n_samples == DEFAULT_STEPS and int(demo.recorded.sum()) == n_recorded, demo.joint_names
    assert np.isfinite(demo.angles[:, demo.recorded]).all()
    assert float(demo.metadata["sample_rate_hz"]) == pytest.approx(rate, rel=rel)
    if duration is not None:  # within one sample of the recording's span
        assert abs(demo.duration - duration) <= 1.0 / rate, (demo.duration, duration)


def test_a_real_file_through_a_real_process(realdata, tmp_path):
    """One control as a real process: the in-process runs above see what a user sees (the same
    exit code, messages and demonstration)."""
    from gesturecli import storage

    case = next(c for c in CASES if c[0][0].startswith("rosbag2-jointstate/"))  # the ROS 2 JointState bag
    runs = {}
    for how in ("process", "in-process"):
        (tmp_path / how).mkdir()
        folder = _folder(tmp_path / how)
        argv = _args(case, folder, [realdata / case[0][0]])
        if how == "process":
            proc = run_cli(*argv)
            code, out, err = proc.returncode, proc.stdout, proc.stderr
        else:
            code, out, err = run_in_process(*argv)
        assert code == 0 and out == "", (how, code, err)
        runs[how] = (err.replace(str(folder), "FOLDER"), storage.read_demonstration(folder / "out.h5"))
    (err_p, demo_p), (err_i, demo_i) = runs["process"], runs["in-process"]
    assert err_p == err_i
    assert demo_p.modality == "kinesthetic" and demo_p.n_samples >= 2 and demo_p.recorded.any()
    assert np.isfinite(demo_p.angles[:, demo_p.recorded]).all()
    assert demo_p.joint_names == demo_i.joint_names and demo_p.modality == demo_i.modality
    np.testing.assert_array_equal(demo_p.time, demo_i.time)
    np.testing.assert_array_equal(demo_p.angles, demo_i.angles)
    np.testing.assert_array_equal(demo_p.recorded, demo_i.recorded)


# ----------------------------------------------------------------------------- mutations


def _drop_topic(src: Path, dst: Path, pick: int) -> None:
    """A ROS 1 bag without one of its topics."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag1 import Writer

    with AnyReader([src]) as reader:
        topics = sorted({c.topic for c in reader.connections})
        gone = topics[pick % len(topics)]
        keep = [c for c in reader.connections if c.topic != gone]
        with Writer(dst) as writer:
            out = {c.id: writer.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data, md5sum=c.digest)
                   for c in keep}
            if keep:  # (no connections means every message to rosbags)
                for conn, t, raw in reader.messages(connections=keep):
                    writer.write(out[conn.id], t, raw)


def _drop_column(data: bytes, pick: int) -> bytes:
    """A text export without one of its columns (the separator guessed from the header line)."""
    lines = data.decode("utf-8", errors="replace").splitlines()
    header = next((i for i, ln in enumerate(lines) if ln and not ln.startswith(("//", "#"))), 0)
    sep = max("\t,; ", key=lines[header].count) if lines else ","
    width = lines[header].count(sep) + 1 if lines else 1
    k = pick % width
    out = [sep.join(c for j, c in enumerate(ln.split(sep)) if j != k) if i >= header else ln
           for i, ln in enumerate(lines)]
    return ("\n".join(out) + "\n").encode()


def _mutate(src: Path, dst: Path, how: str, frac: float, seed: int) -> None:
    if src.is_dir():  # a ROS 2 bag folder: mutate its storage file
        shutil.copytree(src, dst)
        target = next(dst.glob("*.mcap"))
        _mutate_file(target, target, how if how != "drop" else "flip", frac, seed)
        return
    if how == "drop" and src.suffix == ".bag":
        _drop_topic(src, dst, seed)
        return
    _mutate_file(src, dst, how, frac, seed)


def _mutate_file(src: Path, dst: Path, how: str, frac: float, seed: int) -> None:
    data = src.read_bytes()
    if how == "truncate":
        data = data[: int(len(data) * frac)]
    elif how == "flip":
        buf = bytearray(data)
        rng = np.random.default_rng(seed)
        for pos in rng.integers(0, max(len(buf), 1), 1 + int(frac * 20)):
            if buf:
                buf[pos] = int(rng.integers(0, 256))
        data = bytes(buf)
    elif how == "drop":
        data = _drop_column(data, seed)
    dst.write_bytes(data)


@FUZZ
@given(case=st.sampled_from(CASES), how=st.sampled_from(["none", "truncate", "flip", "drop"]),
       frac=st.floats(0.0, 1.0), seed=st.integers(0, 2**16), extra=OPTIONS)
def test_mutated_real_files_never_crash(realdata, case, how, frac, seed, extra):
    with tempfile.TemporaryDirectory() as tmp:
        folder = _folder(Path(tmp))
        inputs = []
        for k, rel in enumerate(case[0]):
            src = realdata / rel
            dst = folder / f"in{k}" / src.name
            dst.parent.mkdir()
            if k == 0:
                _mutate(src, dst, how, frac, seed)
            else:
                dst = src
            inputs.append(dst)
        argv = _args(case, folder, inputs, extra)
        code, stderr = _run(argv)
        _check(code, stderr, argv)


def test_every_real_file_has_a_case():
    """The controls cover every file of the shared folder (a new file needs a case)."""
    if not REALDATA.is_dir():
        pytest.skip(f"real-data folder {REALDATA} is absent")
    covered = {str(Path(p)) for c in CASES for p in c[0]}
    files = {str(p.relative_to(REALDATA)) for p in REALDATA.rglob("*") if p.is_file() and p.name != "README.md"}
    files = {f if not f.startswith("rosbag2-jointstate/") else str(Path(f).parent) for f in files}
    assert files <= covered, sorted(files - covered)
