"""Demonstration and model files, and the batch model pipeline."""

from __future__ import annotations

from dataclasses import replace

import h5py
import numpy as np
import pytest
from synthetic import synthetic_demonstration

from gesturecli import storage
from gesturecli.demonstration import Demonstration, resample
from gesturecli.errors import DataError, InputError, OutputError
from gesturecli.model import fit_model, reproduce
from gesturecli.recognition import recognition_threshold


@pytest.fixture(scope="module")
def demos():
    return [synthetic_demonstration(2, seed=s, n_samples=140) for s in range(3)]


@pytest.fixture(scope="module")
def model(demos):
    return fit_model(demos[:1], seed=1)


def test_demonstration_csv_and_h5_give_the_same_object(tmp_path):
    mask = np.ones(16, dtype=bool)
    mask[1:4] = False  # head not recorded
    demo = synthetic_demonstration(1, seed=3, recorded=mask, modality="kinesthetic")
    demo = replace(demo, metadata={"calibration": "first 10 frames", "rate_hz": 1000.0})
    for suffix in (".h5", ".csv"):
        path = tmp_path / f"d{suffix}"
        storage.write_demonstration(demo, path)
        back = storage.read_demonstration(path)
        np.testing.assert_array_equal(back.time, demo.time)
        np.testing.assert_array_equal(back.angles, demo.angles)  # NaN == NaN for unrecorded
        assert back.joint_names == demo.joint_names
        np.testing.assert_array_equal(back.recorded, mask)
        assert (back.modality, back.gesture, back.source) == (demo.modality, demo.gesture, demo.source)
        assert str(back.metadata["calibration"]) == "first 10 frames"
        assert len(back.metadata["file_sha256"]) == 64


def test_hand_written_csv(tmp_path):
    path = tmp_path / "hand.csv"
    path.write_text("time,a,b\n0,0.1,\n0.5,0.2,\n1.0,0.3,\n")
    demo = storage.read_demonstration(path)
    assert demo.joint_names == ("a", "b")
    assert demo.recorded.tolist() == [True, False]
    assert demo.duration == 1.0


@pytest.mark.parametrize(
    "text, match",
    [
        ("", "no header"),
        ("x,a\n0,1\n", "first column must be 'time'"),
        ("time,a\n0,1\n1,zz\n", "'zz' is not a number"),
        ("time,a\n0,1,2\n", "3 cells for 2 columns"),
        ("time,a\n", "no data rows"),
    ],
)
def test_bad_csv_is_a_clear_input_error(tmp_path, text, match):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(InputError, match=match):
        storage.read_demonstration(path)


@pytest.mark.parametrize(
    "time, angles, match",
    [
        ([0, 1, 1], [[0], [1], [2]], "not strictly increasing at sample 2"),
        ([0, 1, 2], [[0], [np.nan], [2]], "NaN or Inf at sample 1"),
        ([0, 1, 2], [[0], [np.inf], [2]], "NaN or Inf at sample 1"),
    ],
)
def test_invalid_demonstrations(time, angles, match):
    with pytest.raises(DataError, match=match):
        Demonstration(np.array(time, float), np.array(angles, float), ("j",), np.array([True]))


def test_resample_is_linear_interpolation():
    demo = Demonstration(np.array([0.0, 1.0, 3.0]), np.array([[0.0], [1.0], [5.0]]), ("j",),
                         np.array([True]))
    out = resample(demo, 7)
    np.testing.assert_allclose(out.time, np.linspace(0, 3, 7))
    np.testing.assert_allclose(out.angles[:, 0], [0, 0.5, 1, 2, 3, 4, 5])


def test_model_round_trip_is_exact(tmp_path, model):
    path = tmp_path / "m.h5"
    storage.write_model(model, path)
    back = storage.read_model(path)
    for name in ("priors", "means", "covariances", "cumulated_posteriors"):
        np.testing.assert_array_equal(getattr(back.gmm, name), getattr(model.gmm, name))
    for name in ("mean", "projection", "eigenvalues"):
        np.testing.assert_array_equal(getattr(back.latent, name), getattr(model.latent, name))
    assert back.joint_names == model.joint_names
    assert (back.steps, back.n_points, back.n_demonstrations, back.alpha) == \
        (model.steps, model.n_points, model.n_demonstrations, model.alpha)
    assert back.mean_duration == model.mean_duration
    assert back.bic == model.bic
    assert back.history == model.history
    assert back.reference_log_likelihoods == model.reference_log_likelihoods


def test_model_file_is_plain_hdf5_without_demonstrations(tmp_path, model):
    path = tmp_path / "m.h5"
    storage.write_model(model, path)
    with h5py.File(path, "r") as f:
        assert f.attrs["format"] == "gesturecli-model"
        assert f["gmm/covariances"].shape == (model.n_components, model.n_latent + 1, model.n_latent + 1)
        sizes = []
        f.visititems(lambda _n, o: sizes.append(o.size) if isinstance(o, h5py.Dataset) else None)
        # Nothing of demonstration size (T x joints = 1600 values) is stored.
        assert max(sizes) < model.steps * len(model.joint_names)


def test_model_refusals(tmp_path, model, demos):
    good = tmp_path / "m.h5"
    storage.write_model(model, good)
    # Not HDF5.
    (tmp_path / "text.h5").write_text("hello")
    with pytest.raises(InputError, match="not an HDF5 file"):
        storage.read_model(tmp_path / "text.h5")
    # Truncated.
    data = good.read_bytes()
    (tmp_path / "trunc.h5").write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="truncated or corrupt|incomplete"):
        storage.read_model(tmp_path / "trunc.h5")
    # Future version.
    future = tmp_path / "future.h5"
    future.write_bytes(data)
    with h5py.File(future, "a") as f:
        f.attrs["format_version"] = 99
    with pytest.raises(InputError, match="version 99, newer"):
        storage.read_model(future)
    # Missing dataset.
    missing = tmp_path / "missing.h5"
    missing.write_bytes(data)
    with h5py.File(missing, "a") as f:
        del f["gmm/covariances"]
    with pytest.raises(InputError, match="gmm/covariances"):
        storage.read_model(missing)
    # A demonstration is not a model.
    storage.write_demonstration(demos[0], tmp_path / "demo.h5")
    with pytest.raises(InputError, match="is a demonstration, not a model"):
        storage.read_model(tmp_path / "demo.h5")
    with pytest.raises(InputError, match="does not exist"):
        storage.read_model(tmp_path / "nope.h5")


def test_atomic_write_leaves_old_file_on_failure(tmp_path, model):
    path = tmp_path / "m.h5"
    storage.write_model(model, path)
    before = path.read_bytes()
    with pytest.raises(RuntimeError):
        with storage.atomic_path(path) as tmp:
            tmp.write_bytes(b"partial")
            raise RuntimeError("crash mid-write")
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.h5"]
    with pytest.raises(OutputError, match="does not exist"):
        storage.write_model(model, tmp_path / "no" / "m.h5")


def test_fit_model_pipeline(model, demos):
    assert model.steps == 100 and model.n_points == 100 and model.n_demonstrations == 1
    assert model.latent.retained_variance >= 0.98
    assert model.bic is not None and model.bic.chosen == model.n_components
    assert model.bic.bics[model.bic.ks.index(model.n_components)] == min(model.bic.bics)
    np.testing.assert_allclose(model.gmm.cumulated_posteriors.sum(), 100.0, rtol=1e-12)
    assert model.mean_duration == pytest.approx(demos[0].duration)
    assert model.alpha == 1.0
    # The training demonstration is recognised by a wide margin.
    assert model.reference_log_likelihoods[0] > recognition_threshold(model)


def test_reproduce_follows_the_training_demonstration(model, demos):
    traj = reproduce(model)
    target = resample(demos[0], 100).angles
    rms = np.sqrt(np.mean((traj.angles - target) ** 2))
    # The demonstration has 5 mrad noise and amplitudes ~1 rad; GMR with K ~ 4 smooths it:
    # a reproduction within 0.1 rad RMS is a faithful one.
    assert rms < 0.1, rms
    assert traj.time[0] == 0.0 and traj.time[-1] == pytest.approx(model.mean_duration)
    assert np.all(traj.angle_std >= 0)
    exact = reproduce(model, covariance="exact")
    # The exact mixture covariance is never smaller than the paper's (beta^2 <= beta).
    assert np.all(np.einsum("tii->t", exact.latent_covariances) >=
                  np.einsum("tii->t", traj.latent_covariances) - 1e-12)


def test_fit_refuses_demonstrations_without_common_joints(demos):
    other = replace(demos[1], joint_names=tuple(f"x{i}" for i in range(16)))
    with pytest.raises(DataError, match="no recorded joint in common"):
        fit_model([demos[0], other])


def test_fit_on_a_partial_demonstration_learns_its_recorded_joints():
    mask = np.ones(16, dtype=bool)
    mask[:4] = False
    model = fit_model([synthetic_demonstration(0, recorded=mask)])
    assert model.joint_names == synthetic_demonstration(0).joint_names[4:]
    with pytest.raises(DataError, match="did not record waist_yaw, head_pan, head_tilt, head_roll"):
        fit_model([synthetic_demonstration(0, recorded=mask)],
                  joints=synthetic_demonstration(0).joint_names)


def test_fit_is_deterministic(demos):
    a = fit_model(demos[:2], seed=5)
    b = fit_model(demos[:2], seed=5)
    np.testing.assert_array_equal(a.gmm.means, b.gmm.means)
    np.testing.assert_array_equal(a.gmm.covariances, b.gmm.covariances)


def test_model_file_keeps_the_recognition_threshold_it_was_written_with(tmp_path, demos):
    """A model holds its threshold as a field once calibrated; its file keeps it with the
    calibration's tag; storage writes what the model holds and computes nothing."""
    from gesturecli.defaults import RECOGNITION_CALIBRATION
    from gesturecli.recognition import calibrated

    fresh = fit_model(demos[:2], seed=3, n_init=2)
    assert fresh.threshold is None
    path = tmp_path / "m.h5"
    storage.write_model(fresh, path)
    with h5py.File(path, "r") as f:  # not calibrated: the writer keeps none and computes none
        assert "threshold" not in f["recognition"].attrs
    assert storage.read_model(path).threshold is None
    model = calibrated(fresh)
    computed = recognition_threshold(fresh)
    assert model.threshold == computed and calibrated(model) is model
    storage.write_model(model, path)
    with h5py.File(path, "r") as f:
        # the two parts' thresholds (GMM part, residual part), recognition.Thresholds
        assert (f["recognition"].attrs["threshold"], f["recognition"].attrs["residual_threshold"]) == computed
        assert f["recognition"].attrs["calibration"] == RECOGNITION_CALIBRATION
    back = storage.read_model(path)
    assert back.threshold == computed and recognition_threshold(back) == computed
    # A file holding another calibration's threshold: not used, computed again on the same model.
    with h5py.File(path, "r+") as f:
        f["recognition"].attrs["calibration"] = "spread=0.1,0.1,0.1;quantile=0.5;samples=10"
        f["recognition"].attrs["threshold"] = 123.0
    other = storage.read_model(path)
    assert other.threshold is None
    assert recognition_threshold(other) == computed


def test_an_updated_model_does_not_keep_the_old_threshold(demos):
    from gesturecli.incremental import update_model
    from gesturecli.model import demonstration_log_likelihood_parts
    from gesturecli.recognition import calibrated, threshold_for

    model = calibrated(fit_model(demos[:1], seed=3, n_init=2))
    new, report = update_model(model, demos[1], "direct", force=True)
    # the report's threshold is the one on L the demonstration was held to (recognition.threshold_for)
    parts = demonstration_log_likelihood_parts(model, demos[1])
    assert report.threshold == threshold_for(recognition_threshold(model), parts)
    assert model.threshold == recognition_threshold(model)
    assert new.threshold is None
    assert recognition_threshold(new) != model.threshold


def test_model_files_without_a_stored_threshold_still_read(tmp_path, model):
    from gesturecli.recognition import calibrated

    path = tmp_path / "m.h5"
    storage.write_model(calibrated(model), path)
    with h5py.File(path, "r+") as f:
        del f["recognition"].attrs["threshold"], f["recognition"].attrs["calibration"]
    back = storage.read_model(path)
    assert back.threshold is None
    assert recognition_threshold(back) == recognition_threshold(model)
