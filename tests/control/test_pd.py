"""Feedback linearisation and PD of eq. 8-9 (agents.control.pd)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from agents.control.pd import feedback_linearised_force, pd_acceleration


def test_pd_is_eq9_with_feedforward_inside_the_speed_limit() -> None:
    x, v = np.array([0.1, -0.2, 0.05]), np.array([0.01, 0.0, -0.02])
    xd, vd, ad = np.array([0.0, 0.0, 0.1]), np.array([0.02, 0.01, 0.0]), np.array([0.1, 0, 0])
    p = pd_acceleration(x, v, xd, vd, ad, k_x=1.44, k_v=2.4, speed_limit=0.5)
    assert np.allclose(p, ad - 1.44 * (x - xd) - 2.4 * (v - vd), atol=1e-15)


def test_speed_limit_clamps_the_velocity_demand_along_the_error() -> None:
    x = np.array([5.0, 0.0, 0.0])
    p = pd_acceleration(x, np.zeros(3), np.zeros(3), np.zeros(3), k_x=1.44, k_v=2.4,
                        speed_limit=0.5)
    assert np.allclose(p, [-2.4 * 0.5, 0.0, 0.0])
    # moving at the limit towards the goal: no acceleration demanded
    p = pd_acceleration(x, [-0.5, 0, 0], np.zeros(3), np.zeros(3), k_x=1.44, k_v=2.4,
                        speed_limit=0.5)
    assert np.allclose(p, 0.0, atol=1e-15)


def test_feedback_linearisation_gives_the_commanded_inertial_acceleration() -> None:
    for q in Rotation.random(5, random_state=1).as_quat():
        p = np.array([0.3, -1.0, 0.7])
        f = feedback_linearised_force(6.0, q, p)
        assert Rotation.from_quat(q).apply(f) / 6.0 == pytest.approx(p, abs=1e-14)
