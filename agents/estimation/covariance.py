"""Linearised covariance of the least-squares estimate under pose and wrench noise.

Model. The estimator averages ``C`` cycles of ``N_s`` samples, fits harmonics
``0..n`` to each pose coordinate, and builds ``W`` from the fit. White pose
noise of std ``sigma_i`` on coordinate ``i`` gives independent errors on the
fitted position-series coefficients ``c = [c0, A_k, B_k]`` with variances
``sigma_i^2 / (C N_s)`` (``c0``) and ``2 sigma_i^2 / (C N_s)`` (``A_k, B_k``).
To first order ``W pi = tau(X, X_dot, X_ddot; pi)`` changes by
``(d tau / d c) dc``, hence

    d pi = -(W^T W)^-1 W^T (d tau / d c) dc,      Cov(pi) = G Sigma_c G^T,

computed through the thin SVD of W (``W^+ = V S^-1 U^T``, with directions
of singular values below ``1e-12 s_max`` treated as unobservable: infinite
variance), never an explicit inverse. Wrench noise of
std ``s_j`` (averaged, ``s_j^2 / C``) adds ``W^+ diag W^+T``. The second-order
(errors-in-variables) bias is not in this model.
"""

from __future__ import annotations

import numpy as np

from agents.estimation.fourier import FourierTrajectory, harmonic_basis
from agents.estimation.regressor import regressor, thin_svd

_RANK_RTOL = 1e-12


def _wrench_from_kinematics(q: np.ndarray, pi: np.ndarray) -> np.ndarray:
    """Predicted wrench gamma(X, X_dot, X_ddot) pi for stacked kinematics (N, 18)."""
    return regressor(q[:, 0:6], q[:, 6:12], q[:, 12:18]) @ pi


def kinematic_jacobian(
    pose: np.ndarray, pose_dot: np.ndarray, pose_ddot: np.ndarray, pi: np.ndarray
) -> np.ndarray:
    """Per-sample derivative of ``gamma pi`` w.r.t. (X, X_dot, X_ddot), shape ``(N, 6, 18)``.

    Central differences on each of the 18 inputs, all samples at once.
    """
    q = np.hstack([pose, pose_dot, pose_ddot]).astype(float)
    n = q.shape[0]
    h = 1e-6 * np.maximum(1.0, np.max(np.abs(q), axis=0))  # (18,)
    steps = np.concatenate([np.diag(h), -np.diag(h)])  # (36, 18)
    qq = (q[None, :, :] + steps[:, None, :]).reshape(-1, 18)
    tau = _wrench_from_kinematics(qq, pi).reshape(2, 18, n, 6)
    return np.moveaxis((tau[0] - tau[1]) / (2.0 * h[:, None, None]), 0, -1)


def parameter_covariance(
    times: np.ndarray,
    period: float,
    n_harmonics: int,
    pose: np.ndarray,
    pose_dot: np.ndarray,
    pose_ddot: np.ndarray,
    pi: np.ndarray,
    pose_noise_std: np.ndarray,
    averaged_samples: float,
    wrench_noise_std: np.ndarray | None = None,
    cycles: float = 1.0,
) -> np.ndarray:
    """Linearised covariance of pi-hat (10x10) for one averaged, filtered cycle.

    Args:
        times: Sample times within the cycle, shape ``(N,)`` (any grid covering
            one period; the sensitivities are ratios of sums over it).
        period: T_f.
        n_harmonics: Harmonics kept by the filter.
        pose, pose_dot, pose_ddot: Kinematics on ``times``, each ``(N, 6)``.
        pi: Parameter vector at which to linearise.
        pose_noise_std: Per-sample pose noise std (6,).
        averaged_samples: ``C N_s``, the number of raw samples averaged into
            the cycle (sets the variance of the fitted coefficients).
        wrench_noise_std: Per-sample wrench noise std (6,), or None.
        cycles: Number of cycles C averaged (only used for the wrench noise,
            whose averaged samples are those of ``times``).

    Returns:
        Covariance of pi-hat, shape ``(10, 10)``.
    """
    n = pose.shape[0]
    w = regressor(pose, pose_dot, pose_ddot).reshape(-1, 10)
    u, s, vt = thin_svd(w)
    keep = s > _RANK_RTOL * s[0] if s[0] > 0 else np.zeros(10, dtype=bool)
    u, s_k, v = u[:, keep], s[keep], vt[keep].T
    bx, bv, ba = harmonic_basis(period, n_harmonics, times)
    jac = kinematic_jacobian(pose, pose_dot, pose_ddot, pi)
    nc = 2 * n_harmonics + 1
    sens = np.empty((n, 6, 6 * nc))
    for i in range(6):
        sens[:, :, i * nc:(i + 1) * nc] = (
            jac[:, :, i, None] * bx[:, None, :]
            + jac[:, :, 6 + i, None] * bv[:, None, :]
            + jac[:, :, 12 + i, None] * ba[:, None, :]
        )
    sens = sens.reshape(6 * n, 6 * nc)
    g = v @ ((u.T @ sens) / s_k[:, None])  # (10, 6 nc) = W^+ sens
    var_c = np.empty(6 * nc)
    sig = np.broadcast_to(np.asarray(pose_noise_std, dtype=float), (6,))
    for i in range(6):
        vc = np.full(nc, 2.0 * sig[i] ** 2 / averaged_samples)
        vc[0] = sig[i] ** 2 / averaged_samples
        var_c[i * nc:(i + 1) * nc] = vc
    cov = (g * var_c) @ g.T
    if wrench_noise_std is not None and np.any(np.asarray(wrench_noise_std) > 0):
        s2 = np.tile(np.broadcast_to(np.asarray(wrench_noise_std, float), (6,)) ** 2 / cycles, n)
        pinv_t = u / s_k  # columns of U S^-1; W^+ = V (U S^-1)^T
        cov = cov + v @ ((pinv_t.T * s2) @ pinv_t) @ v.T
    if not np.all(keep):
        # Directions W cannot see: infinite variance for every parameter they involve.
        involved = np.linalg.norm(vt[~keep], axis=0) > 1e-3
        cov[involved, :] = 0.0
        cov[:, involved] = 0.0
        cov[involved, involved] = np.inf
    return 0.5 * (cov + cov.T)


def physical_covariance(pi: np.ndarray, cov_pi: np.ndarray) -> np.ndarray:
    """Covariance of ``[m, p_off (3), J_c entries (6)]`` from that of pi (first order)."""
    m = float(pi[0])
    jac = np.eye(10)
    jac[1:4, 1:4] = np.eye(3) / m
    jac[1:4, 0] = -np.asarray(pi[1:4]) / m**2
    return jac @ cov_pi @ jac.T


def percent_error_samples(
    mass: float,
    com_offset: np.ndarray,
    inertia_vector: np.ndarray,
    cov_physical: np.ndarray,
    n_draws: int,
    rng: np.random.Generator,
) -> dict[str, np.ndarray]:
    """Draws of the percent errors (eq. 29-30) implied by a Gaussian error model.

    Args:
        mass: True (or nominal) mass.
        com_offset: True p_off (3,).
        inertia_vector: True J_c entries (6,).
        cov_physical: Covariance of ``[m, p_off, J_c entries]`` (10x10).
        n_draws: Number of draws.
        rng: Random generator.

    Returns:
        Dict with arrays ``mass``, ``inertia``, ``com_offset`` of percent errors.
    """
    vals, vecs = np.linalg.eigh(0.5 * (cov_physical + cov_physical.T))
    std = np.sqrt(np.clip(vals, 0.0, None))
    d = (rng.standard_normal((n_draws, 10)) * std) @ vecs.T
    return {
        "mass": 100.0 * np.abs(d[:, 0]) / abs(mass),
        "com_offset": 100.0 * np.linalg.norm(d[:, 1:4], axis=1) / np.linalg.norm(com_offset),
        "inertia": 100.0 * np.linalg.norm(d[:, 4:10], axis=1) / np.linalg.norm(inertia_vector),
    }


def trajectory_covariance(
    trajectory: FourierTrajectory,
    pi: np.ndarray,
    pose_noise_std: np.ndarray,
    sample_hz: float,
    cycles: int,
    n_harmonics: int | None = None,
    wrench_noise_std: np.ndarray | None = None,
) -> np.ndarray:
    """Linearised Cov(pi-hat) for a trajectory tracked perfectly and sampled at ``sample_hz``.

    Args:
        trajectory: The (reference) trajectory.
        pi: Parameters at which to linearise (eq. 19).
        pose_noise_std: Per-sample pose noise std (6,).
        sample_hz: Sampling rate (``period * sample_hz`` samples per cycle).
        cycles: Cycles averaged C.
        n_harmonics: Harmonics kept by the filter (default: the trajectory's).
        wrench_noise_std: Optional per-sample wrench noise std (6,).

    Returns:
        Covariance of pi-hat (10x10).
    """
    ns = round(trajectory.period * sample_hz)
    times = np.arange(ns) / sample_hz
    n = trajectory.n_harmonics if n_harmonics is None else n_harmonics
    return parameter_covariance(times, trajectory.period, n, *trajectory.evaluate(times), pi=pi,
                                pose_noise_std=np.asarray(pose_noise_std, float),
                                averaged_samples=cycles * ns, wrench_noise_std=wrench_noise_std,
                                cycles=cycles)
