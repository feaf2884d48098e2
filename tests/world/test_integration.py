"""The world's free flight against an independent DOP853 integration of eq. 6."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cobot_envs.loads import LoadSpec
from cobot_envs.robots.cobot import CobotModel
from cobot_envs.robots.dynamics import integrate_rigid_body
from cobot_envs.world.sim import WorldConfig, ZeroGWorld

MODEL = CobotModel()
# about 1 m of travel and 70 degrees of rotation in 5 s
WRENCH = np.array([0.5, 0.12, -0.05, 0.004, -0.003, 0.01])


def _flight_error(hz: int, duration: float = 5.0) -> tuple[float, float]:
    with ZeroGWorld(WorldConfig(physics_hz=hz, with_station=False)) as world:
        rid = world.add_robot(MODEL, [2.0, 0.0, 0.0])
        world.set_rotor_commands(rid, MODEL.actuation_inverse @ WRENCH)
        world.step(int(round(duration * hz)))
        st = world.robot_state(rid)
    x0 = np.r_[[2.0, 0.0, 0.0], [0, 0, 0, 1.0], np.zeros(6)]
    _, xs = integrate_rigid_body(x0, MODEL.mass, MODEL.inertia_matrix, WRENCH, duration)
    ref = xs[-1]
    assert np.linalg.norm(ref[:3] - x0[:3]) > 0.9  # the test really travels
    dpos = float(np.linalg.norm(st.position - ref[:3]))
    dang = float(np.degrees((Rotation.from_quat(st.quaternion)
                             * Rotation.from_quat(ref[3:7]).inv()).magnitude()))
    return dpos, dang


def test_constant_wrench_flight_matches_eq6() -> None:
    dpos, dang = _flight_error(240)
    assert dpos < 2e-3
    assert dang < 0.1
    dpos2, dang2 = _flight_error(480)
    assert dpos2 < 0.5 * dpos * 1.05
    assert dang2 < 0.5 * dang * 1.05


def _tumble_drift(hz: int, rate: float, duration: float = 20.0,
                  exact: bool = False) -> tuple[float, float]:
    inertia = np.diag([0.10, 0.20, 0.27])  # three distinct principal moments
    spec = LoadSpec(size=(0.3, 0.3, 0.3), mass=5.0, inertia=tuple(map(tuple, inertia)))
    omega0 = rate * np.array([0.6, 0.3, -0.74]) / np.linalg.norm([0.6, 0.3, -0.74])
    with ZeroGWorld(WorldConfig(physics_hz=hz, with_station=False,
                                exact_free_flight=exact)) as world:
        lid = world.add_load(spec, [0, 0, 0], angular_velocity_body=omega0)

        def inv() -> tuple[np.ndarray, float]:
            st = world.load_state(lid)
            w = st.angular_velocity
            return st.rotation @ inertia @ w, 0.5 * float(w @ inertia @ w)

        h0, e0 = inv()
        worst_h = worst_e = 0.0
        for _ in range(int(duration)):
            world.step(hz)
            h, e = inv()
            worst_h = max(worst_h, float(np.linalg.norm(h - h0) / np.linalg.norm(h0)))
            worst_e = max(worst_e, abs(e - e0) / e0)
    return worst_h, worst_e


@pytest.mark.slow
def test_torque_free_tumble_conserves_momentum_and_energy() -> None:
    """At 240 Hz with the exact free-flight step; pybullet alone drifts as documented."""
    dh, de = _tumble_drift(240, 0.2, exact=True)
    assert dh < 2e-4
    assert de < 2e-4
    # pybullet's own first-order step drifts, and halves with the rate (first order)
    raw_h, raw_e = _tumble_drift(240, 0.2, duration=10.0)
    raw_h2, _ = _tumble_drift(480, 0.2, duration=10.0)
    assert raw_h > 10 * dh
    assert raw_h2 == pytest.approx(raw_h / 2, rel=0.1)


def test_fast_tumble_bounded_by_exact_step() -> None:
    dh, de = _tumble_drift(240, 1.2, duration=10.0, exact=True)
    assert dh < 1e-3 and de < 1e-3


def test_exact_step_keeps_constant_wrench_flight() -> None:
    model = MODEL
    with ZeroGWorld(WorldConfig(with_station=False, exact_free_flight=True)) as world:
        rid = world.add_robot(model, [2.0, 0.0, 0.0])
        world.set_rotor_commands(rid, model.actuation_inverse @ WRENCH)
        world.step(5 * 240)
        st = world.robot_state(rid)
    x0 = np.r_[[2.0, 0.0, 0.0], [0, 0, 0, 1.0], np.zeros(6)]
    _, xs = integrate_rigid_body(x0, model.mass, model.inertia_matrix, WRENCH, 5.0)
    assert np.linalg.norm(st.position - xs[-1, :3]) < 2e-3
    ang = (Rotation.from_quat(st.quaternion) * Rotation.from_quat(xs[-1, 3:7]).inv()).magnitude()
    assert np.degrees(ang) < 0.02
