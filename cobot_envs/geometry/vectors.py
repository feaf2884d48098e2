"""3-vectors and 3x3 matrices: norms, products, pairwise and wall distances.

Compiled forms (numba ``njit``, plain IEEE arithmetic) for the per-frame
geometry of the environments' hot path, and :func:`cross`, the numpy form of
the cross product with the same arithmetic as :func:`cross_into`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_ROLL1, _ROLL2 = np.array([1, 2, 0]), np.array([2, 0, 1])


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` of 3-vectors (last axis, broadcasting), same arithmetic
    (``a1 b2 - a2 b1`` ...), a fraction of its overhead."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return (np.take(a, _ROLL1, axis=-1) * np.take(b, _ROLL2, axis=-1)
            - np.take(a, _ROLL2, axis=-1) * np.take(b, _ROLL1, axis=-1))


def skew(v: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrices S(v) of eq. 7 (``S(a) b = a x b``) of 3-vectors ``v``
    (shape ``(..., 3)`` -> ``(..., 3, 3)``)."""
    v = np.asarray(v, dtype=float)
    s = np.zeros(v.shape[:-1] + (3, 3))
    s[..., 0, 1], s[..., 0, 2] = -v[..., 2], v[..., 1]
    s[..., 1, 0], s[..., 1, 2] = v[..., 2], -v[..., 0]
    s[..., 2, 0], s[..., 2, 1] = -v[..., 1], v[..., 0]
    return s


@njit(cache=True)
def norm3(a: np.ndarray) -> float:
    """Norm of a 3-vector (a compiled call: cheaper than numpy's or ``math.hypot`` on an
    array)."""
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


@njit(cache=True)
def dist3(a: np.ndarray, b: np.ndarray) -> float:
    """Distance between two 3-vectors (compiled, like :func:`norm3`)."""
    dx, dy, dz = a[0] - b[0], a[1] - b[1], a[2] - b[2]
    return math.sqrt(dx * dx + dy * dy + dz * dz)


@njit(cache=True)
def mat_vec(m: np.ndarray, v: np.ndarray, out: np.ndarray) -> None:
    """``out = m v`` for a 3x3 matrix (row by row, in column order)."""
    for r in range(3):
        out[r] = m[r, 0] * v[0] + m[r, 1] * v[1] + m[r, 2] * v[2]


@njit(cache=True)
def cross_into(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """``out = a x b`` of 3-vectors (the arithmetic of :func:`cross`)."""
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True)
def frame_from_columns_into(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """The rotation matrix (3, 3) with columns ``a``, ``b`` and ``a x b`` into ``out``."""
    for r in range(3):
        out[r, 0] = a[r]
        out[r, 1] = b[r]
    cross_into(a, b, out[:, 2])


@njit(cache=True)
def frames_from_columns(c1: np.ndarray, c2: np.ndarray, out: np.ndarray) -> None:
    """Rotation matrices (n, 3, 3) into ``out`` with columns ``c1``, ``c2`` and
    ``c1 x c2`` (the arithmetic of :func:`cross`)."""
    for i in range(c1.shape[0]):
        frame_from_columns_into(c1[i], c2[i], out[i])


def pair_geometry(pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Relative positions ``rel[i, j] = p_j - p_i`` (n, n, 3) and centre distances (n, n),
    inf on the diagonal (:func:`pair_geometry_into` into new arrays)."""
    n = pos.shape[0]
    rel, dist = np.zeros((n, n, 3)), np.empty((n, n))
    pair_geometry_into(pos, rel, dist)
    return rel, dist


@njit(cache=True)
def pair_geometry_into(pos: np.ndarray, rel: np.ndarray, dist: np.ndarray) -> None:
    """:func:`pair_geometry` into ``rel`` (zeroed) and ``dist``."""
    n = pos.shape[0]
    for i in range(n):
        dist[i, i] = np.inf
        for j in range(i + 1, n):
            dx, dy, dz = pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1], pos[j, 2] - pos[i, 2]
            rel[i, j, 0], rel[i, j, 1], rel[i, j, 2] = dx, dy, dz
            rel[j, i, 0], rel[j, i, 1], rel[j, i, 2] = -dx, -dy, -dz
            d = math.sqrt(dx * dx + dy * dy + dz * dz)
            dist[i, j] = d
            dist[j, i] = d


def wall_nearest(points: np.ndarray, center: np.ndarray, half: np.ndarray, lo: np.ndarray,
                 hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each point: the vector to the nearest point of the nearest wall box (centres
    ``center``, half extents ``half``, corners ``lo = center - half``, ``hi``) and the
    signed distance to that box (< 0 inside) (:func:`wall_nearest_into`, new arrays)."""
    n = points.shape[0]
    vec, out = np.empty((n, 3)), np.empty(n)
    wall_nearest_into(points, center, half, lo, hi, vec, out)
    return vec, out


@njit(cache=True)
def wall_nearest_into(points: np.ndarray, center: np.ndarray, half: np.ndarray,
                      lo: np.ndarray, hi: np.ndarray, vec: np.ndarray, out: np.ndarray) -> None:
    """:func:`wall_nearest` into ``vec`` (n, 3) and ``out`` (n)."""
    n, m = points.shape[0], lo.shape[0]
    for i in range(n):
        best, kbest = np.inf, 0
        for k in range(m):
            outside, inside = 0.0, -np.inf
            for a in range(3):
                q = abs(points[i, a] - center[k, a]) - half[k, a]
                if q > 0.0:
                    outside += q * q
                if q > inside:
                    inside = q
            d = math.sqrt(outside) + min(inside, 0.0)
            if d < best:
                best, kbest = d, k
        out[i] = best
        for a in range(3):
            vec[i, a] = min(max(points[i, a], lo[kbest, a]), hi[kbest, a]) - points[i, a]
