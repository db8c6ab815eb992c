"""Robustness: fuzzed demonstration files, numerical edge cases, determinism."""

from __future__ import annotations

import string
import warnings
from dataclasses import replace
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st
from synthetic import synthetic_demonstration

from gesturecli import storage
from gesturecli.demonstration import MAX_ABS_ANGLE, Demonstration
from gesturecli.errors import EXIT_DATA, EXIT_INPUT, EXIT_NUMERICAL, GestureError
from gesturecli.model import fit_model

from conftest import assert_clean_error, run_cli

FUZZ = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def _read(path: Path) -> tuple[Demonstration | None, GestureError | None, list[str]]:
    """The demonstration read from ``path`` or the gesturecli error, and the warnings."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            demo = storage.read_demonstration(path)
        except GestureError as exc:
            return None, exc, [str(w.message) for w in caught]
    return demo, None, [str(w.message) for w in caught]


def _assert_refused(error: GestureError | None, path: Path) -> None:
    """Exit code 3 (input) or 4 (data), a one-line message naming the file."""
    assert error is not None, f"{path.name}: accepted, expected a refusal"
    msg = str(error)
    assert error.exit_code in (EXIT_INPUT, EXIT_DATA), (error.exit_code, msg)
    assert msg.strip() and "\n" not in msg, repr(msg)
    assert str(path) in msg, f"the message does not name the file: {msg}"


def _assert_same(got: Demonstration, want: Demonstration, rows: int | None = None) -> None:
    n = want.n_samples if rows is None else rows
    np.testing.assert_array_equal(got.time, want.time[:n])
    np.testing.assert_array_equal(got.angles, want.angles[:n])
    assert got.joint_names == want.joint_names
    np.testing.assert_array_equal(got.recorded, want.recorded)


@FUZZ
@given(data=st.binary(max_size=2000))
def test_random_bytes_give_clean_errors(tmp_path, data):
    for suffix in (".csv", ".h5"):
        path = tmp_path / f"fuzz{suffix}"
        path.write_bytes(data)
        demo, error, _ = _read(path)
        _assert_refused(error, path)


def _expected_csv(text: str) -> tuple[np.ndarray, np.ndarray] | None:
    """What a demonstration CSV of joints a, b holds, by docs/formats.md's rules; None if invalid.

    Blank lines and ``#`` lines are skipped; every other line has a time and two cells, each a
    number, or empty / nan / NaN for no value; time finite and strictly increasing, at least 2
    rows; a column with no value at all is an unrecorded joint, the others finite and within
    +-1e6; at least one recorded joint.
    """
    rows = []
    for line in text.splitlines()[1:]:
        if not line.strip() or line.strip().startswith("#"):
            continue
        cells = line.split(",")
        if len(cells) != 3:
            return None
        try:
            rows.append([np.nan if c.strip() in ("", "nan", "NaN") else float(c) for c in cells])
        except ValueError:
            return None
    if len(rows) < 2:
        return None
    arr = np.array(rows)
    time, angles = arr[:, 0], arr[:, 1:]
    if not np.all(np.isfinite(time)) or np.any(np.diff(time) <= 0):
        return None
    recorded = ~np.all(np.isnan(angles), axis=0)
    rec = angles[:, recorded]
    if not recorded.any() or not np.all(np.isfinite(rec)) or np.any(np.abs(rec) > MAX_ABS_ANGLE):
        return None
    return time, angles


#: Cells of CSV-like rows: numbers, empty and NaN cells, and the near misses of numbers.
_CELLS = st.one_of(st.sampled_from(["", "nan", "NaN", "inf", "-inf", "-nan", "-", "1e", ".", "e5", "1.5e3",
                                    "2e6", " 0.5 ", "1,5"]),
                   st.floats(-10, 10).map(repr), st.integers(-5, 40).map(str))
_LINES = st.one_of(st.lists(_CELLS, min_size=2, max_size=4).map(",".join),
                   st.sampled_from(["", "  ", "# note", "# key: value", "#:", " # indented"]),
                   st.text(alphabet=string.digits + ",.-e#:nainf tme", max_size=30))
CSV_LIKE = st.one_of(st.text(alphabet=string.digits + ",.-e\n#:nainf tme", max_size=400),
                     st.lists(_LINES, max_size=12).map("\n".join))


@FUZZ
@given(text=CSV_LIKE)
def test_csv_like_text_gives_the_values_or_a_clean_error(tmp_path, text):
    """Accepted exactly when the text is a valid demonstration, with its values; else refused, naming the file."""
    path = tmp_path / "fuzz.csv"
    path.write_text("time,a,b\n" + text + "\n")
    demo, error, _ = _read(path)
    expected = _expected_csv("time,a,b\n" + text)
    event("valid" if expected is not None else "invalid")
    if expected is None:
        _assert_refused(error, path)
        return
    assert error is None, f"refused a valid file: {error}"
    np.testing.assert_array_equal(demo.time, expected[0])
    np.testing.assert_array_equal(demo.angles, expected[1])
    assert demo.joint_names == ("a", "b")


@FUZZ
@given(rows=st.lists(st.tuples(st.floats(1e-3, 10.0), st.floats(-1e6, 1e6), st.floats(-1e6, 1e6)),
                     min_size=2, max_size=30))
def test_well_formed_csv_reads_back_exactly(tmp_path, rows):
    """The positive control of the test above: valid files of any finite values are read exactly."""
    time = np.cumsum([r[0] for r in rows])
    angles = np.array([r[1:] for r in rows])
    assume(np.all(np.diff(time) > 0))
    lines = ["time,a,b"] + [f"{float(t)!r},{float(a)!r},{float(b)!r}" for t, (a, b) in zip(time, angles)]
    path = tmp_path / "ok.csv"
    path.write_text("\n".join(lines) + "\n")
    demo, error, caught = _read(path)
    assert error is None, error
    assert _expected_csv("\n".join(lines)) is not None
    np.testing.assert_array_equal(demo.time, time)
    np.testing.assert_array_equal(demo.angles, angles)
    assert not caught, caught


@pytest.fixture(scope="module")
def demo_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("demo")
    demo = synthetic_demonstration(0, seed=1, n_samples=60)
    storage.write_demonstration(demo, d / "d.h5")
    storage.write_demonstration(demo, d / "d.csv")
    return demo, (d / "d.h5").read_bytes(), (d / "d.csv").read_text()


def test_clean_files_read_back_the_demonstration(tmp_path, demo_files):
    """The control of the truncation test: both unmutated files give the demonstration written."""
    demo, h5, csv_text = demo_files
    (tmp_path / "d.h5").write_bytes(h5)
    (tmp_path / "d.csv").write_text(csv_text)
    for name in ("d.h5", "d.csv"):
        got, error, caught = _read(tmp_path / name)
        assert error is None and not caught, (error, caught)
        _assert_same(got, demo)
        assert got.gesture == demo.gesture and got.modality == demo.modality


@FUZZ
@given(cut=st.floats(0.0, 1.0))
def test_truncated_files(tmp_path, demo_files, cut):
    """A cut HDF5 file is refused; a cut CSV is refused or gives the first rows (a last row cut short is warned)."""
    demo, h5, csv_text = demo_files
    path = tmp_path / "t.h5"
    path.write_bytes(h5[: int(len(h5) * cut)])
    got, error, _ = _read(path)
    if int(len(h5) * cut) == len(h5):
        _assert_same(got, demo)
    else:
        _assert_refused(error, path)
    path = tmp_path / "t.csv"
    path.write_text(csv_text[: int(len(csv_text) * cut)])
    got, error, caught = _read(path)
    if error is not None:
        _assert_refused(error, path)
        return
    n = got.n_samples
    np.testing.assert_array_equal(got.time[:-1], demo.time[: n - 1])
    np.testing.assert_array_equal(got.angles[:-1], demo.angles[: n - 1])
    if not any("truncated" in w for w in caught):
        np.testing.assert_array_equal(got.angles[-1], demo.angles[n - 1])


@FUZZ
@given(seed=st.integers(0, 2**32 - 1), nan_share=st.floats(0.0, 0.2))
def test_shuffled_columns_and_random_nans(tmp_path, seed, nan_share):
    rng = np.random.default_rng(seed)
    demo = synthetic_demonstration(1, seed=seed % 100, n_samples=40)
    order = rng.permutation(demo.n_joints)
    angles = demo.angles[:, order].copy()
    angles[rng.random(angles.shape) < nan_share] = np.nan
    lines = ["time," + ",".join(np.asarray(demo.joint_names)[order])]
    for t, row in zip(demo.time, angles):
        lines.append(",".join([repr(float(t))] + ["" if np.isnan(v) else repr(float(v)) for v in row]))
    path = tmp_path / "s.csv"
    path.write_text("\n".join(lines) + "\n")
    got, error, _ = _read(path)
    missing = np.isnan(angles)
    # Valid exactly when every column is either complete or entirely missing (an unrecorded joint).
    if np.any(missing.any(axis=0) & ~missing.all(axis=0)) or missing.all():
        _assert_refused(error, path)
        return
    assert error is None, error
    assert got.joint_names == tuple(np.asarray(demo.joint_names)[order])
    np.testing.assert_array_equal(got.recorded, ~missing.all(axis=0))
    np.testing.assert_array_equal(got.angles[:, got.recorded], angles[:, got.recorded])
    np.testing.assert_array_equal(got.time, demo.time)


def test_constant_joint_fits(tmp_path):
    demo = synthetic_demonstration(2, seed=0)
    angles = demo.angles.copy()
    angles[:, 0] = 0.25  # the torso does not move at all
    path = tmp_path / "c.h5"
    storage.write_demonstration(demo.with_angles(angles), path)
    proc = run_cli("fit", path, "-o", tmp_path / "m.h5")
    assert proc.returncode == 0, proc.stderr
    m = storage.read_model(tmp_path / "m.h5")
    assert np.all(np.isfinite(m.gmm.covariances))
    np.testing.assert_allclose(m.latent.mean[0], 0.25)


def test_duplicated_demonstration_fits():
    demo = synthetic_demonstration(2, seed=0)
    m = fit_model([demo, demo, demo], seed=0)
    assert m.n_points == 300 and np.all(np.isfinite(m.gmm.means))


def test_single_posture_gesture_is_a_clear_error(tmp_path):
    demo = synthetic_demonstration(2, seed=0)
    still = demo.with_angles(np.tile(demo.angles[10], (demo.n_samples, 1)))
    path = tmp_path / "still.h5"
    storage.write_demonstration(still, path)
    proc = run_cli("fit", path, "-o", tmp_path / "m.h5")
    assert_clean_error(proc, EXIT_DATA)
    assert not (tmp_path / "m.h5").exists()


def test_k_larger_than_the_data_supports(tmp_path):
    path = tmp_path / "d.h5"
    storage.write_demonstration(synthetic_demonstration(2, seed=0), path)
    proc = run_cli("fit", path, "-o", tmp_path / "m.h5", "--components", "40")
    assert_clean_error(proc, EXIT_DATA)
    assert "fewer than the" in proc.stderr
    # Collapsing components without regularisation: a numerical error, never NaN saved.
    proc = run_cli("fit", path, "-o", tmp_path / "m.h5", "--components", "9", "--reg-covar", "0",
                   "--latent-dims", "1", "--steps", "100")
    if proc.returncode != 0:
        assert_clean_error(proc, proc.returncode)
        assert proc.returncode in (EXIT_DATA, EXIT_NUMERICAL)
        assert not (tmp_path / "m.h5").exists()
    else:
        assert np.all(np.isfinite(storage.read_model(tmp_path / "m.h5").gmm.covariances))


def _contents(path):
    out = {}
    with h5py.File(path, "r") as f:
        def visit(name, obj):
            if name == "history/timestamp":
                return
            if isinstance(obj, h5py.Dataset):
                out[name] = obj[()].tobytes() if obj.dtype.kind != "O" else tuple(obj[()])
        f.visititems(visit)
        for key, value in f.attrs.items():
            out["@" + key] = value
    return out


def test_same_inputs_and_seed_give_bit_identical_models(tmp_path):
    demos = []
    for s in range(2):
        p = tmp_path / f"d{s}.h5"
        storage.write_demonstration(replace(synthetic_demonstration(3, seed=s), gesture="g"), p)
        demos.append(p)
    for name in ("a", "b"):
        assert run_cli("fit", demos[0], "-o", tmp_path / f"{name}.h5", "--seed", "4").returncode == 0
        assert run_cli("update", tmp_path / f"{name}.h5", demos[1], "--method", "generative",
                       "--seed", "9", "--force").returncode == 0
    a, b = _contents(tmp_path / "a.h5"), _contents(tmp_path / "b.h5")
    assert a.keys() == b.keys()
    for key in a:
        assert np.array_equal(a[key], b[key]) if isinstance(a[key], np.ndarray) else a[key] == b[key], key
