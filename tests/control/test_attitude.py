"""SO(3) attitude law of eq. 10 (agents.control.attitude)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from agents.control.attitude import attitude_error, attitude_error_matrix, so3_moment
from cobot_envs.geometry import error_quaternion, matrix_to_quaternion_floats, rotate
from cobot_envs.geometry import quat_product as quat_multiply
from cobot_envs.robots.cobot import CobotModel, skew
from cobot_envs.robots.laws import attitude_angle

RNG = np.random.default_rng(7)
QUATS = Rotation.random(20, random_state=3).as_quat()


def test_quaternion_helpers_match_scipy() -> None:
    for a, b in zip(QUATS[:10], QUATS[10:], strict=True):
        ab = quat_multiply(a, b)
        ref = (Rotation.from_quat(a) * Rotation.from_quat(b)).as_quat()
        assert np.allclose(ab, ref) or np.allclose(ab, -ref)
        v = RNG.normal(size=3)
        assert np.allclose(rotate(a, v), Rotation.from_quat(a).apply(v), atol=1e-14)
        re = Rotation.from_quat(b).as_matrix().T @ Rotation.from_quat(a).as_matrix()
        assert np.allclose(Rotation.from_quat(error_quaternion(a, b)).as_matrix(), re, atol=1e-13)
        q = matrix_to_quaternion_floats(Rotation.from_quat(a).as_matrix())
        assert q[3] >= 0 and np.allclose(Rotation.from_quat(q).as_matrix(),
                                         Rotation.from_quat(a).as_matrix(), atol=1e-13)
    # Shepperd branches: rotations of ~180 deg about each axis
    for axis in np.eye(3):
        rot = Rotation.from_rotvec(axis * 3.1).as_matrix()
        assert np.allclose(Rotation.from_quat(matrix_to_quaternion_floats(rot)).as_matrix(), rot, atol=1e-12)


def test_error_equals_paper_matrix_formula_and_grows_as_sin_half_angle() -> None:
    for a, b in zip(QUATS[:10], QUATS[10:], strict=True):
        r, rd = Rotation.from_quat(a).as_matrix(), Rotation.from_quat(b).as_matrix()
        e_q = attitude_error(a, b)
        assert np.allclose(e_q, attitude_error_matrix(r, rd), atol=1e-12)
        theta = attitude_angle(a, b)
        assert np.linalg.norm(e_q) == pytest.approx(math.sin(theta / 2), abs=1e-12)
    # 170 deg: still 99.6 % of the largest error (the plain vee error would give sin(170) = 0.17)
    q170 = Rotation.from_rotvec([0, 0, math.radians(170)]).as_quat()
    assert np.linalg.norm(attitude_error(q170, (0, 0, 0, 1))) == pytest.approx(
        math.sin(math.radians(85)), abs=1e-12)
    with pytest.raises(ValueError, match="180"):
        attitude_error_matrix(np.diag([1.0, -1.0, -1.0]), np.eye(3))


def _closed_loop_check(exact: bool) -> float:
    """Max deviation of the closed-loop d/dt e_w from -k_R e_R - k_w e_w."""
    model = CobotModel()
    j = model.inertia_matrix
    k_r, k_w = 18.0, 6.0
    worst = 0.0
    for i in range(10):
        q, q_d = QUATS[i], QUATS[i + 10]
        w, w_d, al_d = RNG.normal(size=3), RNG.normal(size=3), RNG.normal(size=3)
        if not exact:
            r_e_t = (Rotation.from_quat(q).as_matrix().T @ Rotation.from_quat(q_d).as_matrix())
            w = r_e_t @ w_d  # e_w = 0: the paper's printed form is then exact too
        m, e_r, e_w = so3_moment(q, w, q_d, w_d, al_d, j, k_r, k_w, exact_cancellation=exact)
        r_e_t = Rotation.from_quat(q).as_matrix().T @ Rotation.from_quat(q_d).as_matrix()
        w_dot = np.linalg.solve(j, m - np.cross(w, j @ w))
        # d/dt (R^T R_d w_d) = -S(w) R^T R_d w_d + R^T R_d wdot_d   (R_d' = R_d S(w_d))
        e_w_dot = w_dot + skew(w) @ r_e_t @ w_d - r_e_t @ al_d
        worst = max(worst, float(np.max(np.abs(e_w_dot - (-k_r * e_r - k_w * e_w)))))
    return worst


def test_lee_feedforward_gives_exact_error_dynamics() -> None:
    assert _closed_loop_check(exact=True) < 1e-12
    assert _closed_loop_check(exact=False) < 1e-12


def test_rate_limit_bounds_the_rate_demand_only_far_from_the_goal() -> None:
    j = CobotModel().inertia_matrix
    q = Rotation.from_rotvec([0, 0, math.radians(170)]).as_quat()
    m_free, _, _ = so3_moment(q, np.zeros(3), (0, 0, 0, 1), np.zeros(3), np.zeros(3), j, 18, 6)
    m_lim, e_r, _ = so3_moment(q, np.zeros(3), (0, 0, 0, 1), np.zeros(3), np.zeros(3), j, 18, 6,
                               rate_limit=0.5)
    # at rest the moment is J k_w * rate demand: clamped to 0.5 rad/s, restoring (opposes e_R)
    assert np.linalg.norm(np.linalg.solve(j, m_lim)) == pytest.approx(6 * 0.5, rel=1e-12)
    assert float(m_lim @ e_r) < 0 and float(m_free @ e_r) < 0
    q_small = Rotation.from_rotvec([0.01, 0, 0]).as_quat()
    a = so3_moment(q_small, np.zeros(3), (0, 0, 0, 1), np.zeros(3), np.zeros(3), j, 18, 6)[0]
    b = so3_moment(q_small, np.zeros(3), (0, 0, 0, 1), np.zeros(3), np.zeros(3), j, 18, 6,
                   rate_limit=0.5)[0]
    assert np.array_equal(a, b)
