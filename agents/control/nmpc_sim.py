"""Closed-loop rollouts for the NMPC (and any other controller) on an exact plant.

The plant integrates rigid-body physics with scipy's DOP853 under a
zero-order-hold rotor command: the robot alone with
:func:`cobot_envs.robots.dynamics.integrate_rigid_body` (eq. 6), or the robot
holding a load with :func:`agents.control.nmpc_model.integrate_loaded`
(eq. 14-15, an independent numpy derivation). Used by the NMPC tests and by
:mod:`baselines.bench.nmpc`; a controller is any
``policy(state13, t) -> u`` callable, so the PD + SO(3) tracker can be scored on
the very same references.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from agents.control.nmpc import NmpcController, NmpcReference
from agents.control.nmpc_model import NmpcModel, integrate_loaded
from cobot_envs.robots.cobot import CobotModel
from cobot_envs.robots.dynamics import integrate_rigid_body

#: ``traj(times) -> (positions (n,3), quaternions (n,4) xyzw, velocities (n,3) world,
#: body rates (n,3))``.
Trajectory = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]
Policy = Callable[[np.ndarray, float], np.ndarray]
PlantStep = Callable[[np.ndarray, np.ndarray, float], np.ndarray]


def setpoint_trajectory(position: np.ndarray,
                        quaternion: np.ndarray = (0.0, 0.0, 0.0, 1.0)) -> Trajectory:
    """A fixed pose at rest."""
    p = np.asarray(position, dtype=float)
    q = np.asarray(quaternion, dtype=float)

    def traj(times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        n = len(np.atleast_1d(times))
        return np.tile(p, (n, 1)), np.tile(q, (n, 1)), np.zeros((n, 3)), np.zeros((n, 3))

    return traj


def lissajous_trajectory(
    center: np.ndarray = (0.0, 0.0, 0.0), amplitude: np.ndarray = (0.4, 0.3, 0.2),
    period: float = 12.0, yaw_rate: float = 0.25, roll_amplitude: float = 0.3,
) -> Trajectory:
    """Smooth 3-D Lissajous path with a yaw spin and a roll oscillation.

    Position ``c + a * [sin(w t), sin(2 w t), sin(w t / 2)]`` with ``w = 2 pi / period``;
    attitude ``Rz(yaw_rate t) Rx(roll_amplitude sin(w t))``. Body rates are exact.
    """
    c, a = np.asarray(center, dtype=float), np.asarray(amplitude, dtype=float)
    om = 2.0 * np.pi / period
    freqs = np.array([om, 2.0 * om, 0.5 * om])

    def traj(times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        t = np.atleast_1d(np.asarray(times, dtype=float))[:, None]
        pos = c + a * np.sin(freqs * t)
        vel = a * freqs * np.cos(freqs * t)
        tt = t[:, 0]
        roll = roll_amplitude * np.sin(om * tt)
        roll_dot = roll_amplitude * om * np.cos(om * tt)
        yaw = yaw_rate * tt
        rot = Rotation.from_euler("ZX", np.stack([yaw, roll], axis=1))
        # omega_body = Rx(roll)^T [0, 0, yaw_rate] + [roll_dot, 0, 0]
        w = np.stack([roll_dot, yaw_rate * np.sin(roll), yaw_rate * np.cos(roll)], axis=1)
        return pos, rot.as_quat(), vel, w

    return traj


def trajectory_reference(traj: Trajectory) -> Callable[[np.ndarray], NmpcReference]:
    """Adapter: a :data:`Trajectory` as the callable reference of ``NmpcController.compute``."""
    def reference(times: np.ndarray) -> NmpcReference:
        return NmpcReference(*traj(times))
    return reference


def nmpc_policy(controller: NmpcController, traj: Trajectory) -> Policy:
    """``policy(state, t)`` that runs the NMPC on ``traj`` (infos in ``policy.infos``)."""
    reference = trajectory_reference(traj)
    infos: list[dict] = []

    def policy(state: np.ndarray, t: float) -> np.ndarray:
        u, info = controller.compute(state, reference, t)
        infos.append(info)
        return u

    policy.infos = infos  # type: ignore[attr-defined]
    return policy


def rigid_plant(robot: CobotModel) -> PlantStep:
    """Robot alone: eq. 6 integrated by ``cobot_envs.robots.dynamics`` (DOP853)."""
    def step(x: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        _, xs = integrate_rigid_body(x, robot.mass, robot.inertia_matrix,
                                     robot.actuation_matrix @ u, dt, rtol=1e-10, atol=1e-12)
        return xs[-1]
    return step


def loaded_plant(robot: CobotModel, truth: NmpcModel) -> PlantStep:
    """Robot + rigidly held load with true parameters ``truth`` (eq. 14-15, DOP853)."""
    def step(x: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        return integrate_loaded(x, truth, robot.actuation_matrix @ u, dt)
    return step


@dataclass(frozen=True, eq=False)
class Rollout:
    """Result of :func:`simulate_closed_loop`.

    Attributes:
        times: (n + 1,) times of the plant states, s.
        states: (n + 1, 13) plant states, the first is the initial one.
        controls: (n, 6) commands applied, ``controls[k]`` over ``[times[k], times[k+1]]``.
        position_errors: (n + 1,) distance of ``P_c`` to the reference, m.
        attitude_errors: (n + 1,) attitude error angle, rad.
    """

    times: np.ndarray
    states: np.ndarray
    controls: np.ndarray
    position_errors: np.ndarray
    attitude_errors: np.ndarray

    def rms_position(self, start: float = 0.0) -> float:
        """RMS position error over the states at ``t >= start``, m."""
        return float(np.sqrt(np.mean(self.position_errors[self.times >= start - 1e-9] ** 2)))

    def rms_attitude(self, start: float = 0.0) -> float:
        """RMS attitude error over the states at ``t >= start``, rad."""
        return float(np.sqrt(np.mean(self.attitude_errors[self.times >= start - 1e-9] ** 2)))


def simulate_closed_loop(policy: Policy, plant: PlantStep, x0: np.ndarray, traj: Trajectory,
                         duration: float, dt: float) -> Rollout:
    """Run ``policy`` at ``1/dt`` Hz on ``plant`` for ``duration`` s, scoring against ``traj``.

    Raises:
        ValueError: If a command leaves ``[-1, 1]`` or is not finite.
    """
    n = int(round(duration / dt))
    times = dt * np.arange(n + 1)
    states = np.empty((n + 1, 13))
    controls = np.empty((n, 6))
    states[0] = np.asarray(x0, dtype=float)
    for k in range(n):
        u = np.asarray(policy(states[k], float(times[k])), dtype=float)
        if u.shape != (6,) or not np.all(np.isfinite(u)) or np.max(np.abs(u)) > 1.0:
            raise ValueError(f"policy returned an invalid command at step {k}: {u}")
        controls[k] = u
        states[k + 1] = plant(states[k], u, dt)
    p_ref, q_ref, _, _ = traj(times)
    pos_err = np.linalg.norm(states[:, :3] - p_ref, axis=1)
    att_err = (Rotation.from_quat(q_ref).inv() * Rotation.from_quat(states[:, 3:7])).magnitude()
    return Rollout(times, states, controls, pos_err, att_err)
