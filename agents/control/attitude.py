"""Exponentially convergent SO(3) attitude controller (paper eq. 10).

Eq. 10 follows Lee, Leok and McClamroch (2010). With ``R_e = R_d^T R`` the
paper's attitude error is

    e_R = 1 / (2 sqrt(1 + tr R_e)) * vee(R_e - R_e^T),

the gradient of ``Psi = 2 - sqrt(1 + tr R_e)``: the *exponentially* convergent
variant (the plain ``0.5 vee(.)`` error of the 2010 paper fades as
``sin(theta)`` near 180 deg; this one grows as ``sin(theta / 2)``). Written with
the error quaternion ``q_e = q_d^* (x) q = (v, w)``, ``tr R_e = 4 w^2 - 1`` and
``vee(R_e - R_e^T) = 4 w v``, so

    e_R = sign(w) v,       |e_R| = sin(theta / 2),

which is what :func:`attitude_error` computes: no division, and well defined
right up to 180 deg (at exactly 180 deg, ``w = 0``, the + sign is taken).
:func:`attitude_error_matrix` is the literal matrix formula, kept as the
reference the tests compare against.

Moment law (Lee et al. 2010, CDC form, which cancels the gyroscopic coupling
exactly)::

    e_w = w - R^T R_d w_d
    M   = J (-k_R e_R - k_w e_w) + w x J w - J (w x R^T R_d w_d - R^T R_d wdot_d)

so the closed loop is ``d/dt e_w = -k_R e_R - k_w e_w`` whatever ``J``. The
gains are *J-normalised* (units 1/s^2 and 1/s): about every axis the
linearised loop is ``theta'' + k_w theta' + (k_R / 2) theta = 0``, i.e. natural
frequency ``sqrt(k_R / 2)`` and damping ``k_w / (2 sqrt(k_R / 2))``. With
``J = I`` the law is eq. 10 with the paper's scalar gains. The paper prints the
feed-forward as ``S(R^T R_d w_d) J R^T R_d w_d + J R^T R_d wdot_d`` (the
``S^-1`` and the first ``wdot_d`` there are typos), the form of Lee et al.'s
arXiv version; it equals ours when ``e_w = 0`` and is available with
``exact_cancellation=False``.

Optional rate limit (no wind-up, bounded rates for large errors). The law is
rewritten ``-k_w (e_w + (k_R / k_w) e_R)``: the bracket's second term is a rate
demand, which is clamped (in norm) to ``rate_limit``. Inside
``|e_R| < rate_limit k_w / k_R`` nothing changes; beyond it the robot turns
at (at most) ``rate_limit`` relative to the reference, with no integrator to
wind up.

Hot path in pure Python floats: quaternions are (x, y, z, w) sequences,
angular velocities in the BODY frame (``BodyState`` convention), the desired
angular velocity and acceleration in the DESIRED body frame (eq. 10's ``w_d``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

# the quaternion maths is cobot_envs.geometry's; these names stay importable from here
from cobot_envs.geometry import Quat as Quat
from cobot_envs.geometry import Vec3, error_quaternion, rotate
from cobot_envs.geometry import matrix_to_quat as matrix_to_quat
from cobot_envs.geometry import quat_product as quat_multiply  # noqa: F401
from cobot_envs.geometry import rotate_inverse as rotate_inverse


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


def attitude_angle(q: Sequence[float], q_d: Sequence[float]) -> float:
    """Geodesic distance between two attitudes in rad, in [0, pi]."""
    ex, ey, ez, ew = error_quaternion(q, q_d)
    return 2.0 * math.atan2(math.sqrt(ex * ex + ey * ey + ez * ez), abs(ew))


# ---------------------------------------------------------------- moment law
def so3_moment_fast(
    q: Sequence[float], omega: Sequence[float], q_d: Sequence[float],
    omega_d: Sequence[float], omega_dot_d: Sequence[float], inertia9: Sequence[float],
    k_r: float, k_omega: float, rate_limit: float = math.inf, exact_cancellation: bool = True,
) -> tuple[Vec3, Vec3, Vec3]:
    """Eq. 10 on Python floats; returns ``(M, e_R, e_w)`` as tuples.

    Args:
        q: Attitude (x, y, z, w). omega: body rate (rad/s).
        q_d: Desired attitude. omega_d, omega_dot_d: desired rate and angular
            acceleration in the desired body frame.
        inertia9: J row-major, 9 floats.
        k_r, k_omega: J-normalised gains (1/s^2, 1/s).
        rate_limit: Clamp of the rate demand ``(k_R / k_w) e_R`` (rad/s).
        exact_cancellation: CDC form (True) or the paper's printed feed-forward.
    """
    ex, ey, ez, ew = error_quaternion(q, q_d)
    if ew < 0.0:
        ex, ey, ez = -ex, -ey, -ez
    # R^T R_d = R_e^T: rotate by conj(q_e) (sign of q_e irrelevant for rotations).
    cq = (-ex, -ey, -ez, abs(ew))
    wdx, wdy, wdz = rotate(cq, omega_d)
    adx, ady, adz = rotate(cq, omega_dot_d)
    wx, wy, wz = omega
    eox, eoy, eoz = wx - wdx, wy - wdy, wz - wdz
    ratio = k_r / k_omega
    rx, ry, rz = ratio * ex, ratio * ey, ratio * ez
    rn2 = rx * rx + ry * ry + rz * rz
    if rn2 > rate_limit * rate_limit:
        s = rate_limit / math.sqrt(rn2)
        rx, ry, rz = rx * s, ry * s, rz * s
    j00, j01, j02, j10, j11, j12, j20, j21, j22 = inertia9
    if exact_cancellation:
        # a = -k_w (e_w + rate demand) - w x w_d_b + wdot_d_b
        ax = -k_omega * (eox + rx) - (wy * wdz - wz * wdy) + adx
        ay = -k_omega * (eoy + ry) - (wz * wdx - wx * wdz) + ady
        az = -k_omega * (eoz + rz) - (wx * wdy - wy * wdx) + adz
        hx = j00 * wx + j01 * wy + j02 * wz
        hy = j10 * wx + j11 * wy + j12 * wz
        hz = j20 * wx + j21 * wy + j22 * wz
        gx, gy, gz = wy * hz - wz * hy, wz * hx - wx * hz, wx * hy - wy * hx
    else:
        ax = -k_omega * (eox + rx) + adx
        ay = -k_omega * (eoy + ry) + ady
        az = -k_omega * (eoz + rz) + adz
        hx = j00 * wdx + j01 * wdy + j02 * wdz
        hy = j10 * wdx + j11 * wdy + j12 * wdz
        hz = j20 * wdx + j21 * wdy + j22 * wdz
        gx, gy, gz = wdy * hz - wdz * hy, wdz * hx - wdx * hz, wdx * hy - wdy * hx
    m = (j00 * ax + j01 * ay + j02 * az + gx,
         j10 * ax + j11 * ay + j12 * az + gy,
         j20 * ax + j21 * ay + j22 * az + gz)
    return m, (ex, ey, ez), (eox, eoy, eoz)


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
