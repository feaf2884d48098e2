"""Three-phase approach and grasp of a free-floating object (paper section 5, eq. 11).

Geometry (eq. 11, Fig. 5). Let ``x_g, v_g`` be the object's grasp point and
its velocity, ``v_obj`` the velocity of the object's frame (box centre),
``s = x - x_g`` the displacement from the grasp point to the robot,
``v_hat = v_obj / |v_obj|`` and ``u = s - (v_hat . s) v_hat``; ``u_hat = u / |u|``.
The desired attitude is ``R_d = [v_hat, u_hat, v_hat x u_hat]`` (columns), so
the body +Y axis points away from the object and the gripper (body -Y, at
``model.gripper_point``) faces it. The reference keeps the *gripper point*
at ``x_g + d u_hat``::

    x_d = x_g + d u_hat - R_d g_b,  v_d = v_g + d' u_hat,  a_d = a_g + d'' u_hat,  w_d = 0

so ``d`` is measured between the robot's gripper point and the object's
grasp point (for the default gripper, ``x_d = x_g + (d + radius) u_hat``).

Phases (:class:`Phase`):

1. MATCH: ``d = D1`` (0.4 m). Left once the tracker has been within the
   match tolerances (position, relative velocity, attitude) for
   ``match_hold`` seconds: the first plateau of Fig. 6.
2. APPROACH: ``d`` decreases at the constant rate ``approach_speed`` from
   D1 to D2 (0.1 m). The rate is reached and left with the acceleration
   ``approach_accel`` (a trapezoidal rate profile), and ``d'`` and ``d''`` are
   fed forward in ``v_d`` and ``a_d``: a bare rate step would make the
   critically damped PD overshoot D2 by ``approach_speed / (e k_v / 2)``
   (9 mm at 0.03 m/s with the default gains).
3. GRASP: ``d = D2``; ``ready`` turns True once the gripper point is within
   ``grasp_position_tol`` of ``x_g + D2 u_hat``, the relative velocity of
   gripper and grasp point is below ``grasp_velocity_tol`` and the attitude
   error below ``grasp_attitude_tol``, for ``grasp_hold`` seconds: the second
   plateau. The caller then attaches (``world.attach``); :func:`agents.control.approach_study.run_approach`
   does it and moves to DONE.

Zero object velocity (``|v_obj| < min_object_speed``): eq. 11 leaves ``v_hat``
undefined. Rule: ``u_hat = s / |s|`` (approach along the current line of
sight), and ``v_hat`` = the robot's current body X axis made orthogonal to
``u_hat``, i.e. the attitude that needs the least rotation. A rotation about
``u_hat`` does not move the gripper point, so switching rules (object slowing
down or speeding up across the threshold) never moves the gripper target.
When ``s`` is parallel to ``v_obj`` (robot exactly ahead or behind), ``u_hat``
is the robot's body +Y axis made orthogonal to ``v_hat``.

Slow tumbling. The guidance tracks the *grasp point*, ``x_g = p + R r_g``,
``v_g = v + R (w x r_g)``, with the centripetal acceleration
``a_g = R (w x (w x r_g))`` as feed-forward, while the attitude axes come
from the centre's velocity ``v_obj``, which is constant for a free object:
the robot keeps a steady attitude and translates to follow the grasp point
around its circle (taking ``v_hat`` from ``v_g`` instead would make ``R_d``
wobble at the tumble rate, with ``w_d = 0`` lagging behind it). A grasp point
at the object's centre (the default, right for a small object) is unaffected
by tumbling; the tumble rates an off-centre grasp point is grasped at are in
docs/control.md (30 deg/s in tests/control/test_approach_guidance.py). The grasp checks the relative *linear*
velocity of gripper and grasp point only; the relative angular velocity (the
tumble rate) is absorbed by the attachment, as with a point gripper.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from cobot_envs.geometry import matrix_to_quaternion_floats
from cobot_envs.geometry.linalg import dot, matvec, vec_norm
from cobot_envs.robots.cobot import CobotModel
from cobot_envs.robots.laws import attitude_angle
from cobot_envs.robots.state import BodyState
from cobot_envs.robots.tracker import ReferenceSample
from cobot_envs.validation import check_positive, check_range, check_vector


class Phase(IntEnum):
    """Approach phases (eq. 11 and the text after it)."""

    MATCH = 1
    APPROACH = 2
    GRASP = 3
    DONE = 4


@dataclass(frozen=True)
class ApproachConfig:
    """Approach-and-grasp settings (distances between gripper point and grasp point).

    Attributes:
        d1: Matching distance D1 (m), paper 0.4.
        d2: Grasp distance D2 (m), paper 0.1.
        approach_speed: Constant closing rate of phase 2 (m/s).
        approach_accel: Acceleration used to reach and leave that rate (m/s^2).
        match_hold: Time within the match tolerances before phase 2 (s).
        match_position_tol: Tracking position error to leave MATCH (m).
        match_velocity_tol: Tracking velocity error to leave MATCH (m/s).
        match_attitude_tol: Attitude error to leave MATCH (rad).
        grasp_hold: Time within the grasp tolerances before grasping (s).
        grasp_position_tol: Gripper-point error from ``x_g + D2 u_hat`` (m).
        grasp_velocity_tol: Relative velocity of gripper and grasp points (m/s).
        grasp_attitude_tol: Attitude error from R_d (rad).
        min_object_speed: Below this object speed the zero-velocity rule applies (m/s).
        safe_contact_impulse: Largest contact impulse between robot and object
            allowed before the grasp (N s). 0.05 N s changes the 1 kg test object's
            velocity by 5 cm/s (half the largest drift studied) and the robot's by
            under 1 cm/s (its velocity tolerance); a gentle bump, not a push.
    """

    d1: float = 0.4
    d2: float = 0.1
    approach_speed: float = 0.03
    approach_accel: float = 0.02
    match_hold: float = 3.0
    match_position_tol: float = 0.02
    match_velocity_tol: float = 0.01
    match_attitude_tol: float = math.radians(3.0)
    grasp_hold: float = 1.0
    grasp_position_tol: float = 0.01
    grasp_velocity_tol: float = 0.01
    grasp_attitude_tol: float = math.radians(2.0)
    min_object_speed: float = 0.005
    safe_contact_impulse: float = 0.05

    def __post_init__(self) -> None:
        for name in ("d1", "d2", "approach_speed", "approach_accel", "match_position_tol",
                     "match_velocity_tol", "match_attitude_tol", "grasp_position_tol",
                     "grasp_velocity_tol", "grasp_attitude_tol", "min_object_speed",
                     "safe_contact_impulse"):
            check_positive(f"ApproachConfig.{name}", getattr(self, name))
        for name in ("match_hold", "grasp_hold"):
            check_range(f"ApproachConfig.{name}", getattr(self, name), 0.0, 1e4)
        if self.d2 >= self.d1:
            raise ValueError(f"ApproachConfig.d2={self.d2} must be smaller than d1={self.d1}")


@dataclass(frozen=True)
class ApproachStatus:
    """Output of one :meth:`ApproachGuidance.update`.

    Attributes:
        phase: Current phase (after this update's transitions).
        reference: Tracker reference for this step.
        distance: Gripper point to grasp point (m).
        standoff: Current desired distance d (m).
        position_error: |x - x_d| (m).
        relative_speed: |gripper velocity - grasp point velocity| (m/s).
        attitude_error: Angle between R and R_d (rad).
        ready: True when the grasp conditions have held for ``grasp_hold``.
    """

    phase: Phase
    reference: ReferenceSample
    distance: float
    standoff: float
    position_error: float
    relative_speed: float
    attitude_error: float
    ready: bool


def _unit(v: np.ndarray) -> tuple[np.ndarray, float]:
    n = vec_norm(v)
    return (v / n if n > 0.0 else v), n


class ApproachGuidance:
    """Eq. 11 guidance with the three-phase logic (module doc).

    Args:
        model: Robot model (gripper point).
        config: Distances, rates and tolerances.
        grasp_point: Grasp point on the object, object (box) frame (m).
    """

    def __init__(self, model: CobotModel | None = None, config: ApproachConfig | None = None,
                 grasp_point: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        self.model = model or CobotModel()
        self.config = config or ApproachConfig()
        self.grasp_point = check_vector("grasp_point", grasp_point, 3)
        self._g_b = np.asarray(self.model.gripper_point, dtype=float)
        self.reset()

    def reset(self) -> None:
        """Back to MATCH, clearing hold timers."""
        self.phase = Phase.MATCH
        self.phase_start: dict[Phase, float] = {}
        self._hold_since: float | None = None

    # ------------------------------------------------------------ geometry
    def object_point(self, obj: BodyState) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Grasp point position, velocity and (centripetal) acceleration, inertial frame."""
        rot = obj.rotation
        w = obj.angular_velocity
        r = self.grasp_point
        wr = np.cross(w, r)
        return (obj.position + matvec(rot, r), obj.linear_velocity + matvec(rot, wr),
                matvec(rot, np.cross(w, wr)))

    def axes(self, robot: BodyState, x_g: np.ndarray, v_obj: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
        """``(v_hat, u_hat)`` of eq. 11, with the zero-velocity and parallel rules."""
        rot = robot.rotation
        s = robot.position - x_g
        v_hat, speed = _unit(v_obj)
        if speed < self.config.min_object_speed:
            u_hat, n = _unit(s)
            if n < 1e-9:
                u_hat = rot[:, 1]
            v_hat, n = _unit(rot[:, 0] - dot(rot[:, 0], u_hat) * u_hat)
            if n < 1e-6:
                v_hat, _ = _unit(rot[:, 2] - dot(rot[:, 2], u_hat) * u_hat)
            return v_hat, u_hat
        u_hat, n = _unit(s - dot(v_hat, s) * v_hat)
        if n < 1e-6:
            u_hat, n = _unit(rot[:, 1] - dot(rot[:, 1], v_hat) * v_hat)
            if n < 1e-6:
                u_hat, _ = _unit(rot[:, 2] - dot(rot[:, 2], v_hat) * v_hat)
        return v_hat, u_hat

    # -------------------------------------------------------------- update
    def _standoff(self, t: float) -> tuple[float, float, float]:
        """``(d, d', d'')`` for the current phase (trapezoidal rate in APPROACH)."""
        cfg = self.config
        if self.phase == Phase.MATCH:
            return cfg.d1, 0.0, 0.0
        if self.phase == Phase.APPROACH:
            tau = t - self.phase_start[Phase.APPROACH]
            length, acc = cfg.d1 - cfg.d2, cfg.approach_accel
            v = min(cfg.approach_speed, math.sqrt(length * acc))  # triangular if short
            t_acc = v / acc
            t_end = 2.0 * t_acc + (length - v * t_acc) / v
            if tau < t_acc:
                return cfg.d1 - 0.5 * acc * tau * tau, -acc * tau, -acc
            if tau < t_end - t_acc:
                return cfg.d1 - v * (tau - 0.5 * t_acc), -v, 0.0
            if tau < t_end:
                r = t_end - tau
                return cfg.d2 + 0.5 * acc * r * r, -acc * r, acc
            self._enter(Phase.GRASP, t)
        return cfg.d2, 0.0, 0.0

    def _enter(self, phase: Phase, t: float) -> None:
        self.phase = phase
        self.phase_start[phase] = t
        self._hold_since = None

    def _held(self, ok: bool, t: float, hold: float) -> bool:
        if not ok:
            self._hold_since = None
            return False
        if self._hold_since is None:
            self._hold_since = t
        return t - self._hold_since >= hold - 1e-9

    def update(self, t: float, robot: BodyState, obj: BodyState) -> ApproachStatus:
        """Phase logic and tracker reference for this control step.

        Args:
            t: Time (s), non-decreasing between calls.
            robot: Robot state (body frame at its CoM).
            obj: Object state (box frame), as measured.
        """
        cfg = self.config
        if Phase.MATCH not in self.phase_start:
            self.phase_start[Phase.MATCH] = t
        x_g, v_g, a_g = self.object_point(obj)
        v_hat, u_hat = self.axes(robot, x_g, obj.linear_velocity)
        rot_d = np.column_stack([v_hat, u_hat, np.cross(v_hat, u_hat)])
        d, d_rate, d_acc = self._standoff(t)
        x_d = x_g + d * u_hat - matvec(rot_d, self._g_b)
        v_d = v_g + d_rate * u_hat
        a_d = a_g + d_acc * u_hat
        q_d = matrix_to_quaternion_floats(rot_d)
        rot = robot.rotation
        grip = robot.position + matvec(rot, self._g_b)
        grip_v = robot.linear_velocity + matvec(rot, np.cross(robot.angular_velocity, self._g_b))
        distance = vec_norm(grip - x_g)
        pos_err = vec_norm(robot.position - x_d)
        vel_err = vec_norm(robot.linear_velocity - v_d)
        rel_speed = vec_norm(grip_v - v_g)
        att_err = attitude_angle(robot.quaternion.tolist(), q_d)
        ready = False
        if self.phase == Phase.MATCH:
            ok = (pos_err < cfg.match_position_tol and vel_err < cfg.match_velocity_tol
                  and att_err < cfg.match_attitude_tol)
            if self._held(ok, t, cfg.match_hold):
                self._enter(Phase.APPROACH, t)
        elif self.phase == Phase.GRASP:
            grip_err = vec_norm(grip - (x_g + cfg.d2 * u_hat))
            ok = (grip_err < cfg.grasp_position_tol and rel_speed < cfg.grasp_velocity_tol
                  and att_err < cfg.grasp_attitude_tol)
            ready = self._held(ok, t, cfg.grasp_hold)
        ref = ReferenceSample(tuple(x_d.tolist()), tuple(v_d.tolist()), tuple(a_d.tolist()),
                              q_d)
        return ApproachStatus(self.phase, ref, distance, d, pos_err, rel_speed, att_err, ready)

    def mark_grasped(self, t: float) -> None:
        """Record that the caller attached the object (phase DONE)."""
        self._enter(Phase.DONE, t)
