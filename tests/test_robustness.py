"""Robustness: fuzzed demonstration files, numerical edge cases, determinism."""

from __future__ import annotations

import string
from dataclasses import replace

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from synthetic import synthetic_demonstration

from gesturecli import storage
from gesturecli.demonstration import Demonstration
from gesturecli.errors import EXIT_DATA, EXIT_NUMERICAL, GestureError
from gesturecli.model import fit_model

from conftest import assert_clean_error, run_cli

FUZZ = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def _valid_or_clean_error(path):
    try:
        demo = storage.read_demonstration(path)
    except GestureError:
        return None
    assert isinstance(demo, Demonstration)
    assert np.all(np.isfinite(demo.angles[:, demo.recorded]))
    return demo


@FUZZ
@given(data=st.binary(max_size=2000))
def test_random_bytes_give_clean_errors(tmp_path, data):
    for suffix in (".csv", ".h5"):
        path = tmp_path / f"fuzz{suffix}"
        path.write_bytes(data)
        _valid_or_clean_error(path)


@FUZZ
@given(text=st.text(alphabet=string.digits + ",.-e\n#:nainf tme", max_size=400))
def test_csv_like_text_gives_clean_errors(tmp_path, text):
    path = tmp_path / "fuzz.csv"
    path.write_text("time,a,b\n" + text)
    _valid_or_clean_error(path)


@pytest.fixture(scope="module")
def demo_bytes(tmp_path_factory):
    d = tmp_path_factory.mktemp("demo")
    demo = synthetic_demonstration(0, seed=1, n_samples=60)
    storage.write_demonstration(demo, d / "d.h5")
    storage.write_demonstration(demo, d / "d.csv")
    return (d / "d.h5").read_bytes(), (d / "d.csv").read_text()


@FUZZ
@given(cut=st.floats(0.0, 1.0))
def test_truncated_files_give_clean_errors(tmp_path, demo_bytes, cut):
    h5, csv_text = demo_bytes
    (tmp_path / "t.h5").write_bytes(h5[: int(len(h5) * cut)])
    _valid_or_clean_error(tmp_path / "t.h5")
    (tmp_path / "t.csv").write_text(csv_text[: int(len(csv_text) * cut)])
    _valid_or_clean_error(tmp_path / "t.csv")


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
    got = _valid_or_clean_error(path)
    if got is not None:
        # Valid only when every column is either complete or entirely missing.
        assert got.joint_names == tuple(np.asarray(demo.joint_names)[order])
        np.testing.assert_array_equal(got.angles[:, got.recorded], angles[:, got.recorded])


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
