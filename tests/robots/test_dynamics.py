"""robots.dynamics.free_flight_step against the DOP853 reference of eq. 6."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cobot_envs.robots.dynamics import free_flight_step, integrate_rigid_body


@pytest.mark.parametrize("seed", range(3))
def test_free_flight_steps_follow_the_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    moments, mass, dt, steps = np.array([0.12, 0.2, 0.31]), 6.0, 1.0 / 240, 240
    q0 = Rotation.random(random_state=rng).as_quat()
    p0, v0, w_body = rng.normal(size=3), rng.normal(size=3) * 0.1, rng.normal(size=3)
    force_body, torque_body = np.zeros(3), np.zeros(3)  # torque-free tumble, no force
    p, q, v = p0, q0, v0
    w_world = Rotation.from_quat(q0).apply(w_body)
    for _ in range(steps):
        p, q, v, w_world = free_flight_step(p, q, v, w_world, moments, mass, np.zeros(3),
                                            np.zeros(3), dt)
    state0 = np.concatenate([p0, q0, v0, w_body])
    _, ref = integrate_rigid_body(state0, mass, np.diag(moments),
                                  np.concatenate([force_body, torque_body]), steps * dt,
                                  t_eval=[steps * dt])
    assert np.allclose(p, ref[-1, :3], atol=1e-12)
    angle = (Rotation.from_quat(ref[-1, 3:7]).inv() * Rotation.from_quat(q)).magnitude()
    assert angle < 1e-8
    w_ref = Rotation.from_quat(ref[-1, 3:7]).apply(ref[-1, 10:13])
    assert np.allclose(w_world, w_ref, atol=1e-8)
    # a constant world force: the exact constant-acceleration update
    f = np.array([0.6, -0.3, 0.12])
    p1, _, v1, _ = free_flight_step(p0, q0, v0, np.zeros(3), moments, mass, f, np.zeros(3), dt)
    assert np.allclose(v1, v0 + f / mass * dt, atol=1e-15)
    assert np.allclose(p1, p0 + v0 * dt + 0.5 * f / mass * dt * dt, atol=1e-15)
