"""Continuous-time rigid-body dynamics (eq. 6, and eq. 14-15 for a grasped load).

Pure numpy: used as the independent reference for the simulator's
integrator, by guidance for prediction, and by the estimator's synthetic
data generator. The state vector is ``[p (3), q (4, xyzw), v (3), omega_body (3)]``.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation


def _quat_derivative(q: np.ndarray, omega_body: np.ndarray) -> np.ndarray:
    """dq/dt for a scalar-last quaternion and body-frame rate: 0.5 q (x) [omega, 0]."""
    x, y, z, w = q
    ox, oy, oz = omega_body
    return 0.5 * np.array([
        w * ox + y * oz - z * oy,
        w * oy + z * ox - x * oz,
        w * oz + x * oy - y * ox,
        -x * ox - y * oy - z * oz,
    ])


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
    return np.concatenate([state[7:10], _quat_derivative(q, omega), dv, domega])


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
