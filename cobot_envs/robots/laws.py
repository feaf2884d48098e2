"""The tracker's control laws on Python floats: PD (eq. 9) and SO(3) attitude (eq. 10).

These are the hot-path forms the :class:`cobot_envs.robots.tracker.PoseTracker` runs at
the physics rate; the numpy front doors (``pd_acceleration``, ``so3_moment``,
``feedback_linearised_force``) live in :mod:`agents.control.pd` and
:mod:`agents.control.attitude`.

Translation (eq. 8, 9). The translational part of eq. 6 (``m v' = R F``) is linearised by
``F = m R^T p`` (eq. 8), which leaves the double integrator ``x'' = p`` for a
PD with acceleration feed-forward (eq. 9 plus ``a_d``)::

    p = a_d - k_x e_x - k_v e_v,      e_x = x - x_d,  e_v = v - v_d

Speed limit without wind-up. The same law is written
``p = a_d - k_v (e_v + (k_x / k_v) e_x)``; the second term in the bracket is a
velocity demand, which is clamped in norm to ``speed_limit``. Inside
``|e_x| < speed_limit k_v / k_x`` this is exactly eq. 9; farther away the
robot closes in at ``speed_limit`` (relative to the reference) along the
straight line, then enters the linear region on the line
``e_v = -(k_x / k_v) e_x``, from which a critically (or over-) damped PD
never overshoots. There is no integrator, so nothing winds up while the
allocation scales the force down.

Frames: positions, velocities, accelerations in the inertial frame; the force
is in the body frame (what the allocation takes).

Attitude (eq. 10). Eq. 10 follows Lee, Leok and McClamroch (2010). With ``R_e = R_d^T R`` the
paper's attitude error is

    e_R = 1 / (2 sqrt(1 + tr R_e)) * vee(R_e - R_e^T),

the gradient of ``Psi = 2 - sqrt(1 + tr R_e)``: the *exponentially* convergent
variant (the plain ``0.5 vee(.)`` error of the 2010 paper fades as
``sin(theta)`` near 180 deg; this one grows as ``sin(theta / 2)``). Written with
the error quaternion ``q_e = q_d^* (x) q = (v, w)``, ``tr R_e = 4 w^2 - 1`` and
``vee(R_e - R_e^T) = 4 w v``, so

    e_R = sign(w) v,       |e_R| = sin(theta / 2),

which is what :func:`so3_moment_fast` uses: no division, and well defined
right up to 180 deg (at exactly 180 deg, ``w = 0``, the + sign is taken).
``agents.control.attitude.attitude_error_matrix`` is the literal matrix formula, kept as
the reference the tests compare against.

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

from cobot_envs.geometry import Vec3, error_quaternion, rotate


# ----------------------------------------------------------------- attitude distance
def attitude_angle(q: Sequence[float], q_d: Sequence[float]) -> float:
    """Geodesic distance between two attitudes in rad, in [0, pi]."""
    ex, ey, ez, ew = error_quaternion(q, q_d)
    return 2.0 * math.atan2(math.sqrt(ex * ex + ey * ey + ez * ez), abs(ew))



# ------------------------------------------------------------------ eq. 9
def pd_acceleration_fast(
    x: Sequence[float], v: Sequence[float], x_d: Sequence[float], v_d: Sequence[float],
    a_d: Sequence[float], k_x: float, k_v: float, speed_limit: float = math.inf,
) -> tuple[Vec3, Vec3]:
    """Eq. 9 (+ feed-forward, speed-limited) on floats; returns ``(p, e_x)``."""
    ex, ey, ez = x[0] - x_d[0], x[1] - x_d[1], x[2] - x_d[2]
    ratio = k_x / k_v
    dx, dy, dz = ratio * ex, ratio * ey, ratio * ez
    dn2 = dx * dx + dy * dy + dz * dz
    if dn2 > speed_limit * speed_limit:
        s = speed_limit / math.sqrt(dn2)
        dx, dy, dz = dx * s, dy * s, dz * s
    p = (a_d[0] - k_v * (v[0] - v_d[0] + dx),
         a_d[1] - k_v * (v[1] - v_d[1] + dy),
         a_d[2] - k_v * (v[2] - v_d[2] + dz))
    return p, (ex, ey, ez)



# ----------------------------------------------------------------- eq. 10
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

