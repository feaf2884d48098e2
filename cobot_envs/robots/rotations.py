"""Fast scalar-last quaternion helpers (x, y, z, w) in double precision.

Small pure-numpy functions for hot loops (the simulator's frame bookkeeping,
the controllers, the tasks' terms), batched variants that keep the scalar
ones' arithmetic (bitwise equal rows), and a faster front door to scipy's
``Rotation.from_matrix``; scipy's ``Rotation`` is used everywhere else.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

_EYE3 = np.eye(3)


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


# quat_to_matrix's nine entries as (a, b, sign): entry = 2 (a + sign b), minus from 1 on the
# diagonal; a and b index the flattened outer product q q^T of (x, y, z, w) = (0, 1, 2, 3)
_X, _Y, _Z, _W = 0, 1, 2, 3
_TERMS = ((_Y * 5, _Z * 5, 1.0), (_X * 4 + _Y, _W * 4 + _Z, -1.0), (_X * 4 + _Z, _W * 4 + _Y, 1.0),
          (_X * 4 + _Y, _W * 4 + _Z, 1.0), (_X * 5, _Z * 5, 1.0), (_Y * 4 + _Z, _W * 4 + _X, -1.0),
          (_X * 4 + _Z, _W * 4 + _Y, -1.0), (_Y * 4 + _Z, _W * 4 + _X, 1.0), (_X * 5, _Y * 5, 1.0))
_TERM_A = np.array([t[0] for t in _TERMS])
_TERM_B = np.array([t[1] for t in _TERMS])
_TERM_SIGN = np.array([t[2] for t in _TERMS])
_DIAGONAL = np.array([0, 4, 8])


def quat_to_matrices(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (n, 3, 3) of unit quaternions (n, 4) xyzw.

    The same products and sums as :func:`quat_to_matrix` (IEEE products and sums
    commute, ``a + (-b)`` is ``a - b``), row by row bitwise equal, in a dozen array
    operations whatever ``n``; C-ordered like ``np.array`` of those matrices.
    """
    n = q.shape[0]
    outer = (q[:, :, None] * q[:, None, :]).reshape(n, 16)
    # np.take keeps the result C-ordered (fancy indexing would not): downstream matrix
    # products then make the same BLAS calls as with quat_to_matrix's matrices
    out = 2 * (np.take(outer, _TERM_A, axis=1) + _TERM_SIGN * np.take(outer, _TERM_B, axis=1))
    out[:, _DIAGONAL] = 1 - out[:, _DIAGONAL]
    return out.reshape(n, 3, 3)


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


_ROLL1, _ROLL2 = np.array([1, 2, 0]), np.array([2, 0, 1])


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` of 3-vectors (last axis, broadcasting), same arithmetic
    (``a1 b2 - a2 b1`` ...), a fraction of its overhead."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return (np.take(a, _ROLL1, axis=-1) * np.take(b, _ROLL2, axis=-1)
            - np.take(a, _ROLL2, axis=-1) * np.take(b, _ROLL1, axis=-1))


def rotation_from_matrix(matrix: np.ndarray) -> Rotation:
    """``Rotation.from_matrix(matrix)`` (scipy), the same result, faster for rotations.

    scipy checks every matrix (positive determinant, Gram matrix within 1e-12 of the
    identity) and orthogonalises only those that fail; the others it converts as
    they are, which is what ``assume_valid=True`` does without the checks. Here a
    stricter test (Gram matrix within 1e-13, determinant above 1/2) picks the
    matrices scipy would pass for certain; anything else takes scipy's full path.
    """
    m = np.asarray(matrix, dtype=float)
    if m.shape[-2:] == (3, 3) and m.size:
        gram = np.matmul(m, np.swapaxes(m, -1, -2))
        if np.abs(gram - _EYE3).max() <= 1e-13 and bool((np.linalg.det(m) > 0.5).all()):
            return Rotation.from_matrix(m, assume_valid=True)
    return Rotation.from_matrix(m)
