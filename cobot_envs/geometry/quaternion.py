"""Quaternions (x, y, z, w, scalar last) and rotation matrices, each formula once.

Every formula is written once, as an element-wise function of scalars
(``*_terms``) that works unchanged on Python floats, on numpy columns, on casadi
symbols (``agents.control.nmpc_ocp``) and, compiled, inside numba kernels. The
numpy and compiled forms below call it, so they agree bitwise:

- Hamilton product: :func:`hamilton_terms`; :func:`quat_multiply`, :func:`quat_multiply_rows`,
  :func:`quat_product` (floats), :func:`error_quaternion`; compiled :func:`hamilton_into`.
- quaternion rate: :func:`quat_rate_terms`; :func:`quat_rate`.
- rotation matrix: :func:`quat_matrix_terms`; :func:`quat_to_matrix`, :func:`quat_to_matrices`;
  compiled :func:`quat_matrix_into`.
- matrix -> quaternion (Shepperd, branching): compiled, one matrix in place
  :func:`matrix_to_quaternion_into`; numpy, one matrix :func:`matrix_to_quaternion`; compiled,
  a batch :func:`matrices_to_quaternions_into`; the Python-float variant
  :func:`matrix_to_quaternion_floats` of the scripted policies (other arithmetic, see its note).
- rotation vectors: :func:`quat_from_rotvec` (exp); compiled :func:`log_into`,
  :func:`rotvec_into`, :func:`rotvecs_between`, :func:`attitude_error`, :func:`matrix_rotvecs`.

Plain IEEE arithmetic (no ``fastmath``): deterministic in every process.
``tests/test_geometry.py`` checks each form against scipy's ``Rotation``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numba import njit
from scipy.spatial.transform import Rotation

from cobot_envs.geometry.linalg import matvec
from cobot_envs.geometry.vectors import norm3

EPS = 1e-12
_EYE3 = np.eye(3)
Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


# ================================================================ element-wise definitions
def hamilton_terms(ax: Any, ay: Any, az: Any, aw: Any, bx: Any, by: Any, bz: Any, bw: Any
                   ) -> tuple[Any, Any, Any, Any]:
    """Hamilton product ``a * b`` (rotation ``b`` first, then ``a``), component by component."""
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def quat_rate_terms(x: Any, y: Any, z: Any, w: Any, ox: Any, oy: Any, oz: Any
                    ) -> tuple[Any, Any, Any, Any]:
    """``2 dq/dt = q * [omega, 0]`` for the body rate ``omega``, component by component
    (the products of :func:`hamilton_terms` that are not zero)."""
    return (w * ox + y * oz - z * oy,
            w * oy + z * ox - x * oz,
            w * oz + x * oy - y * ox,
            -x * ox - y * oy - z * oz)


def quat_matrix_terms(x: Any, y: Any, z: Any, w: Any) -> tuple[Any, ...]:
    """The nine entries (row by row) of the rotation matrix (world <- body) of the unit
    quaternion ``(x, y, z, w)``."""
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    return (1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy),
            2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx),
            2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy))


_hamilton_c = njit(cache=True)(hamilton_terms)
_quat_matrix_c = njit(cache=True)(quat_matrix_terms)


# ============================================================================ float / numpy
def quat_multiply(a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` (rotation ``b`` first, then ``a``) of two quaternions."""
    return np.array(hamilton_terms(*a, *b))


def quat_multiply_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """:func:`quat_multiply` row by row, (n, 4) x (n, 4) -> (n, 4) (either may be one row):
    :func:`hamilton_terms` on the columns (the tasks' and action modes' batched form)."""
    a, b = np.atleast_2d(np.asarray(a, dtype=float)), np.atleast_2d(np.asarray(b, dtype=float))
    return np.stack(np.broadcast_arrays(*hamilton_terms(*a.T, *b.T)), axis=-1)


def quat_product(a: Sequence[float], b: Sequence[float]) -> Quat:
    """:func:`quat_multiply` as a tuple of Python floats (the controllers' hot path)."""
    return hamilton_terms(*a, *b)


def quat_conjugate(q: Sequence[float] | np.ndarray) -> np.ndarray:
    """Inverse of a unit quaternion."""
    x, y, z, w = q
    return np.array([-x, -y, -z, w])


def error_quaternion(q: Sequence[float], q_d: Sequence[float]) -> Quat:
    """``q_e = q_d^* (x) q``, the quaternion of ``R_e = R_d^T R`` (Python floats)."""
    dx, dy, dz, dw = q_d
    return hamilton_terms(-dx, -dy, -dz, dw, *q)


def quat_rate(q: Sequence[float] | np.ndarray, omega_body: Sequence[float] | np.ndarray
              ) -> np.ndarray:
    """``dq/dt = 0.5 q (x) [omega, 0]`` of a scalar-last quaternion and its body rate."""
    return 0.5 * np.array(quat_rate_terms(*q, *omega_body))


def quat_to_matrix(q: Sequence[float] | np.ndarray) -> np.ndarray:
    """Rotation matrix (world <- body) of a unit quaternion (x, y, z, w)."""
    return np.array(quat_matrix_terms(*q)).reshape(3, 3)


def quat_to_matrices(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (n, 3, 3) of unit quaternions (n, 4): :func:`quat_to_matrix` of
    each row (bitwise), in a dozen array operations whatever ``n``; C-ordered."""
    q = np.asarray(q, dtype=float)
    return np.stack(quat_matrix_terms(*q.T), axis=-1).reshape(q.shape[0], 3, 3)


def rotate(q: Sequence[float], v: Sequence[float]) -> Vec3:
    """``R(q) v`` for a unit quaternion (x, y, z, w), on Python floats:
    ``t = 2 (q_v x v); v' = v + w t + q_v x t``."""
    x, y, z, w = q
    vx, vy, vz = v
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (vx + w * tx + (y * tz - z * ty),
            vy + w * ty + (z * tx - x * tz),
            vz + w * tz + (x * ty - y * tx))


def rotate_inverse(q: Sequence[float], v: Sequence[float]) -> Vec3:
    """``R(q)^T v`` (:func:`rotate` by the conjugate)."""
    x, y, z, w = q
    return rotate((-x, -y, -z, w), v)


def compose(p_a: np.ndarray, q_a: np.ndarray, p_b: np.ndarray, q_b: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
    """Transform composition T_a * T_b of (position, quaternion) pairs."""
    return (np.asarray(p_a) + matvec(quat_to_matrix(q_a), np.asarray(p_b, dtype=float)),
            quat_multiply(q_a, q_b))


def invert(p: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse transform of (position, quaternion)."""
    qi = quat_conjugate(q)
    return -matvec(quat_to_matrix(qi), np.asarray(p, dtype=float)), qi


def quat_from_rotvec(v: np.ndarray) -> np.ndarray:
    """Unit quaternions (n, 4) of rotation vectors (n, 3 or one 3-vector): the exponential
    ``[sin(|v| / 2) v / |v|, cos(|v| / 2)]`` (``v / 2`` near zero)."""
    v = np.atleast_2d(v)
    angle = np.sqrt(np.add.reduce(v * v, axis=-1))
    half = 0.5 * angle
    k = np.where(angle > EPS, np.sin(half) / np.maximum(angle, EPS), 0.5)
    return np.concatenate([v * k[:, None], np.cos(half)[:, None]], axis=1)


def matrix_to_quaternion(rot: np.ndarray | Sequence[Sequence[float]]) -> np.ndarray:
    """Unit quaternion (4, w >= 0) of one rotation matrix (:func:`matrix_to_quaternion_into`)."""
    q = np.empty(4)
    matrix_to_quaternion_into(np.ascontiguousarray(rot, dtype=float), q)
    return q


def matrix_to_quaternion_floats(rot: np.ndarray | Sequence[Sequence[float]]) -> Quat:
    """Unit quaternion (x, y, z, w, with w >= 0) of a rotation matrix on Python floats
    (Shepperd's method, the ``sqrt`` / divide variant the scripted policies' rollouts use;
    :func:`matrix_to_quaternion_into`, the compiled form, normalises instead and differs in the
    last bits, so the two are not interchangeable without new golden digests)."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = (
        (float(r[0]), float(r[1]), float(r[2])) for r in rot)
    tr = m00 + m11 + m22
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = ((m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s, 0.25 * s)
    elif m00 >= m11 and m00 >= m22:
        s = 2.0 * math.sqrt(max(1e-300, 1.0 + m00 - m11 - m22))
        q = (0.25 * s, (m01 + m10) / s, (m02 + m20) / s, (m21 - m12) / s)
    elif m11 >= m22:
        s = 2.0 * math.sqrt(max(1e-300, 1.0 + m11 - m00 - m22))
        q = ((m01 + m10) / s, 0.25 * s, (m12 + m21) / s, (m02 - m20) / s)
    else:
        s = 2.0 * math.sqrt(max(1e-300, 1.0 + m22 - m00 - m11))
        q = ((m02 + m20) / s, (m12 + m21) / s, 0.25 * s, (m10 - m01) / s)
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    sign = -1.0 if q[3] < 0.0 else 1.0
    return (sign * q[0] / n, sign * q[1] / n, sign * q[2] / n, sign * q[3] / n)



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


# ================================================================================ compiled
@njit(cache=True)
def quat_matrix_into(q: np.ndarray, out: np.ndarray) -> None:
    """Rotation matrix (world <- body) of unit quaternion ``q`` (x, y, z, w) into ``out``."""
    (out[0, 0], out[0, 1], out[0, 2], out[1, 0], out[1, 1], out[1, 2],
     out[2, 0], out[2, 1], out[2, 2]) = _quat_matrix_c(q[0], q[1], q[2], q[3])


@njit(cache=True)
def hamilton_into(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """``out = a * b`` (Hamilton product, x y z w)."""
    out[0], out[1], out[2], out[3] = _hamilton_c(a[0], a[1], a[2], a[3], b[0], b[1], b[2], b[3])


@njit(cache=True)
def log_into(e: np.ndarray, out: np.ndarray) -> None:
    """Rotation vector (3) of unit quaternion ``e`` (x y z w, ``w >= 0``) into ``out``:
    ``2 atan2(|v|, w) v / |v|`` (``2 v`` near the identity)."""
    s = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    f = 2.0 * math.atan2(s, e[3]) / s if s > EPS else 2.0
    for k in range(3):
        out[k] = e[k] * f


@njit(cache=True)
def rotvec_into(q: np.ndarray, g: np.ndarray, conj: np.ndarray, e: np.ndarray,
                out: np.ndarray) -> None:
    """Rotation vector (body frame of ``q``) taking ``q`` to ``g`` into ``out`` (3);
    ``conj``, ``e``: scratch (4)."""
    conj[0], conj[1], conj[2], conj[3] = -q[0], -q[1], -q[2], q[3]
    hamilton_into(conj, g, e)
    if e[3] < 0.0:
        for k in range(4):
            e[k] = -e[k]
    log_into(e, out)


@njit(cache=True)
def attitude_error(q: np.ndarray, q_goal: np.ndarray) -> float:
    """Angle (rad) of the shortest rotation taking attitude ``q`` to ``q_goal`` (x y z w):
    the norm of their :func:`rotvecs_between` row."""
    conj, e, rv = np.empty(4), np.empty(4), np.empty(3)
    rotvec_into(q, q_goal, conj, e, rv)
    return norm3(rv)


@njit(cache=True)
def rotvecs_between(q: np.ndarray, q_goal: np.ndarray) -> np.ndarray:
    """Rotation vectors (n, 3, body frame of ``q``) taking attitudes ``q`` to ``q_goal``
    (shortest way; rows of (n, 4) x y z w; ``q_goal`` may be one row for all)."""
    n = q.shape[0]
    out = np.empty((n, 3))
    conj = np.empty(4)
    e = np.empty(4)
    for i in range(n):
        g = q_goal[i] if q_goal.shape[0] == n else q_goal[0]
        rotvec_into(q[i], g, conj, e, out[i])
    return out


@njit(cache=True)
def matrix_to_quaternion_into(a: np.ndarray, q: np.ndarray) -> None:
    """Unit quaternion (x y z w, ``w >= 0``) of rotation matrix ``a`` into ``q``:
    Shepperd's method (the largest of trace and diagonal picks the stable formula)."""
    tr = a[0, 0] + a[1, 1] + a[2, 2]
    k = 3
    best = tr
    for d in range(3):
        if a[d, d] > best:
            best, k = a[d, d], d
    if k == 3:
        q[3] = 1.0 + tr
        q[0], q[1], q[2] = a[2, 1] - a[1, 2], a[0, 2] - a[2, 0], a[1, 0] - a[0, 1]
    else:
        j, m2 = (k + 1) % 3, (k + 2) % 3
        q[k] = 1.0 - tr + 2.0 * a[k, k]
        q[j] = a[j, k] + a[k, j]
        q[m2] = a[m2, k] + a[k, m2]
        q[3] = a[m2, j] - a[j, m2]
    norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    sign = -1.0 if q[3] < 0.0 else 1.0
    for c in range(4):
        q[c] = sign * q[c] / norm


@njit(cache=True)
def matrices_to_quaternions_into(m: np.ndarray, out: np.ndarray) -> None:
    """Unit quaternions (n, 4, x y z w, ``w >= 0``) of rotation matrices (n, 3, 3)
    into ``out`` (scipy's ``from_matrix(...).as_quat()`` to round-off, sign fixed)."""
    for i in range(m.shape[0]):
        matrix_to_quaternion_into(m[i], out[i])


@njit(cache=True)
def matrix_rotvecs(m: np.ndarray, out: np.ndarray) -> None:
    """Rotation vectors (n, 3) of rotation matrices (n, 3, 3) into ``out``: the
    quaternion of :func:`matrices_to_quaternions_into`, then :func:`log_into`
    (scipy's ``as_rotvec`` of ``from_matrix`` to round-off)."""
    q = np.empty(4)
    for i in range(m.shape[0]):
        matrix_to_quaternion_into(m[i], q)
        log_into(q, out[i])
