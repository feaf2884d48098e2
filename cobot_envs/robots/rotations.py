"""Fast scalar-last quaternion helpers (x, y, z, w) in double precision.

Small pure-numpy functions for hot loops (the simulator's frame bookkeeping
and the controllers); scipy's ``Rotation`` is used everywhere else.
"""

from __future__ import annotations

import numpy as np


def quat_to_matrix(q: np.ndarray | tuple[float, ...]) -> np.ndarray:
    """Rotation matrix of a unit quaternion (x, y, z, w)."""
    x, y, z, w = q
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    return np.array([
        [1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy)],
        [2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx)],
        [2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy)],
    ])


def quat_multiply(a: np.ndarray | tuple[float, ...], b: np.ndarray | tuple[float, ...]) -> np.ndarray:
    """Hamilton product a * b (rotation b first, then a), scalar last."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ])


def quat_conjugate(q: np.ndarray | tuple[float, ...]) -> np.ndarray:
    """Inverse of a unit quaternion."""
    x, y, z, w = q
    return np.array([-x, -y, -z, w])


def compose(p_a: np.ndarray, q_a: np.ndarray, p_b: np.ndarray, q_b: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
    """Transform composition T_a * T_b of (position, quaternion) pairs."""
    return np.asarray(p_a) + quat_to_matrix(q_a) @ np.asarray(p_b), quat_multiply(q_a, q_b)


def invert(p: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse transform of (position, quaternion)."""
    qi = quat_conjugate(q)
    return -(quat_to_matrix(qi) @ np.asarray(p)), qi
