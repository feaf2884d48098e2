"""Exponentially convergent SO(3) attitude controller (paper eq. 10): numpy front doors.

The law itself, its derivation and its hot-path float form (:func:`so3_moment_fast`, the
error quaternion, :func:`attitude_angle`) are in :mod:`cobot_envs.robots.laws`, beside the
pose tracker that runs it; here are the array forms and the helpers controllers use:
:func:`attitude_error` (eq. 10's ``e_R = sign(w_e) v_e``), the literal matrix formula
:func:`attitude_error_matrix` kept as the reference the tests compare against
and :func:`so3_moment` (quaternion helpers: :mod:`cobot_envs.geometry`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

# the quaternion maths is cobot_envs.geometry's, the float control laws cobot_envs.robots.laws'
from cobot_envs.geometry import error_quaternion
from cobot_envs.robots.laws import so3_moment_fast


# ---------------------------------------------------------------------- errors
def attitude_error(q: Sequence[float], q_d: Sequence[float]) -> np.ndarray:
    """Eq. 10's ``e_R`` (exponential variant) from quaternions: ``sign(w_e) v_e``."""
    ex, ey, ez, ew = error_quaternion(q, q_d)
    s = -1.0 if ew < 0.0 else 1.0
    return np.array([s * ex, s * ey, s * ez])


def attitude_error_matrix(rot: np.ndarray, rot_d: np.ndarray) -> np.ndarray:
    """Eq. 10's ``e_R`` from rotation matrices, literally (undefined at 180 deg)."""
    re = np.asarray(rot_d).T @ np.asarray(rot)
    d = re - re.T
    denom = 2.0 * math.sqrt(max(0.0, 1.0 + float(np.trace(re))))
    if denom == 0.0:
        raise ValueError("attitude_error_matrix is undefined for a 180 deg error")
    return np.array([d[2, 1], d[0, 2], d[1, 0]]) / denom


# ---------------------------------------------------------------- moment law
def so3_moment(
    q: Sequence[float], omega: Sequence[float], q_d: Sequence[float],
    omega_d: Sequence[float], omega_dot_d: Sequence[float], inertia: np.ndarray,
    k_r: float, k_omega: float, rate_limit: float = math.inf, exact_cancellation: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Body moment of eq. 10; returns ``(M, e_R, e_w)`` as arrays (see module doc).

    Args:
        q: Attitude quaternion (x, y, z, w).
        omega: Body angular velocity (rad/s).
        q_d: Desired attitude quaternion.
        omega_d: Desired angular velocity, desired body frame (rad/s).
        omega_dot_d: Desired angular acceleration, desired body frame (rad/s^2).
        inertia: J (3x3) used by the law (the model's, or an estimate).
        k_r: J-normalised attitude gain (1/s^2).
        k_omega: J-normalised rate gain (1/s).
        rate_limit: Norm clamp of the rate demand ``(k_R / k_w) e_R`` (rad/s).
        exact_cancellation: Lee et al.'s CDC feed-forward (default) or the paper's print.
    """
    j9 = [float(x) for x in np.asarray(inertia, dtype=float).reshape(9)]
    m, e_r, e_w = so3_moment_fast([float(x) for x in q], [float(x) for x in omega],
                                  [float(x) for x in q_d], [float(x) for x in omega_d],
                                  [float(x) for x in omega_dot_d], j9, float(k_r),
                                  float(k_omega), float(rate_limit), exact_cancellation)
    return np.array(m), np.array(e_r), np.array(e_w)
