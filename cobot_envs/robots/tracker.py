"""6-DoF pose / trajectory tracker: PD + feedback linearisation + SO(3), then allocation.

It lives with the robot because the tracked action modes of the environments
(:mod:`cobot_envs.envs.actions`: ``setpoint``, ``velocity``) run it at the physics
rate; the controllers of :mod:`agents.control` reuse it. The laws are in
:mod:`cobot_envs.robots.laws`; a :class:`ReferenceSample` is the desired state at one
instant (references that produce them: :mod:`agents.control.reference`).

One control step (paper section 4)::

    p = a_d - k_x e_x - k_v e_v              eq. 9 (+ feed-forward)
    F = m R^T p                              eq. 8
    M = eq. 10 (Lee et al., J-normalised gains, see attitude.py)
    u = allocate(model, [F; M]).u            torque-first, |u_i| <= 1

The masses, inertia and actuation matrix come from the :class:`CobotModel`
given to the tracker (the robot alone, or a model with an estimated load).

Saturation, without wind-up. There is no integrator. The proportional terms
act as velocity / rate demands clamped to ``speed_limit`` / ``rate_limit``
(defaults: the model's ``max_speed`` and ``max_rate``), which bounds the
wrench requested far from the reference; what still exceeds the polytope is
scaled by the allocation (torque first, directions kept). Each
:class:`TrackerOutput` reports ``saturated`` and the scales, and the tracker
counts saturated steps (``saturation_fraction``).

Default gains (tuned for the CoBot, 6 kg, J = diag(0.067, 0.067, 0.102)):

* translation ``k_x = 1.44 /s^2, k_v = 2.4 /s``: natural frequency 1.2 rad/s,
  damping 1 (critical: no overshoot in the linear region). The largest
  request at the speed limit, ``k_v * 2 * 0.5 m/s = 2.4 m/s^2``, is just above
  the 1.67 m/s^2 of the force ball, so saturation is brief. 5 mm of position
  noise moves the force by only ``m k_x 5 mm = 0.04 N``.
* attitude ``k_R = 18 /s^2, k_w = 6 /s``: natural frequency 3 rad/s, damping
  1. Rate demand ``3 sin(theta/2)`` rad/s, clamped to 45 deg/s; at the clamp
  with a 30 deg/s opposing rate the request ``J k_w 1.3 rad/s = 0.8 N m`` is
  half the 1.72 N m torque ball.
* both loops are far below the control rate (50-240 Hz: ``w_n dt < 0.06``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cobot_envs.geometry import Quat, Vec3
from cobot_envs.geometry.linalg import vec_norm
from cobot_envs.robots.allocation import allocate
from cobot_envs.robots.cobot import CobotModel
from cobot_envs.robots.laws import attitude_angle, pd_acceleration_fast, so3_moment_fast
from cobot_envs.robots.state import BodyState
from cobot_envs.validation import check_positive

_ZERO3: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class ReferenceSample:
    """Desired state at one instant (tuples of floats, for the hot path).

    Attributes:
        position: x_d, inertial frame (m).
        velocity: v_d, inertial frame (m/s).
        acceleration: a_d, inertial frame (m/s^2).
        quaternion: q_d (x, y, z, w).
        angular_velocity: w_d, desired body frame (rad/s).
        angular_acceleration: wdot_d, desired body frame (rad/s^2).
    """

    position: Vec3
    velocity: Vec3 = _ZERO3
    acceleration: Vec3 = _ZERO3
    quaternion: Quat = (0.0, 0.0, 0.0, 1.0)
    angular_velocity: Vec3 = _ZERO3
    angular_acceleration: Vec3 = _ZERO3



@dataclass(frozen=True)
class TrackerGains:
    """Gains of the pose tracker (defaults tuned for the CoBot, see module doc).

    Attributes:
        k_x: Position gain of eq. 9 (1/s^2).
        k_v: Velocity gain of eq. 9 (1/s).
        k_r: J-normalised attitude gain of eq. 10 (1/s^2).
        k_omega: J-normalised rate gain of eq. 10 (1/s).
        speed_limit: Clamp of the velocity demand (m/s); None = model.max_speed,
            ``math.inf`` = plain eq. 9.
        rate_limit: Clamp of the rate demand (rad/s); None = model.max_rate,
            ``math.inf`` = plain eq. 10.
        exact_cancellation: Lee et al.'s CDC feed-forward (True) or the paper's print.
    """

    k_x: float = 1.44
    k_v: float = 2.4
    k_r: float = 18.0
    k_omega: float = 6.0
    speed_limit: float | None = None
    rate_limit: float | None = None
    exact_cancellation: bool = True

    def __post_init__(self) -> None:
        for name in ("k_x", "k_v", "k_r", "k_omega"):
            check_positive(f"TrackerGains.{name}", getattr(self, name))
        for name in ("speed_limit", "rate_limit"):
            val = getattr(self, name)
            if val is not None and (isinstance(val, bool) or not isinstance(val, (int, float))
                                    or math.isnan(val) or val <= 0):
                raise ValueError(f"TrackerGains.{name} must be None or a number > 0 "
                                 f"(math.inf disables it), got {val!r}")

    @staticmethod
    def from_bandwidth(position_hz: float = 1.2 / (2 * math.pi),
                       attitude_hz: float = 3.0 / (2 * math.pi), damping: float = 1.0,
                       **kwargs: object) -> TrackerGains:
        """Gains from natural frequencies (Hz) and one damping ratio for both loops."""
        wp, wa = 2 * math.pi * position_hz, 2 * math.pi * attitude_hz
        return TrackerGains(k_x=wp * wp, k_v=2 * damping * wp, k_r=2 * wa * wa,
                            k_omega=2 * damping * wa, **kwargs)  # type: ignore[arg-type]


@dataclass(frozen=True, slots=True)
class TrackerOutput:
    """One control step.

    Attributes:
        u: Rotor commands in [-1, 1]^6.
        wrench: Requested body wrench [F; M] before allocation (N, N m).
        saturated: True if the allocation had to scale the wrench.
        force_scale: Delivered fraction of the requested force.
        torque_scale: Delivered fraction of the requested torque.
        position_error: |x - x_d| (m).
        attitude_error: Geodesic angle between R and R_d (rad).
    """

    u: np.ndarray
    wrench: np.ndarray
    saturated: bool
    force_scale: float
    torque_scale: float
    position_error: float
    attitude_error: float


class PoseTracker:
    """PD + feedback linearisation + SO(3) tracker with saturation-aware allocation.

    Args:
        model: Robot model (mass, inertia, actuation matrix) the law is built on.
        gains: Controller gains.
    """

    def __init__(self, model: CobotModel | None = None, gains: TrackerGains | None = None) -> None:
        self.model = model or CobotModel()
        self.gains = gains or TrackerGains()
        g = self.gains
        self.speed_limit = float(self.model.max_speed if g.speed_limit is None else g.speed_limit)
        self.rate_limit = float(self.model.max_rate if g.rate_limit is None else g.rate_limit)
        self._mass = float(self.model.mass)
        self._j9 = tuple(float(x) for x in self.model.inertia_matrix.reshape(9))
        self.steps = 0
        self.saturated_steps = 0

    @property
    def saturation_fraction(self) -> float:
        """Fraction of the steps so far whose wrench was scaled by the allocation."""
        return self.saturated_steps / self.steps if self.steps else 0.0

    def reset_stats(self) -> None:
        """Zero the step and saturation counters."""
        self.steps = 0
        self.saturated_steps = 0

    def wrench(self, state: BodyState, ref: ReferenceSample) -> tuple[np.ndarray, float, float]:
        """Body wrench [F; M] of eq. 8-10 (no allocation); also ``|e_x|`` and ``|e_R|``."""
        g = self.gains
        q = state.quaternion.tolist()
        p, ex = pd_acceleration_fast(state.position.tolist(), state.linear_velocity.tolist(),
                                     ref.position, ref.velocity, ref.acceleration, g.k_x, g.k_v,
                                     self.speed_limit)
        # F = m R^T p  (rotate by the conjugate quaternion)
        x, y, z, w = q
        px, py, pz = p
        x, y, z = -x, -y, -z
        tx, ty, tz = 2.0 * (y * pz - z * py), 2.0 * (z * px - x * pz), 2.0 * (x * py - y * px)
        m = self._mass
        fx = m * (px + w * tx + (y * tz - z * ty))
        fy = m * (py + w * ty + (z * tx - x * tz))
        fz = m * (pz + w * tz + (x * ty - y * tx))
        mom, e_r, _ = so3_moment_fast(q, state.angular_velocity.tolist(), ref.quaternion,
                                      ref.angular_velocity, ref.angular_acceleration, self._j9,
                                      g.k_r, g.k_omega, self.rate_limit, g.exact_cancellation)
        wrench = np.array((fx, fy, fz, mom[0], mom[1], mom[2]))
        return (wrench, math.sqrt(ex[0] ** 2 + ex[1] ** 2 + ex[2] ** 2),
                math.sqrt(e_r[0] ** 2 + e_r[1] ** 2 + e_r[2] ** 2))

    def step(self, state: BodyState, ref: ReferenceSample) -> TrackerOutput:
        """One control step: rotor commands for ``state`` to follow ``ref``."""
        wrench, e_x, e_r = self.wrench(state, ref)
        alloc = allocate(self.model, wrench)
        self.steps += 1
        if alloc.saturated:
            self.saturated_steps += 1
        # |e_R| = sin(theta / 2)
        angle = 2.0 * math.asin(min(1.0, e_r))
        return TrackerOutput(alloc.u, wrench, alloc.saturated, alloc.force_scale,
                             alloc.torque_scale, e_x, angle)

    def __call__(self, state: BodyState, ref: ReferenceSample) -> np.ndarray:
        """Rotor commands only (same as ``step(state, ref).u``)."""
        return self.step(state, ref).u


def pose_errors(state: BodyState, ref: ReferenceSample) -> tuple[float, float]:
    """``(|x - x_d| in m, attitude angle to q_d in rad)``."""
    d = state.position - np.asarray(ref.position)
    return vec_norm(d), attitude_angle(state.quaternion.tolist(), ref.quaternion)
