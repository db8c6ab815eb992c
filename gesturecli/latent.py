"""Projection of postures into a PCA latent space of motion (paper 2.2, eq. 6).

PCA on the centred postures gives the mixing matrix A whose rows are the
eigenvectors of the posture covariance, sorted by decreasing eigenvalue. The
latent dimension (D - 1) is the fewest eigenvectors whose normalised
eigenvalues sum above the threshold (0.98 in the paper). Postures project as
``xi_s = A (theta_s - m)``, and a latent Gaussian maps back to joint space by
the linear transformation property of eq. (6):
``N(m + A^T mu, A^T Sigma A)``.

Pure numpy, no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gesturecli.defaults import DEFAULT_REG_FRACTION, DEFAULT_VARIANCE  # noqa: F401 - re-exported
from gesturecli.errors import DataError, SettingError


@dataclass(frozen=True, eq=False)  # arrays: == has no truth value, hashing is by identity
class LatentSpace:
    """A PCA latent space.

    Parameters
    ----------
    mean : ndarray, shape (n_joints,)
        Mean posture m subtracted before projecting.
    projection : ndarray, shape (n_latent, n_joints)
        Mixing matrix A (orthonormal rows, the kept eigenvectors).
    eigenvalues : ndarray, shape (n_joints,)
        All eigenvalues of the posture covariance, decreasing.
    variance_threshold : float
        Threshold used to choose ``n_latent`` (NaN when fixed by the user).
    residual_variance : float
        sigma^2 of the probabilistic PCA (:func:`residual_log_density`): the variance per
        dimension of the postures off the latent space, NaN for a plain PCA (no residual term;
        models written before it).
    """

    mean: np.ndarray
    projection: np.ndarray
    eigenvalues: np.ndarray
    variance_threshold: float = DEFAULT_VARIANCE
    residual_variance: float = float("nan")

    @property
    def n_residual(self) -> int:
        """Dimensions off the latent space the residual term counts, ``n_joints - n_latent`` (0 without one)."""
        return self.n_joints - self.n_latent if np.isfinite(self.residual_variance) else 0

    @property
    def n_latent(self) -> int:
        """Latent dimension D - 1."""
        return int(self.projection.shape[0])

    @property
    def n_joints(self) -> int:
        """Joint-space dimension d - 1."""
        return int(self.projection.shape[1])

    @property
    def retained_variance(self) -> float:
        """Share of the posture variance the kept components cover, in [0, 1]."""
        total = float(np.sum(self.eigenvalues))
        return float(np.sum(self.eigenvalues[: self.n_latent]) / total) if total > 0 else 1.0

    def project(self, postures: np.ndarray) -> np.ndarray:
        """Project postures into the latent space, ``xi_s = A (theta_s - m)``.

        Parameters
        ----------
        postures : ndarray, shape (N, n_joints)

        Returns
        -------
        ndarray, shape (N, n_latent)
        """
        return (np.asarray(postures, dtype=float) - self.mean) @ self.projection.T

    def back_project(self, latent: np.ndarray) -> np.ndarray:
        """Map latent postures back to joint angles, ``theta_s = m + A^T xi_s`` (eq. 6).

        Parameters
        ----------
        latent : ndarray, shape (N, n_latent)

        Returns
        -------
        ndarray, shape (N, n_joints)
        """
        return np.asarray(latent, dtype=float) @ self.projection + self.mean

    def back_project_covariance(self, covariances: np.ndarray) -> np.ndarray:
        """Map latent covariances to joint space, ``A^T Sigma A`` (eq. 6).

        Parameters
        ----------
        covariances : ndarray, shape (N, n_latent, n_latent)

        Returns
        -------
        ndarray, shape (N, n_joints, n_joints)
            Rank at most ``n_latent``: the model has no variance outside the
            latent space.
        """
        a = self.projection
        return np.einsum("li,nlm,mj->nij", a, np.asarray(covariances, dtype=float), a)


def residual_log_density(latent: LatentSpace, postures: np.ndarray) -> np.ndarray:
    """The residual term of the probabilistic PCA (Tipping and Bishop, 1999), one value per posture.

    ``log N(r; 0, sigma^2 I)`` over the ``n_joints - n_latent`` directions off the latent space,
    with ``r = (I - A^T A)(theta_s - m)``:
    ``-(d - q) / 2 log(2 pi sigma^2) - |r|^2 / (2 sigma^2)``. Added to the GMM's log-density of
    the latent datapoint, it makes L (eq. 3) the log-density of the whole posture, so that a
    posture off the latent space costs what its distance says (:func:`gesturecli.model.
    demonstration_log_likelihood`). Zeros for a plain PCA or a latent space that keeps every
    dimension.

    Parameters
    ----------
    latent : LatentSpace
    postures : ndarray, shape (N, n_joints)

    Returns
    -------
    ndarray, shape (N,)
    """
    x = np.asarray(postures, dtype=float)
    if latent.n_residual == 0:
        return np.zeros(len(x))
    return residual_log_density_of_energy(latent, residual_energy(latent, x))


def residual_log_density_of_energy(latent: LatentSpace, energy: np.ndarray) -> np.ndarray:
    """:func:`residual_log_density` from the squared distances ``|r|^2`` off the latent space.

    ``log N(r; 0, sigma^2 I) = -(d - q) / 2 log(2 pi sigma^2) - |r|^2 / (2 sigma^2)``, the
    probabilistic PCA's residual term (Tipping and Bishop, 1999); zeros for a plain PCA or a
    latent space that keeps every dimension.

    Parameters
    ----------
    latent : LatentSpace
    energy : ndarray, any shape
        ``|r|^2`` (:func:`residual_energy`, or the squared norm of :func:`residual_basis`
        coordinates).

    Returns
    -------
    ndarray, the shape of ``energy``
    """
    e = np.asarray(energy, dtype=float)
    k = latent.n_residual
    if k == 0:
        return np.zeros(e.shape)
    s2 = latent.residual_variance
    return -0.5 * k * np.log(2.0 * np.pi * s2) - e / (2.0 * s2)


def residual_basis(latent: LatentSpace) -> np.ndarray:
    """Orthonormal rows B spanning the directions off the latent space, shape (n_residual, n_joints).

    ``[A; B]`` is then an orthonormal basis of joint space, so ``|B (theta_s - m)|^2 = |r|^2``
    (:func:`residual_energy`): the residual is linear in the posture, and a linear
    interpolation of postures interpolates their residual coordinates alike
    (:func:`gesturecli.spotting.latent_recording`). Empty (0 rows) without a residual term.
    """
    k = latent.n_residual
    if k == 0:
        return np.zeros((0, latent.n_joints))
    # the right singular vectors of A beyond its rank span its null space, the complement
    _, _, vt = np.linalg.svd(latent.projection, full_matrices=True)
    return vt[latent.n_latent:latent.n_latent + k].copy()


def residual_energy(latent: LatentSpace, postures: np.ndarray) -> np.ndarray:
    """``|r|^2 = |theta_s - m|^2 - |A (theta_s - m)|^2``, the squared distance off the latent space, shape (N,)."""
    centred = np.asarray(postures, dtype=float) - latent.mean
    return np.clip(np.sum(centred**2, axis=1) - np.sum((centred @ latent.projection.T) ** 2, axis=1), 0.0, None)


def expected_residual_log_density(latent: LatentSpace) -> float:
    """Mean of :func:`residual_log_density` over postures whose residual is ``N(0, sigma^2 I)``.

    ``E|r|^2 = (d - q) sigma^2``, so the mean is ``-(d - q) / 2 (log(2 pi sigma^2) + 1)``: what the
    recognition threshold's predicted repetitions add to their L.
    """
    k = latent.n_residual
    return 0.0 if k == 0 else -0.5 * k * (np.log(2.0 * np.pi * latent.residual_variance) + 1.0)


def updated_residual_variance(latent: LatentSpace, n_points: int, postures: np.ndarray) -> float:
    """sigma^2 after ``postures`` more datapoints: the running mean of ``|r|^2 / (d - q)``.

    ``sigma^2' = (N sigma^2 + sum_j |r_j|^2 / (d - q)) / (N + tilde N)``, the maximum-likelihood
    residual variance of all N + tilde N postures in the fixed latent space, from N and sigma^2
    alone (no earlier demonstration). Unchanged (NaN) for a plain PCA; kept for a full space.
    """
    k = latent.n_residual
    if k == 0:
        return latent.residual_variance
    x = np.asarray(postures, dtype=float)
    total = n_points * latent.residual_variance + float(np.sum(residual_energy(latent, x))) / k
    return total / (n_points + len(x))


def choose_dimension(eigenvalues: np.ndarray, variance: float) -> int:
    """Fewest components whose normalised eigenvalues sum above ``variance``.

    The paper's criterion ``sum_{i=1}^{D-1} lambda_i > 0.98`` with
    eigenvalues normalised to sum to one (section 2.2). A rounding margin of
    1e-12 lets an exact 0.98 count as covered.

    Parameters
    ----------
    eigenvalues : ndarray, shape (n,)
        Decreasing, non-negative.
    variance : float
        Threshold in (0, 1].
    """
    total = float(np.sum(eigenvalues))
    cumulative = np.cumsum(eigenvalues) / total
    return int(np.searchsorted(cumulative, variance - 1e-12) + 1)


def fit_latent_space(
    postures: np.ndarray, variance: float = DEFAULT_VARIANCE, n_latent: int | None = None,
    residual: bool = False,
) -> LatentSpace:
    """PCA of centred postures (paper 2.2).

    Parameters
    ----------
    postures : ndarray, shape (N, n_joints)
        Joint angles of all training datapoints.
    variance : float
        Share of variance to cover when ``n_latent`` is None.
    n_latent : int, optional
        Fixed latent dimension (``--latent-dims``).
    residual : bool
        Keep the residual variance of a probabilistic PCA (:func:`residual_floor`), else NaN.

    Returns
    -------
    LatentSpace
        Eigenvector signs are fixed (largest-magnitude entry positive) so
        the result is deterministic.

    Raises
    ------
    DataError
        If the postures do not vary at all (a single posture has no latent
        space of motion).
    SettingError
        If ``n_latent`` is more than the number of joints.
    """
    x = np.asarray(postures, dtype=float)
    n, n_joints = x.shape
    mean = x.mean(axis=0)
    centred = x - mean
    cov = centred.T @ centred / max(n - 1, 1)
    eigvals, eigvecs = np.linalg.eigh(cov)
    order = np.argsort(eigvals)[::-1]
    eigvals = np.clip(eigvals[order], 0.0, None)
    eigvecs = eigvecs[:, order]
    scale = max(float(np.max(np.abs(x))), 1.0)
    if eigvals[0] <= (1e-12 * scale) ** 2:
        raise DataError(
            "the joint angles do not vary: a single posture has no latent space of motion "
            "(record a movement, or check that the right columns were read)"
        )
    if n_latent is None:
        n_latent = choose_dimension(eigvals, variance)
        threshold = float(variance)
    else:
        if not 1 <= n_latent <= n_joints:
            raise SettingError("n_latent", n_latent, f"must be between 1 and {n_joints}, the number of joints")
        threshold = float("nan")
    # Drop directions with no variance at all even if asked for them.
    n_latent = min(n_latent, int(np.sum(eigvals > (1e-12 * scale) ** 2)))
    vecs = eigvecs[:, :n_latent]
    flip = np.sign(vecs[np.argmax(np.abs(vecs), axis=0), np.arange(n_latent)])
    vecs = vecs * flip
    return LatentSpace(mean=mean, projection=vecs.T.copy(), eigenvalues=eigvals,
                       variance_threshold=threshold,
                       residual_variance=residual_floor(eigvals * (max(n - 1, 1) / n), n_latent) if residual
                       else float("nan"))


def residual_floor(eigenvalues: np.ndarray, n_latent: int) -> float:
    """sigma^2 of a probabilistic PCA: the mean discarded eigenvalue, at least a floor.

    Tipping and Bishop's maximum-likelihood ``sigma^2 = sum_{i>q} lambda_i / (d - q)``, with
    ``lambda_i`` the eigenvalues of the maximum-likelihood covariance (divided by N, not N - 1:
    :func:`fit_latent_space` passes them so, which makes sigma^2 the value
    :func:`updated_residual_variance` continues, ``sum_j |r_j|^2 / (N (d - q))``), but no
    less than ``DEFAULT_REG_FRACTION`` (the regulariser's share, 0.003) of the mean eigenvalue
    ``sum_i lambda_i / d``: a first demonstration that hardly leaves its latent space (or joints
    that do not move) would otherwise make any later posture off it infinitely unlikely. The
    floor is the scale-aware regulariser's (docs/method.md#regulariser), in the data's units.
    """
    lam = np.asarray(eigenvalues, dtype=float)
    d = lam.size
    floor = DEFAULT_REG_FRACTION * float(np.sum(lam)) / d
    discarded = float(np.mean(lam[n_latent:])) if n_latent < d else 0.0
    return max(discarded, floor)
