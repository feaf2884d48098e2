"""The fixed-order linear algebra of ``cobot_envs.geometry.linalg`` against numpy / scipy.

Values agree with numpy's BLAS / LAPACK to round-off; the order of every sum is checked
bitwise against a plain Python loop (left to right, from the first product).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cobot_envs.geometry.linalg import (
    det3,
    dot,
    inverse,
    matmul,
    matvec,
    min_norm_solve,
    nearest_rotation,
    solve,
    sym_eig3,
    vec_norm,
)
from cobot_envs.geometry.vectors import mat_vec, norm3


def _left_to_right(a: np.ndarray, b: np.ndarray) -> float:
    acc = float(a[0]) * float(b[0])
    for x, y in zip(a[1:], b[1:], strict=True):
        acc = acc + float(x) * float(y)
    return acc


@pytest.mark.parametrize("n", [1, 3, 4, 7, 31])
def test_dot_and_norm_sum_in_index_order(n: int) -> None:
    rng = np.random.default_rng(n)
    for _ in range(50):
        a, b = rng.normal(size=n) * 10.0 ** rng.integers(-8, 8, n), rng.normal(size=n)
        assert dot(a, b) == _left_to_right(a, b)
        assert vec_norm(a) == math.sqrt(_left_to_right(a, a))
    assert vec_norm(np.array([3.0, 4.0])) == 5.0


def test_products_match_numpy_and_the_compiled_kernels_bitwise() -> None:
    rng = np.random.default_rng(1)
    for _ in range(50):
        m, v = rng.normal(size=(3, 3)), rng.normal(size=3)
        out = np.empty(3)
        mat_vec(m, v, out)
        got = matvec(m, v)
        assert got.tobytes() == out.tobytes()  # the per-frame kernel's order
        assert got.tolist() == [_left_to_right(m[i], v) for i in range(3)]
        assert matvec(m.T, v).tolist() == [_left_to_right(m[:, i], v) for i in range(3)]
        assert norm3(v) == vec_norm(v)
        np.testing.assert_allclose(got, m @ v, rtol=1e-14, atol=1e-15)
        a, b = rng.normal(size=(4, 6)), rng.normal(size=(6, 2))
        ab = matmul(a, b)
        assert ab.shape == (4, 2)
        assert ab[2, 1] == _left_to_right(a[2], b[:, 1])
        np.testing.assert_allclose(ab, a @ b, rtol=1e-13, atol=1e-14)
        assert det3(m) == pytest.approx(np.linalg.det(m), rel=1e-12, abs=1e-14)


def test_solve_inverse_and_least_norm_match_lapack() -> None:
    rng = np.random.default_rng(2)
    for n in (1, 3, 6):
        a = rng.normal(size=(n, n)) + n * np.eye(n)
        b = rng.normal(size=(n, 2))
        np.testing.assert_allclose(solve(a, b), np.linalg.solve(a, b), rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(inverse(a), np.linalg.inv(a), rtol=1e-12, atol=1e-13)
    a = rng.normal(size=(6, 12))
    w = rng.normal(size=6)
    x = min_norm_solve(a, w)
    np.testing.assert_allclose(x, np.linalg.pinv(a) @ w, rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(a @ x, w, atol=1e-12)
    with pytest.raises(ValueError, match="singular"):
        inverse(np.array([[1.0, 2.0], [2.0, 4.0]]))
    # a zero pivot that row exchange removes is not singular
    np.testing.assert_allclose(inverse(np.array([[0.0, 1.0], [1.0, 0.0]])), [[0, 1], [1, 0]])


def test_symmetric_eigen_matches_eigh_and_keeps_diagonals_exact() -> None:
    rng = np.random.default_rng(3)
    for _ in range(100):
        q = Rotation.random(random_state=rng).as_matrix()
        a = q @ np.diag(rng.uniform(0.1, 2.0, 3)) @ q.T
        a = 0.5 * (a + a.T)
        vals, vecs = sym_eig3(a)
        want = np.linalg.eigvalsh(a)
        np.testing.assert_allclose(vals, want, rtol=1e-13)
        assert np.all(np.diff(vals) >= 0)
        assert np.linalg.det(vecs) == pytest.approx(1.0, abs=1e-13)
        np.testing.assert_allclose(vecs @ np.diag(vals) @ vecs.T, a, atol=1e-13)
    vals, vecs = sym_eig3(np.diag([3.0, 1.0, 1.0]))  # ties keep their order; no rotation
    assert vals.tolist() == [1.0, 1.0, 3.0]
    assert sorted(map(tuple, np.abs(vecs).tolist())) == [(0, 0, 1), (0, 1, 0), (1, 0, 0)]
    vals, vecs = sym_eig3(np.diag([0.5, 0.5, 2.0]))
    assert vals.tolist() == [0.5, 0.5, 2.0] and vecs.tolist() == np.eye(3).tolist()


def test_nearest_rotation_is_scipys_orthogonalisation() -> None:
    rng = np.random.default_rng(4)
    for scale in (1e-7, 1e-3):
        for _ in range(50):
            m = Rotation.random(random_state=rng).as_matrix() + rng.normal(0.0, scale, (3, 3))
            got = nearest_rotation(m)
            u, _, vt = np.linalg.svd(m)
            np.testing.assert_allclose(got, u @ vt, atol=1e-14)
            np.testing.assert_allclose(got @ got.T, np.eye(3), atol=2e-15)
    r = Rotation.random(random_state=rng).as_matrix()
    np.testing.assert_allclose(nearest_rotation(r), r, atol=1e-15)
    with pytest.raises(ValueError, match="positive determinant"):
        nearest_rotation(np.diag([1.0, 1.0, -1.0]))
