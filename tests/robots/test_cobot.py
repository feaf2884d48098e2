"""CobotModel: Table 2 geometry, eq. 1-3 actuation, eq. 5 capability radii, validation."""

import math

import numpy as np
import pytest
from scipy.optimize import linprog

from cobot_envs.robots.cobot import CobotModel, PropellerParams


def _radial_extent(a: np.ndarray, direction: np.ndarray, force: bool) -> float:
    """Independent LP: largest t with A u = t [d; 0] (or [0; d]), |u_i| <= 1."""
    rows = slice(0, 3) if force else slice(3, 6)
    other = slice(3, 6) if force else slice(0, 3)
    # variables: u (6), t; maximise t
    a_eq = np.zeros((6, 7))
    a_eq[rows, :6] = a[rows]
    a_eq[rows, 6] = -direction
    a_eq[other, :6] = a[other]
    res = linprog(c=np.r_[np.zeros(6), -1.0], A_eq=a_eq, b_eq=np.zeros(6),
                  bounds=[(-1, 1)] * 6 + [(0, None)], method="highs")
    assert res.status == 0
    return float(res.x[6])


def _fibonacci_sphere(n: int) -> np.ndarray:
    k = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * k / n)
    theta = math.pi * (1 + 5**0.5) * k
    return np.stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)], 1)


def test_actuation_columns_follow_eq1_for_table2() -> None:
    m = CobotModel()
    a = m.actuation_matrix
    k = m.max_rotor_thrust
    ratio = m.propeller.k2 / m.propeller.k1
    for i, (th, ph, w) in enumerate(zip(m.theta_deg, m.phi_deg, m.spin)):
        th, ph = math.radians(th), math.radians(ph)
        axis = np.array([math.sin(ph) * math.sin(th), -math.sin(ph) * math.cos(th), math.cos(ph)])
        r = m.arm_length * np.array([math.cos(th), math.sin(th), 0.0])
        np.testing.assert_allclose(a[:3, i], k * axis, atol=1e-12)
        np.testing.assert_allclose(a[3:, i], k * (np.cross(r, axis) - w * ratio * axis), atol=1e-12)
    assert np.linalg.matrix_rank(a) == 6
    # thrust axes are 55 degrees off the body Z axis
    np.testing.assert_allclose(np.degrees(np.arccos(m.rotor_axes[:, 2])), 55.0, atol=1e-9)


def test_k1_k2_from_eq2() -> None:
    p = PropellerParams(air_density=1.2, diameter=0.2, thrust_coefficient=0.1, power_coefficient=0.05)
    assert p.k1 == pytest.approx(1.2 * 0.2**4 * 0.1)
    assert p.k2 == pytest.approx(1.2 * 0.2**5 * 0.05 / (2 * math.pi))
    m = CobotModel(propeller=p)
    assert m.propeller.k1 * m.n_max**2 == pytest.approx(m.max_rotor_thrust)


def test_force_ball_is_two_rotor_thrusts_by_independent_lp() -> None:
    m = CobotModel()
    a = m.actuation_matrix
    dirs = _fibonacci_sphere(400)
    extents = np.array([_radial_extent(a, d, force=True) for d in dirs])
    lp_radius = extents.min()
    # the closest sampled directions bound the in-radius from above, within sampling resolution
    assert lp_radius == pytest.approx(2.0 * m.max_rotor_thrust, rel=5e-3)
    assert m.force_ball_radius <= lp_radius + 1e-9
    assert m.force_ball_radius == pytest.approx(lp_radius, rel=5e-3)
    assert m.force_ball_radius == pytest.approx(m.thrust_spec, rel=1e-12)  # the 10 N reading


def test_torque_ball_by_independent_lp() -> None:
    m = CobotModel()
    dirs = _fibonacci_sphere(400)
    extents = np.array([_radial_extent(m.actuation_matrix, d, force=False) for d in dirs])
    assert m.torque_ball_radius <= extents.min() + 1e-9
    assert m.torque_ball_radius == pytest.approx(extents.min(), rel=5e-3)


def test_default_inertia_from_mass_distribution() -> None:
    m = CobotModel()
    core = m.mass - 6 * m.pod_mass
    ixx = core * (3 * m.core_radius**2 + m.body_height**2) / 12 + 3 * m.pod_mass * m.arm_length**2
    izz = core * m.core_radius**2 / 2 + 6 * m.pod_mass * m.arm_length**2
    np.testing.assert_allclose(np.diag(m.inertia_matrix), [ixx, ixx, izz])


@pytest.mark.parametrize("kwargs, field", [
    ({"mass": 0.0}, "CobotModel.mass"),
    ({"mass": -1.0}, "CobotModel.mass"),
    ({"mass": float("nan")}, "CobotModel.mass"),
    ({"inertia": ((1, 0, 0), (0, -1, 0), (0, 0, 1))}, "CobotModel.inertia"),
    ({"inertia": ((1, 0), (0, 1))}, "CobotModel.inertia"),
    ({"inertia": ((1, 0, 0), (0, 1, 0), (0, 0, 3))}, "triangle"),
    ({"theta_deg": (0.0, 60.0)}, "CobotModel.theta_deg"),
    ({"spin": (1, 1, 1, 1, 1, 2)}, "CobotModel.spin"),
    ({"phi_deg": (0.0,) * 6}, "rank"),
    ({"propeller": None}, "CobotModel.propeller"),
])
def test_invalid_model_raises_naming_field(kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        CobotModel(**kwargs)
