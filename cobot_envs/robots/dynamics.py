"""Continuous-time rigid-body dynamics (eq. 6) and the exact free-flight step.

Pure numpy: :func:`rigid_body_rhs` and :func:`integrate_rigid_body` are the
independent reference for the simulator's integrator, used by guidance for
prediction and by the estimator's synthetic data generator; the state vector is
``[p (3), q (4, xyzw), v (3), omega_body (3)]``. :func:`free_flight_step` is the
RK4 step of eq. 6 that ``WorldConfig.exact_free_flight`` puts in place of
pybullet's first-order update for free bodies; it takes its products from
:mod:`cobot_envs.geometry.linalg` (fixed order, no BLAS).
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from cobot_envs.geometry import quat_rate, quat_to_matrix
from cobot_envs.geometry.linalg import matvec, vec_norm


def rigid_body_rhs(
    state: np.ndarray, mass: float, inertia: np.ndarray, force_body: np.ndarray,
    torque_body: np.ndarray,
) -> np.ndarray:
    """Right-hand side of eq. 6 for a body wrench applied at the CoM."""
    q = state[3:7] / np.linalg.norm(state[3:7])
    omega = state[10:13]
    rot = Rotation.from_quat(q).as_matrix()
    dv = rot @ force_body / mass
    domega = np.linalg.solve(inertia, torque_body - np.cross(omega, inertia @ omega))
    return np.concatenate([state[7:10], quat_rate(q, omega), dv, domega])


def integrate_rigid_body(
    state0: np.ndarray, mass: float, inertia: np.ndarray, wrench_body: np.ndarray,
    duration: float, t_eval: np.ndarray | None = None, rtol: float = 1e-11, atol: float = 1e-12,
) -> tuple[np.ndarray, np.ndarray]:
    """Integrate eq. 6 under a constant body wrench with scipy's DOP853.

    Returns:
        ``(t, states)`` with ``states`` of shape (len(t), 13), quaternions renormalised.
    """
    wrench = np.asarray(wrench_body, dtype=float)
    sol = solve_ivp(
        lambda _t, x: rigid_body_rhs(x, mass, inertia, wrench[:3], wrench[3:]),
        (0.0, duration), np.asarray(state0, dtype=float), method="DOP853",
        t_eval=t_eval, rtol=rtol, atol=atol,
    )
    if not sol.success:
        raise RuntimeError(f"reference integration failed: {sol.message}")
    states = sol.y.T.copy()
    states[:, 3:7] /= np.linalg.norm(states[:, 3:7], axis=1, keepdims=True)
    return sol.t, states


def free_flight_step(position: np.ndarray, quaternion: np.ndarray, velocity: np.ndarray,
                     rate_world: np.ndarray, moments: np.ndarray, mass: float,
                     force_world: np.ndarray, torque_world: np.ndarray, dt: float
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One step of eq. 6 over ``dt`` for a body in its principal frame, wrench held
    constant in the world frame: RK4 of the attitude and Euler's equations (with the
    gyroscopic term), the exact constant-acceleration update of the translation.

    Args:
        position, quaternion, velocity, rate_world: The principal frame's state before
            the step (world frame; ``quaternion`` x y z w, unit).
        moments: Principal moments of inertia (3,).
        mass: Body mass (kg).
        force_world, torque_world: The applied force and torque (world frame).
        dt: Step length (s).

    Returns:
        ``(position, quaternion, velocity, rate_world)`` after the step (the quaternion
        renormalised).
    """
    rot0 = quat_to_matrix(quaternion)

    def deriv(q: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        tau_b = matvec(quat_to_matrix(q).T, torque_world)
        dw = (tau_b - np.cross(w, moments * w)) / moments
        return quat_rate(q, w), dw

    q0, w0 = quaternion, matvec(rot0.T, rate_world)
    k1q, k1w = deriv(q0, w0)
    k2q, k2w = deriv(q0 + 0.5 * dt * k1q, w0 + 0.5 * dt * k1w)
    k3q, k3w = deriv(q0 + 0.5 * dt * k2q, w0 + 0.5 * dt * k2w)
    k4q, k4w = deriv(q0 + dt * k3q, w0 + dt * k3w)
    q1 = q0 + dt / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
    q1 /= vec_norm(q1)
    w1 = w0 + dt / 6 * (k1w + 2 * k2w + 2 * k3w + k4w)
    acc = force_world / mass
    p1 = position + velocity * dt + 0.5 * acc * dt * dt
    v1 = velocity + acc * dt
    return p1, q1, v1, matvec(quat_to_matrix(q1), w1)
