"""The recognition calibration's faster arithmetic gives the straightforward version's numbers bit for bit.

References kept here: ``np.linalg.eigh`` (for :mod:`gesturecli.symeig`), the einsum of eq. (4)
(for one input in :func:`gesturecli.gmr.conditional_components`) and the calibration as it was
written before (:func:`straightforward_repetition_log_likelihoods`).
"""

from __future__ import annotations

import numpy as np
import pytest
from synthetic import synthetic_demonstration

from gesturecli import symeig
from gesturecli.gmm import GMM, log_density
from gesturecli.gmr import conditional_components, exact_covariance, gmr
from gesturecli.model import fit_model, model_time
from gesturecli.recognition import (
    RepetitionSpread,
    predicted_repetition_log_likelihoods,
    recognition_threshold,
    timing_warps,
)


def _symmetric(a: np.ndarray) -> np.ndarray:
    return 0.5 * (a + np.transpose(a, (0, 2, 1)))


def _stacks_2x2(rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Symmetric 2x2 matrices that take every branch of dsteqr and dlaev2, and LAPACK's rescaling."""
    d = rng.normal(size=(2000, 2))
    diagonal = np.zeros((2000, 2, 2))
    diagonal[:, 0, 0], diagonal[:, 1, 1] = d[:, 0], d[:, 1]
    equal_diagonal = rng.normal(size=(2000, 2, 2))
    equal_diagonal[:, 1, 1] = equal_diagonal[:, 0, 0]
    iso = np.tile(np.eye(2) * 2.0, (100, 1, 1))
    iso[:50, 0, 1] = iso[:50, 1, 0] = 1.0
    x = rng.normal(size=(50_000, 2, 3))
    stacks = {
        "normal": rng.normal(size=(50_000, 2, 2)),
        "covariances": x @ np.transpose(x, (0, 2, 1)),
        "scales": rng.normal(size=(20_000, 2, 2)) * 10.0 ** rng.uniform(-8, 8, size=(20_000, 1, 1)),
        "integers": rng.integers(-3, 4, size=(20_000, 2, 2)).astype(float),
        "diagonal": diagonal,
        "equal diagonal": equal_diagonal,
        "iso": iso,
        "zeros": np.zeros((5, 2, 2)),
        "huge": rng.normal(size=(500, 2, 2)) * 1e200,
        "tiny": rng.normal(size=(500, 2, 2)) * 1e-200,
    }
    for scale in (1e-17, 1e-9):  # off-diagonal below and above dsteqr's deflation thresholds
        m = diagonal.copy()
        m[:, 0, 1] = m[:, 1, 0] = d[:, 0] * scale
        stacks[f"off-diagonal x {scale:g}"] = m
    return {name: _symmetric(a) for name, a in stacks.items()}


def test_symeig_equals_numpy_eigh_bit_for_bit():
    """Eigenvalues and eigenvectors, signs included, equal np.linalg.eigh's for 1x1, 2x2 and larger."""
    rng = np.random.default_rng(0)
    stacks = _stacks_2x2(rng)
    stacks["1x1"] = rng.normal(size=(1000, 1, 1))
    stacks["3x3 (numpy's own)"] = _symmetric(rng.normal(size=(100, 3, 3)))
    for name, a in stacks.items():
        w, v = symeig.eigh(a)
        w_ref, v_ref = np.linalg.eigh(a)
        assert np.array_equal(w, w_ref), name
        assert np.array_equal(v, v_ref), name


def test_symeig_passes_nan_to_numpy():
    a = _symmetric(np.random.default_rng(1).normal(size=(10, 2, 2)))
    a[3, 0, 0] = np.nan
    w, v = symeig.eigh(a)
    w_ref, v_ref = np.linalg.eigh(a)
    assert np.array_equal(w, w_ref, equal_nan=True) and np.array_equal(v, v_ref, equal_nan=True)


def test_symeig_eigenpairs_hold():
    """Independently of numpy: A v = w v with orthonormal v, ascending w (closed form of 2x2)."""
    a = _stacks_2x2(np.random.default_rng(2))["covariances"]
    w, v = symeig.eigh(a)
    assert np.all(w[:, 0] <= w[:, 1])
    np.testing.assert_allclose(a @ v, v * w[:, None, :], atol=1e-12 * np.abs(a).max())
    np.testing.assert_allclose(np.transpose(v, (0, 2, 1)) @ v, np.tile(np.eye(2), (len(a), 1, 1)), atol=1e-14)
    tr, det = a[:, 0, 0] + a[:, 1, 1], a[:, 0, 0] * a[:, 1, 1] - a[:, 0, 1] ** 2
    np.testing.assert_allclose(w[:, 1], 0.5 * (tr + np.sqrt(tr**2 - 4 * det)), rtol=1e-10)


@pytest.mark.parametrize("k", [1, 3, 8])
def test_one_input_conditional_means_equal_the_einsum(k):
    rng = np.random.default_rng(k)
    x = rng.normal(size=(k, 4, 4))
    gmm = GMM(np.full(k, 1.0 / k), rng.normal(size=(k, 4)), x @ np.transpose(x, (0, 2, 1)) + np.eye(4),
              np.ones(k))
    t = rng.uniform(-2, 2, size=(500, 1))
    means, _ = conditional_components(gmm, t, [0], [1, 2, 3])
    i, o = np.array([0]), np.array([1, 2, 3])
    gain = np.transpose(np.linalg.solve(gmm.covariances[:, i[:, None], i[None, :]],
                                        np.transpose(gmm.covariances[:, o[:, None], i[None, :]], (0, 2, 1))),
                        (0, 2, 1))
    expected = gmm.means[None, :, o] + np.einsum("kqp,tkp->tkq", gain, t[:, None, :] - gmm.means[None, :, i])
    assert np.array_equal(means, expected)


@pytest.mark.parametrize("q", [1, 2, 3, 4])
@pytest.mark.parametrize("k", [1, 2, 5, 9])
def test_exact_covariance_equals_the_einsums(k, q):
    """The loop over components gives the einsums of the exact GMR covariance bit for bit."""
    rng = np.random.default_rng(10 * k + q)
    for n in (1, 7, 3000):
        beta = rng.random((n, k))
        beta /= beta.sum(axis=1, keepdims=True)
        comp_means = rng.normal(size=(n, k, q)) * 3.0
        x = rng.normal(size=(k, q, q))
        comp_covs = x @ np.transpose(x, (0, 2, 1))
        mean = np.einsum("tk,tkq->tq", beta, comp_means)
        second = np.einsum("tk,kqs->tqs", beta, comp_covs) + np.einsum(
            "tk,tkq,tks->tqs", beta, comp_means, comp_means)
        expected = second - np.einsum("tq,ts->tqs", mean, mean)
        expected = 0.5 * (expected + np.transpose(expected, (0, 2, 1)))
        got = exact_covariance(beta, comp_means, comp_covs, mean)
        assert got.shape == (n, q, q) and got.flags.c_contiguous
        assert np.array_equal(got, expected), (n, k, q)


def straightforward_repetition_log_likelihoods(model, n_trajectories, spread, seed=0):
    """predicted_repetition_log_likelihoods as first written: np.linalg.eigh and einsum."""
    rng = np.random.default_rng(seed)
    steps = model.steps
    t = model_time(steps)
    tau = timing_warps(steps, n_trajectories, spread.timing, rng)
    reg = gmr(model.gmm, tau.ravel(), covariance="exact")
    w, v = np.linalg.eigh(reg.covariance)
    root = v * np.sqrt(np.clip(w, 0.0, None))[:, None, :]
    noise = np.einsum("tqr,tr->tq", root, rng.standard_normal(reg.mean.shape))
    mean = reg.mean.reshape(n_trajectories, steps, -1)
    reference = gmr(model.gmm, t, covariance="exact").mean
    centre, extent = reference.mean(axis=0), reference.std(axis=0)
    b = rng.normal(0.0, spread.amplitude, size=(n_trajectories, 1, 1))
    c = rng.normal(0.0, spread.offset, size=(n_trajectories, 1, mean.shape[2])) * extent
    postures = mean + b * (mean - centre) + c + noise.reshape(mean.shape)
    x = np.column_stack([np.tile(t, n_trajectories), postures.reshape(n_trajectories * steps, -1)])
    return log_density(model.gmm, x).reshape(n_trajectories, steps).mean(axis=1)


@pytest.mark.parametrize("latent", [1, 2, 3])
def test_calibration_equals_the_straightforward_version(latent):
    """Every L of the calibration, hence the threshold, bit for bit, for 1, 2 and 3 latent dimensions."""
    demos = [synthetic_demonstration(2, seed=s, n_samples=100) for s in range(2)]
    model = fit_model(demos, n_latent=latent, n_components=4, n_init=1)
    assert model.gmm.n_dims == latent + 1
    spread = RepetitionSpread().for_model(model.n_demonstrations)
    ours = predicted_repetition_log_likelihoods(model, 200, spread, seed=3)
    assert np.array_equal(ours, straightforward_repetition_log_likelihoods(model, 200, spread, seed=3))
    assert np.isfinite(recognition_threshold(model))
