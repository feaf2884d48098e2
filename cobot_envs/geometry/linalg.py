"""Small dense linear algebra in a fixed order, without BLAS or LAPACK (numba ``njit``).

numpy's ``@``, ``np.dot``, a vector's ``np.linalg.norm`` (``x.dot(x)``), ``inv``, ``solve``,
``pinv`` and ``eigh`` call OpenBLAS / LAPACK, whose kernel is picked by the CPU (or
``OPENBLAS_CORETYPE``) and whose sums may be split by thread count: the same ``3x3 @ 3``
rounds differently on another machine, and a rollout drifts. The simulator, the tasks and
the scripted policies take their products from here instead. Every sum is written once,
in :func:`dot`: ``sum_k a[k] b[k]``, starting from the ``k = 0`` product and adding in
index order, one accumulator; plain IEEE arithmetic (no ``fastmath``: no reassociation
and no fused multiply-add), so the bits are those of the inputs on every x86-64 CPU.
The compiled per-frame kernels (:func:`cobot_envs.geometry.vectors.mat_vec`,
:func:`~cobot_envs.geometry.vectors.norm3`) sum in the same order.

``tests/test_linalg.py`` checks each form against numpy; ``tests/test_blas_kernels.py``
checks that the golden rollouts keep their digests under other BLAS kernels.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Largest number of cyclic Jacobi sweeps of :func:`sym_eig3` (it needs 4-6 in float64).
JACOBI_SWEEPS = 50


@njit(cache=True)
def dot(a: np.ndarray, b: np.ndarray) -> float:
    """``sum_k a[k] b[k]`` of two vectors of one length, added in index order."""
    acc = a[0] * b[0]
    for k in range(1, a.shape[0]):
        acc += a[k] * b[k]
    return acc


@njit(cache=True)
def vec_norm(a: np.ndarray) -> float:
    """Euclidean norm of a vector: ``sqrt(dot(a, a))``."""
    return math.sqrt(dot(a, a))


@njit(cache=True)
def matvec(m: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``m @ v`` for a matrix (r, c) and a vector (c,): row ``i`` is ``dot(m[i], v)``."""
    out = np.empty(m.shape[0])
    for i in range(m.shape[0]):
        out[i] = dot(m[i], v)
    return out


@njit(cache=True)
def matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b`` for matrices (r, k) and (k, c): entry ``(i, j)`` is ``dot(a[i], b[:, j])``."""
    out = np.empty((a.shape[0], b.shape[1]))
    for i in range(a.shape[0]):
        for j in range(b.shape[1]):
            out[i, j] = dot(a[i], b[:, j])
    return out


@njit(cache=True)
def solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``x`` with ``a @ x = b`` for a square, invertible ``a`` (n, n) and ``b`` (n, m):
    Gaussian elimination with partial pivoting (the first largest pivot of each column),
    then back substitution. Raises ValueError for a singular ``a``."""
    n, m = a.shape[0], b.shape[1]
    lu = a.astype(np.float64)
    x = b.astype(np.float64)
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(lu[r, c]) > abs(lu[p, c]):
                p = r
        if lu[p, c] == 0.0:
            raise ValueError("solve: the matrix is singular")
        if p != c:
            for k in range(n):
                lu[c, k], lu[p, k] = lu[p, k], lu[c, k]
            for k in range(m):
                x[c, k], x[p, k] = x[p, k], x[c, k]
        for r in range(c + 1, n):
            f = lu[r, c] / lu[c, c]
            for k in range(c, n):
                lu[r, k] -= f * lu[c, k]
            for k in range(m):
                x[r, k] -= f * x[c, k]
    for c in range(n - 1, -1, -1):
        for k in range(m):
            acc = x[c, k]
            for j in range(c + 1, n):
                acc -= lu[c, j] * x[j, k]
            x[c, k] = acc / lu[c, c]
    return x


@njit(cache=True)
def inverse(a: np.ndarray) -> np.ndarray:
    """``a^-1`` of a square, invertible matrix: :func:`solve` of the identity."""
    return solve(a, np.eye(a.shape[0]))


@njit(cache=True)
def min_norm_solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The least-norm ``x`` (n,) with ``a @ x = b`` for ``a`` (m, n) of full row rank:
    ``a^T (a a^T)^-1 b`` (what ``pinv(a) @ b`` gives, to round-off)."""
    rhs = np.empty((b.shape[0], 1))
    rhs[:, 0] = b
    y = solve(matmul(a, a.T), rhs)[:, 0]
    return matvec(a.T, y)


@njit(cache=True)
def det3(m: np.ndarray) -> float:
    """Determinant of a 3x3 matrix (expansion along the first row)."""
    return (m[0, 0] * (m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1])
            - m[0, 1] * (m[1, 0] * m[2, 2] - m[1, 2] * m[2, 0])
            + m[0, 2] * (m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0]))


@njit(cache=True)
def sym_eig3(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (ascending) and eigenvectors (columns, a rotation: determinant +1) of a
    symmetric 3x3 matrix, by cyclic Jacobi rotations over the pairs (0, 1), (0, 2), (1, 2)
    until the off-diagonal part vanishes (``np.linalg.eigh`` to round-off). A diagonal
    matrix keeps its diagonal and the identity (columns then sorted)."""
    s = a.astype(np.float64)
    v = np.eye(3)
    for _ in range(JACOBI_SWEEPS):
        off = abs(s[0, 1]) + abs(s[0, 2]) + abs(s[1, 2])
        if off == 0.0:
            break
        for p in range(2):
            for q in range(p + 1, 3):
                apq = s[p, q]
                if apq == 0.0:
                    continue
                g = 100.0 * abs(apq)
                if abs(s[p, p]) + g == abs(s[p, p]) and abs(s[q, q]) + g == abs(s[q, q]):
                    s[p, q] = s[q, p] = 0.0  # below the diagonal's last bit
                    continue
                theta = (s[q, q] - s[p, p]) / (2.0 * apq)
                t = 1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
                c = 1.0 / math.sqrt(t * t + 1.0)
                sn = t * c
                for k in range(3):  # s <- J^T s J, then v <- v J
                    skp, skq = s[k, p], s[k, q]
                    s[k, p], s[k, q] = c * skp - sn * skq, sn * skp + c * skq
                for k in range(3):
                    spk, sqk = s[p, k], s[q, k]
                    s[p, k], s[q, k] = c * spk - sn * sqk, sn * spk + c * sqk
                s[p, q] = s[q, p] = 0.0
                for k in range(3):
                    vkp, vkq = v[k, p], v[k, q]
                    v[k, p], v[k, q] = c * vkp - sn * vkq, sn * vkp + c * vkq
    vals = np.array([s[0, 0], s[1, 1], s[2, 2]])
    order = np.argsort(vals, kind="mergesort")
    vecs = np.empty((3, 3))
    for j in range(3):
        for k in range(3):
            vecs[k, j] = v[k, order[j]]
    if det3(vecs) < 0.0:
        for k in range(3):
            vecs[k, 0] = -vecs[k, 0]
    return vals[order], vecs


#: Largest number of Newton steps of :func:`nearest_rotation` (a matrix 1e-7 from a
#: rotation, as one rebuilt from float32 observations, needs 2-3).
POLAR_STEPS = 30


@njit(cache=True)
def nearest_rotation(m: np.ndarray) -> np.ndarray:
    """The rotation nearest to a 3x3 matrix of positive determinant (its polar factor,
    ``U V^T`` of its SVD, what scipy's ``Rotation.from_matrix`` orthogonalises to): Newton's
    iteration ``X <- (X + X^-T) / 2`` (``X^-T`` = cofactors / determinant) until a step
    changes no entry by more than 1e-15 (or :data:`POLAR_STEPS` steps)."""
    x = m.astype(np.float64)
    nxt = np.empty((3, 3))
    for _ in range(POLAR_STEPS):
        d = det3(x)
        if not d > 0.0:
            raise ValueError("nearest_rotation: the matrix has no positive determinant")
        for r in range(3):
            r1, r2 = (r + 1) % 3, (r + 2) % 3
            for c in range(3):
                c1, c2 = (c + 1) % 3, (c + 2) % 3
                cof = x[r1, c1] * x[r2, c2] - x[r1, c2] * x[r2, c1]
                nxt[r, c] = 0.5 * (x[r, c] + cof / d)
        step = 0.0
        for r in range(3):
            for c in range(3):
                step = max(step, abs(nxt[r, c] - x[r, c]))
                x[r, c] = nxt[r, c]
        if step <= 1e-15:
            break
    return x
