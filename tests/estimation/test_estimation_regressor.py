"""Regressor, Euler kinematics and parameter conversions (eq. 12-24)."""

from __future__ import annotations

import numpy as np

from agents.estimation.estimator import EstimatorConfig, estimate_inertial_parameters
from agents.estimation.euler import (
    body_rates_zyx,
    quaternion_to_euler_zyx,
    rotation_to_euler_zyx,
    rotation_zyx,
)
from agents.estimation.params import InertialParams, parallel_axis
from agents.estimation.regressor import regressor, stack_regressor, stack_wrench
from agents.estimation.synthetic import newton_euler_wrench, synthetic_data

PERIOD = 20.0  # the conftest trajectories


def test_rotation_matches_elementary_rotations() -> None:
    phi, theta, psi = 0.3, -0.4, 1.1

    def rx(a: float) -> np.ndarray:
        return np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])

    def ry(a: float) -> np.ndarray:
        return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])

    def rz(a: float) -> np.ndarray:
        return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])

    r = rotation_zyx(np.array([phi, theta, psi]))
    np.testing.assert_allclose(r, rz(psi) @ ry(theta) @ rx(phi), atol=1e-15)
    np.testing.assert_allclose(rotation_to_euler_zyx(r), [phi, theta, psi], atol=1e-14)


def test_quaternion_to_euler_roundtrip() -> None:
    # Quaternion (xyzw) of a rotation by 0.7 rad about z then the Euler angles.
    q = np.array([0.0, 0.0, np.sin(0.35), np.cos(0.35)])
    np.testing.assert_allclose(quaternion_to_euler_zyx(q), [0.0, 0.0, 0.7], atol=1e-14)


def test_body_rates_match_finite_differences_of_rotation(trajectory) -> None:  # noqa: ANN001
    h = 1e-5
    t = np.array([3.0 - h, 3.0, 3.0 + h, 7.3 - h, 7.3, 7.3 + h])
    x, xd, xdd = trajectory.evaluate(t)
    r = rotation_zyx(x[:, 3:6])
    w, wd = body_rates_zyx(x[:, 3:6], xd[:, 3:6], xdd[:, 3:6])
    for k in (1, 4):
        s = r[k].T @ (r[k + 1] - r[k - 1]) / (2 * h)  # = S(omega)
        np.testing.assert_allclose([s[2, 1], s[0, 2], s[1, 0]], w[k], atol=1e-9)
        np.testing.assert_allclose((w[k + 1] - w[k - 1]) / (2 * h), wd[k], atol=1e-8)


def test_regressor_times_pi_is_newton_euler_wrench(trajectory, load) -> None:  # noqa: ANN001
    t = np.linspace(0.0, PERIOD, 37)
    kin = trajectory.evaluate(t)
    tau = newton_euler_wrench(load, *kin)
    np.testing.assert_allclose(regressor(*kin) @ load.pi, tau, rtol=0, atol=1e-13)
    np.testing.assert_allclose(stack_regressor(*kin) @ load.pi, stack_wrench(tau), atol=1e-13)
    # First column is the body-frame acceleration R^T p_ddot (not a velocity).
    r = rotation_zyx(kin[0][:, 3:6])
    np.testing.assert_allclose(regressor(*kin)[:, 0:3, 0],
                               np.einsum("nji,nj->ni", r, kin[2][:, 0:3]), atol=1e-15)


def test_parallel_axis_and_pi_roundtrip(load) -> None:  # noqa: ANN001
    p = load.com_offset
    j_c = parallel_axis(load.inertia_com, load.mass, p)
    # Direct sum over a point mass check: J_c - J_s = m [(p.p) I - p p^T].
    np.testing.assert_allclose(j_c - load.inertia_com,
                               load.mass * (p @ p * np.eye(3) - np.outer(p, p)), atol=1e-15)
    back = InertialParams.from_pi(load.pi)
    assert abs(back.mass - load.mass) < 1e-14
    np.testing.assert_allclose(back.com_offset, load.com_offset, atol=1e-15)
    np.testing.assert_allclose(back.inertia_com, load.inertia_com, atol=1e-14)
    assert load.pi[5] == load.inertia_body[0, 1]  # Jxy is the tensor entry


def test_exact_synthetic_recovery_to_1e8(trajectory, load) -> None:  # noqa: ANN001
    data = synthetic_data(trajectory, load, cycles=2, sample_hz=25.0)
    res = estimate_inertial_parameters(data.t, data.pose, data.wrench, PERIOD,
                                       EstimatorConfig(n_ref=3, n_end=6), truth=load)
    assert res.pi_hat is not None and res.params is not None
    rel = np.abs(res.pi_hat - load.pi) / np.abs(load.pi)
    assert float(np.max(rel)) < 1e-8
    assert res.errors is not None and res.errors["inertia_pct"] < 1e-6
    assert res.physical and res.identifiable
    assert res.residual_norm < 1e-9
