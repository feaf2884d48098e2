"""Regressor of the Newton-Euler equations linear in the inertial parameters (eq. 17-23).

With ``a = R^T p_c_ddot`` the body-frame acceleration of the robot CoM ``P_c``
(the paper's eq. 18 prints a velocity ``R^-1 p_c_dot`` in the first column;
it is a typo: docs/architecture.md#notes-on-the-papers-equations), eq. 14-16 read

    F = m a + (S(w_dot) + S(w) S(w)) (m p_off)
    M = -S(a) (m p_off) + L(w_dot) j + S(w) L(w) j

where ``j = [Jxx, Jxy, Jxz, Jyy, Jyz, Jzz]`` are the entries of ``J_c`` (inertia
about ``P_c``) and ``L(w) j = J_c w``. So ``gamma(X, X_dot, X_ddot) pi = tau``
(eq. 17) with ``pi`` of eq. 19 and ``tau = [F; M]`` the body wrench about
``P_c`` (eq. 20); ``W`` and ``b`` stack N samples (eq. 22-23).

The parallel-axis theorem (eq. 16) and the ``pi <-> (m, p_off, J_c, J_s)``
conversions live in :mod:`agents.estimation.params` and are re-exported here.
"""

from __future__ import annotations

import numpy as np

from agents.estimation.euler import body_rates_zyx, rotation_zyx
from agents.estimation.params import (
    PI_NAMES,
    InertialParams,
    inertia_to_vector,
    parallel_axis,
    vector_to_inertia,
)
from cobot_envs.geometry import skew as skew_batch

__all__ = [
    "PI_NAMES",
    "InertialParams",
    "body_kinematics",
    "inertia_to_vector",
    "parallel_axis",
    "regressor",
    "skew_batch",
    "solve_least_squares",
    "stack_regressor",
    "stack_wrench",
    "thin_svd",
    "vector_to_inertia",
]


def _inertia_map(w: np.ndarray) -> np.ndarray:
    """L(w) with ``L(w) [Jxx, Jxy, Jxz, Jyy, Jyz, Jzz] = J w``, shape ``(..., 3, 6)``."""
    lw = np.zeros(w.shape[:-1] + (3, 6))
    wx, wy, wz = w[..., 0], w[..., 1], w[..., 2]
    lw[..., 0, 0], lw[..., 0, 1], lw[..., 0, 2] = wx, wy, wz
    lw[..., 1, 1], lw[..., 1, 3], lw[..., 1, 4] = wx, wy, wz
    lw[..., 2, 2], lw[..., 2, 4], lw[..., 2, 5] = wx, wy, wz
    return lw


def body_kinematics(
    pose: np.ndarray, pose_dot: np.ndarray, pose_ddot: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Rotation, body acceleration, body rate and body angular acceleration.

    Args:
        pose: ``X = [x, y, z, phi, theta, psi]``, shape ``(N, 6)``.
        pose_dot: ``X_dot``, shape ``(N, 6)``.
        pose_ddot: ``X_ddot``, shape ``(N, 6)``.

    Returns:
        ``(R (N,3,3), a = R^T p_ddot (N,3), omega (N,3), omega_dot (N,3))``.
    """
    pose = np.atleast_2d(np.asarray(pose, dtype=float))
    pose_dot = np.atleast_2d(np.asarray(pose_dot, dtype=float))
    pose_ddot = np.atleast_2d(np.asarray(pose_ddot, dtype=float))
    rot = rotation_zyx(pose[:, 3:6])
    acc_body = np.einsum("nji,nj->ni", rot, pose_ddot[:, 0:3])
    omega, omega_dot = body_rates_zyx(pose[:, 3:6], pose_dot[:, 3:6], pose_ddot[:, 3:6])
    return rot, acc_body, omega, omega_dot


def regressor(pose: np.ndarray, pose_dot: np.ndarray, pose_ddot: np.ndarray) -> np.ndarray:
    """Regressor gamma of eq. 18 at each sample.

    Args:
        pose: ``X``, shape ``(N, 6)``.
        pose_dot: ``X_dot``, shape ``(N, 6)``.
        pose_ddot: ``X_ddot``, shape ``(N, 6)``.

    Returns:
        ``gamma``, shape ``(N, 6, 10)``, with ``gamma[k] @ pi = [F; M]`` at sample k.
    """
    _, acc, w, wd = body_kinematics(pose, pose_dot, pose_ddot)
    n = acc.shape[0]
    sw = skew_batch(w)
    gamma = np.zeros((n, 6, 10))
    gamma[:, 0:3, 0] = acc
    gamma[:, 0:3, 1:4] = skew_batch(wd) + sw @ sw
    gamma[:, 3:6, 1:4] = -skew_batch(acc)
    gamma[:, 3:6, 4:10] = _inertia_map(wd) + sw @ _inertia_map(w)
    return gamma


def stack_regressor(pose: np.ndarray, pose_dot: np.ndarray, pose_ddot: np.ndarray) -> np.ndarray:
    """W of eq. 22: the regressors of N samples stacked, shape ``(6N, 10)``."""
    return regressor(pose, pose_dot, pose_ddot).reshape(-1, 10)


def stack_wrench(wrench: np.ndarray) -> np.ndarray:
    """b of eq. 23: body wrenches ``[F; M]`` of N samples stacked, shape ``(6N,)``."""
    w = np.asarray(wrench, dtype=float)
    if w.ndim != 2 or w.shape[1] != 6:
        raise ValueError(f"wrench must have shape (N, 6), got {w.shape}")
    return w.reshape(-1)


def thin_svd(w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Thin SVD ``W = U diag(s) V^T`` of a tall matrix through its QR factorisation.

    ``W = Q R`` then ``R = U_r diag(s) V^T``, so ``U = Q U_r``. Same result as
    ``numpy.linalg.svd(W, full_matrices=False)`` but much faster for tall
    ``W`` (6N x 10) when BLAS threads compete for a few cores.
    """
    q, r = np.linalg.qr(w, mode="reduced")
    ur, s, vt = np.linalg.svd(r)
    return q @ ur, s, vt


def solve_least_squares(w: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares solution of eq. 21 (eq. 24 without forming (W^T W)^-1) and ||e|| (eq. 28).

    ``W = Q R``; the minimum-norm solution of ``R pi = Q^T b`` (SVD of the 10x10
    ``R``, so rank-deficient ``W`` is handled) minimises ``||b - W pi||``.

    Args:
        w: Regressor W, shape ``(6N, 10)``.
        b: Wrench vector b, shape ``(6N,)``.

    Returns:
        ``(pi_hat, residual_norm)``.
    """
    q, r = np.linalg.qr(w, mode="reduced")
    pi, *_ = np.linalg.lstsq(r, q.T @ b, rcond=None)
    return pi, float(np.linalg.norm(b - w @ pi))
