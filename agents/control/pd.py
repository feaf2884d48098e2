"""Translation control: feedback linearisation (eq. 8) and PD (eq. 9), numpy front doors.

The law, its speed limit without wind-up and its hot-path float form
(:func:`cobot_envs.robots.laws.pd_acceleration_fast`) are in :mod:`cobot_envs.robots.laws`.
Frames: positions, velocities, accelerations in the inertial frame; the force is in the
body frame (what the allocation takes).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from cobot_envs.geometry import rotate_inverse
from cobot_envs.robots.laws import pd_acceleration_fast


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
