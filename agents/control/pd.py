"""Translation control: feedback linearisation (eq. 8) and PD (eq. 9).

The translational part of eq. 6 (``m v' = R F``) is linearised by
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
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from agents.control.attitude import Vec3, rotate_inverse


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


def pd_acceleration(
    position: Sequence[float], velocity: Sequence[float], position_d: Sequence[float],
    velocity_d: Sequence[float], acceleration_d: Sequence[float] = (0.0, 0.0, 0.0), *,
    k_x: float, k_v: float, speed_limit: float = math.inf,
) -> np.ndarray:
    """Commanded inertial acceleration ``p`` of eq. 9 with feed-forward (m/s^2).

    Args:
        position, velocity: Current ``x``, ``v`` (inertial frame).
        position_d, velocity_d, acceleration_d: Reference ``x_d``, ``v_d``, ``a_d``.
        k_x: Proportional gain (1/s^2).
        k_v: Derivative gain (1/s).
        speed_limit: Norm clamp of the velocity demand ``(k_x / k_v) e_x`` (m/s).
    """
    p, _ = pd_acceleration_fast([float(c) for c in position], [float(c) for c in velocity],
                                [float(c) for c in position_d], [float(c) for c in velocity_d],
                                [float(c) for c in acceleration_d], float(k_x), float(k_v),
                                float(speed_limit))
    return np.array(p)


def feedback_linearised_force(mass: float, quaternion: Sequence[float],
                              acceleration: Sequence[float]) -> np.ndarray:
    """Eq. 8: the body force ``F = m R^T p`` that gives the inertial acceleration ``p``."""
    f = rotate_inverse([float(c) for c in quaternion], [float(c) for c in acceleration])
    return mass * np.array(f)
