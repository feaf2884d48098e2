"""cobot_envs.geometry: every form (float, numpy, compiled) against scipy's Rotation.

The references here are independent of the package: scipy's ``Rotation`` (scalar-last
quaternions, like the package), a literal numerical derivative of ``exp`` and
``np.cross``. The forms of one formula must also agree with each other bitwise, since
the rollouts' digests depend on which one runs.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cobot_envs import geometry as g

SEEDS = range(5)


def _quats(rng: np.random.Generator, n: int) -> np.ndarray:
    q = Rotation.random(n, random_state=rng).as_quat()
    q[q[:, 3] < 0] *= -1.0
    return q


@pytest.mark.parametrize("seed", SEEDS)
def test_product_forms_equal_scipy_and_each_other(seed: int) -> None:
    rng = np.random.default_rng(seed)
    a, b = _quats(rng, 20), _quats(rng, 20)
    want = (Rotation.from_quat(a) * Rotation.from_quat(b)).as_quat()
    rows = g.quat_multiply_rows(a, b)
    assert np.allclose(np.abs(np.sum(rows * want, axis=1)), 1.0, atol=1e-12)  # same rotation
    compiled = np.empty(4)
    for i in range(20):
        single = g.quat_multiply(a[i], b[i])
        floats = g.quat_product(a[i].tolist(), b[i].tolist())
        g.hamilton_into(a[i], b[i], compiled)
        # the batched einsum sums the same products in another order: equal to rounding
        np.testing.assert_allclose(rows[i], single, rtol=0, atol=4e-16)
        assert np.array_equal(single, np.array(floats))
        assert np.array_equal(single, compiled)
    # the scalar-last sign: the product of two rotations about z adds the angles
    qz = Rotation.from_rotvec([0.0, 0.0, 0.3]).as_quat()
    assert np.allclose(g.quat_multiply(qz, qz), Rotation.from_rotvec([0.0, 0.0, 0.6]).as_quat())


@pytest.mark.parametrize("seed", SEEDS)
def test_matrix_forms_equal_scipy_and_each_other(seed: int) -> None:
    rng = np.random.default_rng(seed)
    q = _quats(rng, 30)
    want = Rotation.from_quat(q).as_matrix()
    batched = g.quat_to_matrices(q)
    assert batched.flags.c_contiguous and batched.shape == (30, 3, 3)
    assert np.allclose(batched, want, atol=1e-14)
    out = np.empty((3, 3))
    for i in range(30):
        g.quat_matrix_into(q[i], out)
        assert np.array_equal(g.quat_to_matrix(q[i]), batched[i])
        assert np.array_equal(out, batched[i])
        v = rng.normal(size=3)
        assert np.allclose(g.rotate(q[i].tolist(), v.tolist()), want[i] @ v, atol=1e-14)
        assert np.allclose(g.rotate_inverse(q[i].tolist(), v.tolist()), want[i].T @ v, atol=1e-14)


@pytest.mark.parametrize("seed", SEEDS)
def test_matrix_to_quaternion_forms_equal_scipy(seed: int) -> None:
    rng = np.random.default_rng(seed)
    q = _quats(rng, 30)
    # near 180 deg about each axis: the branches of Shepperd's method
    q[:3] = Rotation.from_rotvec(np.eye(3) * (np.pi - 1e-3)).as_quat()
    q[q[:, 3] < 0] *= -1.0
    m = Rotation.from_quat(q).as_matrix()
    out = np.empty((30, 4))
    g.matrices_to_quaternions_into(m, out)
    assert np.allclose(out, q, atol=1e-12)
    assert np.all(out[:, 3] >= 0.0)
    for i in range(30):
        assert np.allclose(g.matrix_to_quaternion_floats(m[i]), q[i], atol=1e-12)
        assert np.array_equal(g.matrix_to_quaternion(m[i]), out[i])
    rv = np.empty((30, 3))
    g.matrix_rotvecs(m, rv)
    assert np.allclose(rv, Rotation.from_matrix(m).as_rotvec(), atol=1e-10)


@pytest.mark.parametrize("seed", SEEDS)
def test_rotvecs_and_exponential_equal_scipy(seed: int) -> None:
    rng = np.random.default_rng(seed)
    q, goal = _quats(rng, 25), _quats(rng, 25)
    want = (Rotation.from_quat(q).inv() * Rotation.from_quat(goal)).as_rotvec()
    got = g.rotvecs_between(q, goal)
    assert np.allclose(got, want, atol=1e-10)
    for i in range(25):
        assert g.attitude_error(q[i], goal[i]) == pytest.approx(np.linalg.norm(want[i]), abs=1e-12)
    v = rng.uniform(-1.5, 1.5, size=(25, 3))
    want_q = Rotation.from_rotvec(v).as_quat()  # |v| < pi here: w > 0, no sign to fix
    assert np.all(np.linalg.norm(v, axis=1) < np.pi)
    assert np.allclose(g.quat_from_rotvec(v), want_q, atol=1e-12)
    assert np.array_equal(g.quat_from_rotvec(np.zeros(3)), [[0.0, 0.0, 0.0, 1.0]])
    log = np.empty(3)
    e = g.quat_from_rotvec(0.5 * v[0] / np.linalg.norm(v[0]))[0]
    g.log_into(e, log)
    assert np.allclose(log, 0.5 * v[0] / np.linalg.norm(v[0]), atol=1e-14)


@pytest.mark.parametrize("seed", SEEDS)
def test_quat_rate_is_the_derivative_of_the_body_rotation(seed: int) -> None:
    rng = np.random.default_rng(seed)
    q, w = _quats(rng, 1)[0], rng.normal(size=3)
    h = 1e-6
    ahead = (Rotation.from_quat(q) * Rotation.from_rotvec(w * h)).as_quat()
    behind = (Rotation.from_quat(q) * Rotation.from_rotvec(-w * h)).as_quat()
    assert np.allclose(g.quat_rate(q, w), (ahead - behind) / (2 * h), atol=1e-8)
    # the element-wise rate is the product with [w, 0], written without its zero terms
    assert np.allclose(g.quat_rate(q, w), 0.5 * g.quat_multiply(q, [*w, 0.0]), atol=1e-15)


def test_error_quaternion_is_conjugate_product_bitwise() -> None:
    rng = np.random.default_rng(7)
    q, qd = _quats(rng, 2)
    e = g.error_quaternion(q.tolist(), qd.tolist())
    assert np.array_equal(e, g.quat_multiply(g.quat_conjugate(qd), q))
    want = (Rotation.from_quat(qd).inv() * Rotation.from_quat(q)).as_quat()
    assert abs(abs(float(np.dot(e, want))) - 1.0) < 1e-12


@pytest.mark.parametrize("seed", SEEDS)
def test_transforms_compose_and_invert(seed: int) -> None:
    rng = np.random.default_rng(seed)
    pa, pb_ = rng.normal(size=3), rng.normal(size=3)
    qa, qb = _quats(rng, 2)
    p, q = g.compose(pa, qa, pb_, qb)
    assert np.allclose(p, pa + Rotation.from_quat(qa).apply(pb_), atol=1e-14)
    pi, qi = g.invert(p, q)
    p0, q0 = g.compose(p, q, pi, qi)
    assert np.allclose(p0, 0.0, atol=1e-14)
    assert np.allclose(np.abs(q0), [0.0, 0.0, 0.0, 1.0], atol=1e-14)


def test_vectors_against_numpy() -> None:
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(10, 3)), rng.normal(size=(10, 3))
    assert np.array_equal(g.cross(a, b), np.cross(a, b))
    out = np.empty(3)
    g.cross_into(a[0], b[0], out)
    assert np.array_equal(out, np.cross(a[0], b[0]))
    assert g.norm3(a[0]) == pytest.approx(np.linalg.norm(a[0]), rel=1e-15)
    assert g.dist3(a[0], b[0]) == pytest.approx(np.linalg.norm(a[0] - b[0]), rel=1e-15)
    m = rng.normal(size=(3, 3))
    g.mat_vec(m, a[1], out)
    assert np.allclose(out, m @ a[1], atol=1e-15)
    frames = np.empty((10, 3, 3))
    g.frames_from_columns(a, b, frames)
    assert np.array_equal(frames[:, :, 2], np.cross(a, b))
    assert np.array_equal(frames[:, :, 0], a) and np.array_equal(frames[:, :, 1], b)


def test_pair_and_wall_geometry_against_brute_force() -> None:
    rng = np.random.default_rng(4)
    pos = rng.normal(size=(5, 3))
    rel, dist = g.pair_geometry(pos)
    assert np.allclose(rel, pos[None, :, :] - pos[:, None, :])
    want = np.linalg.norm(pos[None] - pos[:, None], axis=-1)
    np.fill_diagonal(want, np.inf)
    assert np.allclose(dist, want)
    center, half = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]]), np.array([[1.0, 1.0, 1.0]] * 2)
    pts = np.array([[0.0, 0.0, 2.5], [0.5, 0.0, 0.0], [1.8, 0.0, 0.0]])
    vec, d = g.wall_nearest(pts, center, half, center - half, center + half)
    assert np.allclose(d, [1.5, -0.5, 0.2])
    assert np.allclose(vec, [[0.0, 0.0, -1.5], [0.0, 0.0, 0.0], [0.2, 0.0, 0.0]])


def test_body_frames_against_scipy() -> None:
    rng = np.random.default_rng(5)
    q_com = _quats(rng, 3)
    arm, turn = rng.normal(size=(3, 3)), _quats(rng, 3)
    raw = np.concatenate([rng.normal(size=(3, 3)), 2.0 * q_com, rng.normal(size=(3, 6))], axis=1)
    moved = np.array([True, False, True])
    pos, quat, rot, vel, rate, bad = g.body_frames(raw, arm, turn, moved)
    assert bad == -1
    for i in range(3):
        r_com = Rotation.from_quat(q_com[i])
        r_body = r_com * Rotation.from_quat(turn[i]) if moved[i] else r_com
        p = raw[i, :3] + (r_com.apply(arm[i]) if moved[i] else 0.0)
        assert np.allclose(pos[i], p, atol=1e-14)
        assert np.allclose(rot[i], r_body.as_matrix(), atol=1e-14)
        assert quat[i, 3] >= 0.0
        w = raw[i, 10:13]
        assert np.allclose(vel[i], raw[i, 7:10] + np.cross(w, p - raw[i, :3]), atol=1e-14)
        assert np.allclose(rate[i], r_body.as_matrix().T @ w, atol=1e-14)
    raw[1, 8] = np.nan
    assert g.body_frames(raw, arm, turn, moved)[5] == 1
