"""Body frames from pybullet's centre-of-mass states (compiled, one pass per frame)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from cobot_envs.geometry.quaternion import hamilton_into, quat_matrix_into


def body_frames(raw: np.ndarray, arm: np.ndarray, turn: np.ndarray, moved: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """:func:`body_frames_into` into new arrays: ``(pos, quat, rot, vel, rate, bad)``."""
    n = raw.shape[0]
    pos, quat, vel, rate = np.empty((n, 3)), np.empty((n, 4)), np.empty((n, 3)), np.empty((n, 3))
    rot = np.empty((n, 3, 3))
    bad = body_frames_into(raw, arm, turn, moved, pos, quat, rot, vel, rate)
    return pos, quat, rot, vel, rate, bad


@njit(cache=True)
def body_frames_into(raw: np.ndarray, arm: np.ndarray, turn: np.ndarray, moved: np.ndarray,
                     pos: np.ndarray, quat: np.ndarray, rot: np.ndarray, vel: np.ndarray,
                     rate: np.ndarray) -> int:
    """Body-frame states from pybullet's centre-of-mass states, into the given arrays
    (new arrays returned from compiled code cost more than the conversion itself).

    Args:
        raw: (n, 13) rows ``[p (3), q (4, x y z w), v (3), w (3, world)]`` of the
            inertial (CoM) frame as pybullet reports them (``q`` is renormalised).
        arm, turn: (n, 3) / (n, 4) the body frame in the inertial frame (``frame_inverse``),
            used where ``moved[i]``.
        moved: (n,) bool, the body frame differs from the inertial frame.

        pos, quat, rot, vel, rate: outputs: position (n, 3), quaternion (n, 4, unit,
            w >= 0), rotation (n, 3, 3, world <- body), velocity (n, 3, world) and body
            rate (n, 3, body frame) of each body frame.

    Returns:
        The first row that is not finite (-1 if none).
    """
    n = raw.shape[0]
    tmp = np.empty((3, 3))
    q = np.empty(4)
    bad = -1
    for i in range(n):
        p, v, w = raw[i, 0:3], raw[i, 7:10], raw[i, 10:13]
        qn = math.sqrt(raw[i, 3] ** 2 + raw[i, 4] ** 2 + raw[i, 5] ** 2 + raw[i, 6] ** 2)
        for k in range(4):  # pybullet's quaternion, renormalised
            q[k] = raw[i, 3 + k] / qn
        if moved[i]:
            quat_matrix_into(q, tmp)
            for r in range(3):
                pos[i, r] = p[r] + tmp[r, 0] * arm[i, 0] + tmp[r, 1] * arm[i, 1] + \
                    tmp[r, 2] * arm[i, 2]
            hamilton_into(q, turn[i], quat[i])
            dx, dy, dz = pos[i, 0] - p[0], pos[i, 1] - p[1], pos[i, 2] - p[2]
            vel[i, 0] = v[0] + (w[1] * dz - w[2] * dy)
            vel[i, 1] = v[1] + (w[2] * dx - w[0] * dz)
            vel[i, 2] = v[2] + (w[0] * dy - w[1] * dx)
        else:
            pos[i] = p
            quat[i] = q
            vel[i] = v
        qi = quat[i]
        norm = math.sqrt(qi[0] * qi[0] + qi[1] * qi[1] + qi[2] * qi[2] + qi[3] * qi[3])
        sign = -1.0 if qi[3] < 0.0 else 1.0
        for k in range(4):
            qi[k] = sign * (qi[k] / norm)
        quat_matrix_into(qi, rot[i])
        for r in range(3):  # R^T w: world rate to body frame
            rate[i, r] = rot[i, 0, r] * w[0] + rot[i, 1, r] * w[1] + rot[i, 2, r] * w[2]
        if bad < 0:
            for k in range(13):
                if not math.isfinite(raw[i, k]):
                    bad = i
                    break
            for k in range(4):
                if not math.isfinite(qi[k]):
                    bad = i
    return bad
