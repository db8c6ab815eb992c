"""Reproduction under posture constraints: the GMR trajectory as one Gaussian, conditioned.

GMR (eq. 4, 5) gives at each time step a Gaussian over the latent posture, mapped to joint
angles by eq. (6). This module makes the whole trajectory one Gaussian process over joint angles
(docs/method.md#constrained-reproduction):

* its mean at model time ``s`` is the GMR mean ``mu(s) = m + A^T hat xi_s(s)``;
* its covariance at one time is ``Sigma(s) = A^T hat Sigma_ss(s) A + sigma_perp^2 (I - A^T A)``
  (:func:`joint_gaussians`): the GMR covariance plus the variance PCA discarded, spread evenly
  over the discarded directions (probabilistic PCA), so that every joint can move;
* between two times it is ``K(s, s') = rho(s, s') S(s) S(s')`` with ``S = Sigma^(1/2)`` and
  the squared-exponential correlation ``rho = exp(-(s - s')^2 / (2 l^2))``
  (:func:`temporal_correlation`).

Postures at given times (the robot's start, via-points, a goal) are observations of this
process, exact or with a tolerance; :func:`condition_trajectory` gives the posterior (Gaussian
conditioning, eq. C1 and C2 of docs/method.md). The deviation from the learned gesture is largest
where the model's covariance is large and fades with ``rho`` away from the constraints.

Pure numpy, no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gesturecli.errors import DataError, NumericalError, SettingError
from gesturecli.gmr import gmr, gmr_mean_derivative

#: Step (in model time steps) of the central differences of :func:`condition_trajectory`.
DIFFERENCE_STEP = 1e-2
#: Share of a constraint's offset left when the trajectory counts as back on the gesture.
REJOIN_SHARE = 0.05
#: How much a tolerant constraint's standard deviation shrinks per try until its residual is within tolerance.
_SHRINK = 4.0
_MAX_SHRINKS = 60


@dataclass(frozen=True, eq=False)  # arrays: == has no truth value, hashing is by identity
class Constraint:
    """A posture the reproduction must pass through at one time.

    Attributes
    ----------
    step : float
        Model time (1 to T).
    joints : tuple of int
        Indices of the constrained joints among the model's joints.
    values : ndarray, shape (len(joints),)
        Their angles, in the model's units (rad).
    tolerance : float
        Largest residual allowed, rad; 0 for an exact constraint.
    label : str
        ``"start"``, ``"via 1"``, ``"goal"``...
    order : int
        0: the values are angles; 1: velocities ``d theta / d s`` (rad per step), as
        :func:`condition_trajectory` computes them (``--at-rest``: zero).
    """

    step: float
    joints: tuple[int, ...]
    values: np.ndarray
    tolerance: float = 0.0
    label: str = ""
    order: int = 0


@dataclass(frozen=True, eq=False)
class Conditioned:
    """The trajectory distribution conditioned on the constraints.

    Attributes
    ----------
    steps : ndarray, shape (n,)
        Model times of the points.
    mean : ndarray, shape (n, J)
        Posterior mean, rad.
    covariance : ndarray, shape (n, J, J)
        Posterior covariance at each point, rad^2.
    velocity : ndarray, shape (n, J)
        d mean / d s, rad per step.
    acceleration : ndarray, shape (n, J)
        d^2 mean / d s^2, rad per step^2.
    residuals : tuple of float
        Per constraint, the largest ``|mean(step) - value|`` over its joints, rad.
    variances : tuple of float
        Per constraint, the observation variance used (0 exact, at most tolerance^2).
    """

    steps: np.ndarray
    mean: np.ndarray
    covariance: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    residuals: tuple[float, ...]
    variances: tuple[float, ...]


def residual_variance(model) -> float:
    """``sigma_perp^2``, the model's variance outside its latent space (probabilistic PCA).

    The mean of the posture-covariance eigenvalues PCA discarded (Tipping & Bishop's maximum
    likelihood estimate), at least the mean of the model's regulariser over the latent
    dimensions, so that it is positive when the discarded directions never moved.
    """
    lam = np.asarray(model.latent.eigenvalues, dtype=float)[model.latent.n_latent:]
    floor = float(np.mean(np.asarray(model.reg_covar, dtype=float)[1:]))
    return max(float(lam.mean()) if lam.size else 0.0, floor)


def joint_gaussians(model, steps: np.ndarray, covariance: str = "paper") -> tuple[np.ndarray, np.ndarray]:
    """The trajectory process's mean and covariance at single times (eq. 4-6 plus the PCA residual).

    ``mu(s) = m + A^T hat xi_s(s)`` and ``Sigma(s) = A^T hat Sigma_ss(s) A + sigma_perp^2 (I - A^T A)``.

    Parameters
    ----------
    model : GestureModel
    steps : ndarray, shape (n,)
        Model times.
    covariance : {"paper", "exact"}
        GMR's covariance (:func:`gesturecli.gmr.gmr`).

    Returns
    -------
    mean : ndarray, shape (n, J)
    cov : ndarray, shape (n, J, J)
        Positive definite.
    """
    reg = gmr(model.gmm, np.asarray(steps, dtype=float), covariance=covariance)
    a = model.latent.projection
    perp = np.eye(a.shape[1]) - a.T @ a
    cov = model.latent.back_project_covariance(reg.covariance) + residual_variance(model) * perp
    return model.latent.back_project(reg.mean), 0.5 * (cov + np.transpose(cov, (0, 2, 1)))


def symmetric_sqrt(cov: np.ndarray) -> np.ndarray:
    """``S = V diag(sqrt(lambda)) V^T`` with ``cov = V diag(lambda) V^T``, shape (n, J, J).

    The symmetric square root, a smooth function of a positive definite matrix (unlike a
    Cholesky factor it does not depend on the joints' order).
    """
    lam, vec = np.linalg.eigh(cov)
    return np.einsum("nij,nj,nkj->nik", vec, np.sqrt(np.clip(lam, 0.0, None)), vec)


def temporal_correlation(a: np.ndarray, b: np.ndarray, length: float) -> np.ndarray:
    """``rho(s, s') = exp(-(s - s')^2 / (2 l^2))``, the process's correlation in time, shape (len(a), len(b))."""
    d = np.asarray(a, dtype=float)[:, None] - np.asarray(b, dtype=float)[None, :]
    return np.exp(-0.5 * (d / length) ** 2)


def correlation_length(model) -> float:
    """Default ``l`` in steps: the prior-weighted mean of the components' time spreads ``sqrt(Sigma_tt,k)``.

    The GMM's covariance changes on the time scale of its components, so a deviation is
    correlated over about one component.
    """
    return float(np.sum(model.gmm.priors * np.sqrt(model.gmm.covariances[:, 0, 0])))


def rejoin_length(seconds: float, model, duration: float) -> float:
    """``l`` in steps such that ``rho`` falls to :data:`REJOIN_SHARE` ``seconds`` after a constraint.

    ``rho(l sqrt(2 ln(1 / share))) = share``; seconds become steps as ``(T - 1) / duration``.
    """
    if not seconds > 0:
        raise SettingError("rejoin", seconds, "must be positive (seconds)")
    return seconds * (model.steps - 1) / duration / np.sqrt(2.0 * np.log(1.0 / REJOIN_SHARE))


def _atoms(constraint, h: float) -> list[tuple[float, float]]:
    """``(time, coefficient)`` of the process values a constraint's rows combine: the value at its
    time, or for a velocity the central difference of :func:`condition_trajectory`."""
    if constraint.order == 0:
        return [(constraint.step, 1.0)]
    return [(constraint.step + h, 0.5 / h), (constraint.step - h, -0.5 / h)]


def _system(model, constraints, covariance: str):
    """The observations as linear combinations of process values at "atoms" ``(t_a, j_a)``.

    Returns the atoms' times (A,), their rows ``P_a = S(t_a)[j_a, :]`` (A, J), the coefficients
    of each observed value on the atoms (M, A), each value's constraint (M,) and
    ``d = y - E[y]`` (M,): ``E`` is ``mu_j(s_c)``, or ``mu_j'(s_c)`` (closed form) for a velocity.
    """
    terms, rows, values = [], [], []
    for i, c in enumerate(constraints):
        atoms = _atoms(c, DIFFERENCE_STEP)
        if c.order == 0:
            expected = joint_gaussians(model, np.array([c.step]), covariance)[0][0]
        else:
            expected = gmr_mean_derivative(model.gmm, np.array([c.step]))[0, :, 0] @ model.latent.projection
        for j, y in zip(c.joints, np.asarray(c.values, dtype=float)):
            terms.append([(t, k, int(j)) for t, k in atoms])
            rows.append(i)
            values.append(y - expected[j])
    times = np.array([t for row in terms for t, _, _ in row])
    root = symmetric_sqrt(joint_gaussians(model, times, covariance)[1])
    joints = np.array([j for row in terms for _, _, j in row])
    coef = np.zeros((len(terms), times.size))
    a = 0
    for m, row in enumerate(terms):
        for _, k, _ in row:
            coef[m, a] = k
            a += 1
    return times, root[np.arange(times.size), joints, :], coef, np.array(rows), np.array(values)


def _cholesky(gram: np.ndarray) -> np.ndarray:
    try:
        return np.linalg.cholesky(gram)
    except np.linalg.LinAlgError:
        raise NumericalError("the constraints contradict each other (two postures for one joint at "
                             "one time?): their covariance is singular") from None


def _solve(low: np.ndarray, r: np.ndarray) -> np.ndarray:
    """``G^-1 r`` from the Cholesky factor ``low`` of ``G``."""
    return np.linalg.solve(low.T, np.linalg.solve(low, r))


@dataclass(frozen=True, eq=False)
class Observations:
    """The constraints as observations of the process (:func:`observe`).

    Attributes
    ----------
    steps : ndarray, shape (A,)
        Times of the process values the observations combine (:func:`_system`'s atoms).
    roots : ndarray, shape (A, J)
        ``P_a = S(t_a)[j_a, :]``: so ``K(s, t_a)[:, j_a] = rho(s, t_a) S(s) P_a``.
    coefficients : ndarray, shape (M, A)
        Each observed value as a combination of the atoms (1 for an angle; a central difference
        for a velocity).
    rows : ndarray of int, shape (M,)
        The constraint of each observed value.
    weights : ndarray, shape (M,)
        ``w = (K_CC + R)^-1 (y - E[y])``.
    factor : ndarray, shape (M, M)
        Cholesky factor of ``K_CC + R``.
    residuals, variances : tuple of float, length m
    length : float
        ``l``, steps.
    """

    steps: np.ndarray
    roots: np.ndarray
    coefficients: np.ndarray
    rows: np.ndarray
    weights: np.ndarray
    factor: np.ndarray
    residuals: tuple[float, ...]
    variances: tuple[float, ...]
    length: float


def observe(model, constraints, length: float, covariance: str = "paper") -> Observations:
    """The weights ``w = (K_CC + R)^-1 (y - mu_C)`` of eq. (C1), tolerances honoured.

    ``K_CC = B (rho(t_a, t_b) P_a . P_b) B^T`` with ``B`` the coefficients of the observed values
    on the atoms (:func:`_system`; ``B = I`` for postures). Each tolerant constraint's observation variance
    starts at ``tolerance^2`` (the product of the process's Gaussian and ``N(y, tolerance^2 I)``)
    and is divided by 16 (its standard deviation by 4) per try until its residual
    ``|mean*(s_c) - y| = |K_CC w - d|`` is within the tolerance; an exact constraint has
    variance 0. The solve is refined once (iterative refinement), so exact constraints are met to
    rounding.
    """
    times, p, coef, rows, d = _system(model, constraints, covariance)
    k_cc = coef @ (temporal_correlation(times, times, length) * (p @ p.T)) @ coef.T
    var = np.array([c.tolerance ** 2 for c in constraints], dtype=float)
    tol = np.array([c.tolerance for c in constraints], dtype=float)
    for _ in range(_MAX_SHRINKS):
        low = _cholesky(k_cc + np.diag(var[rows]))
        w = _solve(low, d)
        w = w + _solve(low, d - (k_cc + np.diag(var[rows])) @ w)
        res = np.abs(k_cc @ w - d)
        worst = np.array([res[rows == i].max() for i in range(len(constraints))])
        over = (worst > tol) & (var > 0)
        if not over.any():
            break
        var[over] /= _SHRINK ** 2
    return Observations(times, p, coef, rows, w, low, tuple(float(x) for x in worst),
                        tuple(float(x) for x in var), float(length))


def conditioned_mean(model, steps: np.ndarray, obs: Observations, covariance: str = "paper"):
    """Eq. (C1) at the times ``steps``: ``mean*(s) = mu(s) + S(s) sum_a rho(s, t_a) u_a P_a``, ``u = B^T w``.

    Returns
    -------
    mean : ndarray, shape (n, J)
        ``mean*``.
    shift : ndarray, shape (n, J)
        ``mean* - mu``.
    cov : ndarray, shape (n, J, J)
        The prior ``Sigma(s)``.
    cross : ndarray, shape (n, J, M)
        ``K(s, C)``.
    """
    mu, cov = joint_gaussians(model, steps, covariance)
    root = symmetric_sqrt(cov)
    rho = temporal_correlation(steps, obs.steps, obs.length)  # (n, A)
    cross = root @ (obs.roots.T @ (rho[:, :, None] * obs.coefficients.T[None]))  # (n, J, M)
    shift = cross @ obs.weights
    return mu + shift, shift, cov, cross


def condition_trajectory(model, steps: np.ndarray, constraints, length: float,
                         covariance: str = "paper") -> Conditioned:
    """Condition the GMR trajectory process on postures (Gaussian conditioning, eq. C1 and C2).

    ``mean*(s) = mu(s) + K(s, C) (K_CC + R)^-1 (y - mu_C)`` (C1, :func:`conditioned_mean`) and
    ``Sigma*(s) = Sigma(s) - K(s, C) (K_CC + R)^-1 K(C, s)`` (C2), with
    ``K(s, s_c) = rho(s, s_c) S(s) S(s_c)`` restricted to the constrained joints. Velocities and
    accelerations per step: the GMR mean's velocity in closed form
    (:func:`gesturecli.gmr.gmr_mean_derivative`) plus the central difference of ``mean* - mu``;
    the acceleration is :func:`gmr_acceleration` plus the second central difference of
    ``mean* - mu``; all with a step of :data:`DIFFERENCE_STEP`.

    Parameters
    ----------
    model : GestureModel
    steps : ndarray, shape (n,)
        Model times of the output points.
    constraints : sequence of Constraint
        At least one.
    length : float
        ``l`` of :func:`temporal_correlation`, in steps.
    covariance : {"paper", "exact"}

    Returns
    -------
    Conditioned
    """
    if not constraints:
        raise DataError("no constraint to condition on")
    s = np.asarray(steps, dtype=float)
    obs = observe(model, constraints, length, covariance)
    n, h = s.shape[0], DIFFERENCE_STEP
    full, shift, cov, cross = conditioned_mean(model, np.concatenate([s, s - h, s + h]), obs, covariance)
    mid, lo, hi = slice(0, n), slice(n, 2 * n), slice(2 * n, 3 * n)
    d_mu = gmr_mean_derivative(model.gmm, s)[:, :, 0] @ model.latent.projection
    z = np.linalg.solve(obs.factor[None], np.transpose(cross[mid], (0, 2, 1)))  # L^-1 K(C, s)
    post = cov[mid] - np.einsum("nmi,nmj->nij", z, z)
    return Conditioned(
        steps=s, mean=full[mid], covariance=0.5 * (post + np.transpose(post, (0, 2, 1))),
        velocity=d_mu + (shift[hi] - shift[lo]) / (2 * h),
        acceleration=gmr_acceleration(model, s) + (shift[hi] - 2 * shift[mid] + shift[lo]) / h ** 2,
        residuals=obs.residuals, variances=obs.variances)


def gmr_acceleration(model, steps: np.ndarray) -> np.ndarray:
    """d^2 mu / d s^2 of the unconstrained reproduction, rad per step^2, shape (n, J).

    The central difference of the closed-form velocity (:func:`gesturecli.gmr.gmr_mean_derivative`,
    mapped by eq. 6) with a step of :data:`DIFFERENCE_STEP`.
    """
    s, h = np.asarray(steps, dtype=float), DIFFERENCE_STEP
    dv = gmr_mean_derivative(model.gmm, np.concatenate([s + h, s - h]))[:, :, 0] @ model.latent.projection
    return (dv[: s.size] - dv[s.size:]) / (2 * h)


def rejoin_time(deviation: np.ndarray, time: np.ndarray, offset: float) -> float:
    """Seconds from the start after which ``deviation`` stays within :data:`REJOIN_SHARE` of ``offset``.

    Parameters
    ----------
    deviation : ndarray, shape (n,)
        Largest joint distance from the unconstrained reproduction at each point, rad.
    time : ndarray, shape (n,)
    offset : float
        The start's largest joint offset, rad.

    Returns
    -------
    float
        0 when there is no offset; ``inf`` when the trajectory never gets back.
    """
    if offset <= 0:
        return 0.0
    out = np.flatnonzero(deviation > REJOIN_SHARE * offset)
    if out.size == 0:
        return 0.0
    if out[-1] == deviation.shape[0] - 1:
        return float("inf")
    return float(time[out[-1] + 1] - time[0])
