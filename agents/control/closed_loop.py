"""Closed-loop simulation of the tracker: a fixed-step RK4 of eq. 6, or the pybullet world.

:func:`simulate_rk4` integrates eq. 6 (``cobot_envs.robots.dynamics.rigid_body_rhs``)
with classical RK4, ``substeps`` steps per control period, the rotor commands
held constant over the period (zero-order hold) and the wrench ``A @ u``.
It is independent of pybullet, so it checks the controller against the
paper's model itself. :func:`simulate_world` runs the same loop in
:class:`ZeroGWorld` (optionally with an unmodelled load attached to the
gripper).

Both record a :class:`Trajectory` of the *true* errors; the controller sees a
noisy measurement when ``noise`` is given (``cobot_envs.world.sensors``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from cobot_envs.robots.dynamics import rigid_body_rhs
from cobot_envs.robots.state import BodyState
from cobot_envs.robots.tracker import PoseTracker, ReferenceSample, pose_errors
from cobot_envs.world.sensors import SensorNoise, noisy_state

Reference = Callable[[float], ReferenceSample]


@dataclass
class Trajectory:
    """Recorded closed-loop run (one row per control step, before the command).

    Attributes:
        t: Times (s).
        position_error: True |x - x_d| (m).
        attitude_error: True attitude angle to q_d (rad).
        u_max: max_i |u_i| of the command issued at that step.
        saturated: Whether the allocation scaled that step's wrench.
        states: True states [p, q, v, w] (N, 13).
    """

    t: np.ndarray
    position_error: np.ndarray
    attitude_error: np.ndarray
    u_max: np.ndarray
    saturated: np.ndarray
    states: np.ndarray

    @property
    def saturation_fraction(self) -> float:
        """Fraction of steps whose wrench was scaled."""
        return float(np.mean(self.saturated)) if len(self.saturated) else 0.0


def _rk4(x: np.ndarray, h: float, mass: float, inertia: np.ndarray, f: np.ndarray,
         m: np.ndarray) -> np.ndarray:
    k1 = rigid_body_rhs(x, mass, inertia, f, m)
    k2 = rigid_body_rhs(x + 0.5 * h * k1, mass, inertia, f, m)
    k3 = rigid_body_rhs(x + 0.5 * h * k2, mass, inertia, f, m)
    k4 = rigid_body_rhs(x + h * k3, mass, inertia, f, m)
    out = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    out[3:7] /= np.linalg.norm(out[3:7])
    return out


def _sampler(reference: object) -> Reference:
    sample = getattr(reference, "sample", None)
    if sample is None:
        if not callable(reference):
            raise ValueError("reference must have sample(t) or be callable")
        return reference  # type: ignore[return-value]
    return sample  # type: ignore[no-any-return]


def simulate_rk4(
    tracker: PoseTracker, reference: object, state0: BodyState, duration: float, *,
    control_hz: float = 50.0, substeps: int = 2, noise: SensorNoise | None = None,
    seed: int = 0,
) -> Trajectory:
    """Fly ``tracker`` on eq. 6 (RK4, zero-order hold) for ``duration`` seconds.

    Args:
        tracker: The controller; its model is also the plant.
        reference: An object with ``sample(t)`` (or a callable ``t -> ReferenceSample``).
        state0: Initial true state.
        duration: Simulated time (s).
        control_hz: Control rate (Hz).
        substeps: RK4 steps per control period.
        noise: Measurement noise of the state the controller sees.
        seed: Seed of the noise generator.
    """
    sample = _sampler(reference)
    model = tracker.model
    mass, inertia, a_mat = model.mass, model.inertia_matrix, model.actuation_matrix
    rng = np.random.default_rng(seed)
    dt = 1.0 / control_hz
    h = dt / substeps
    n = int(round(duration * control_hz))
    x = state0.as_vector().astype(float)
    x[3:7] /= np.linalg.norm(x[3:7])
    rows_t, rows_p, rows_a, rows_u, rows_s, rows_x = [], [], [], [], [], []
    for k in range(n + 1):
        t = k * dt
        true = BodyState.from_vector(x)
        ref = sample(t)
        seen = noisy_state(true, noise, rng) if noise is not None else true
        out = tracker.step(seen, ref)
        ep, ea = pose_errors(true, ref)
        rows_t.append(t)
        rows_p.append(ep)
        rows_a.append(ea)
        rows_u.append(float(np.max(np.abs(out.u))))
        rows_s.append(out.saturated)
        rows_x.append(x.copy())
        if k == n:
            break
        w = a_mat @ out.u
        f, m = w[:3], w[3:]
        for _ in range(substeps):
            x = _rk4(x, h, mass, inertia, f, m)
    return Trajectory(np.array(rows_t), np.array(rows_p), np.array(rows_a), np.array(rows_u),
                      np.array(rows_s, dtype=bool), np.array(rows_x))


def simulate_world(
    tracker: PoseTracker, reference: object, state0: BodyState, duration: float, *,
    control_hz: int = 60, physics_hz: int = 240, noise: SensorNoise | None = None,
    seed: int = 0, load: object | None = None, load_position_body: np.ndarray | None = None,
    load_point: np.ndarray | None = None,
) -> Trajectory:
    """Fly ``tracker`` in :class:`ZeroGWorld` (no station), optionally carrying a load.

    Args:
        tracker, reference, state0, duration, noise, seed: As :func:`simulate_rk4`.
        control_hz: Control rate; must divide ``physics_hz``.
        physics_hz: World physics rate.
        load: A :class:`cobot_envs.loads.LoadSpec` attached at t = 0 (unmodelled:
            the tracker keeps its own model).
        load_position_body: Box centre in the robot body frame at t = 0.
        load_point: Grasp point on the box (box frame), near the gripper point.
    """
    from cobot_envs.world.sim import WorldConfig, ZeroGWorld

    if physics_hz % control_hz:
        raise ValueError(f"control_hz={control_hz} must divide physics_hz={physics_hz}")
    sample = _sampler(reference)
    sub = physics_hz // control_hz
    rng = np.random.default_rng(seed)
    world = ZeroGWorld(WorldConfig(physics_hz=physics_hz, with_station=False, seed=seed))
    try:
        rid = world.add_robot(tracker.model, state0.position, state0.quaternion,
                              state0.linear_velocity, state0.angular_velocity)
        if load is not None:
            rot = state0.rotation
            off = np.asarray(load_position_body, dtype=float)
            pos = state0.position + rot @ off
            vel = state0.linear_velocity + rot @ np.cross(state0.angular_velocity, off)
            lid = world.add_load(load, pos, state0.quaternion, vel, state0.angular_velocity)
            world.attach(rid, lid, load_point=load_point)
        n = int(round(duration * control_hz))
        rows_t, rows_p, rows_a, rows_u, rows_s, rows_x = [], [], [], [], [], []
        for k in range(n + 1):
            t = k / control_hz
            true = world.robot_state(rid)
            ref = sample(t)
            seen = noisy_state(true, noise, rng) if noise is not None else true
            out = tracker.step(seen, ref)
            ep, ea = pose_errors(true, ref)
            rows_t.append(t)
            rows_p.append(ep)
            rows_a.append(ea)
            rows_u.append(float(np.max(np.abs(out.u))))
            rows_s.append(out.saturated)
            rows_x.append(true.as_vector())
            if k == n or not (math.isfinite(ep) and ep < 1e3):
                break
            world.set_rotor_commands(rid, out.u)
            world.step(sub)
    finally:
        world.close()
    return Trajectory(np.array(rows_t), np.array(rows_p), np.array(rows_a), np.array(rows_u),
                      np.array(rows_s, dtype=bool), np.array(rows_x))
