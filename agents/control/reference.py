"""Smooth pose references: minimum-jerk position, geodesic slerp attitude.

A reference is anything with ``sample(t) -> ReferenceSample`` (the type lives beside the
tracker, :class:`cobot_envs.robots.tracker.ReferenceSample`). A sample holds
the full desired state the tracker needs: ``x_d, v_d, a_d`` (inertial frame)
and ``q_d, w_d, wdot_d`` (rates in the desired body frame, as in eq. 10).

:class:`MinJerkPose` moves rest-to-rest from one pose to another: the
position follows ``x0 + (x1 - x0) s(tau)`` and the attitude the geodesic
``q0 (x) exp(s(tau) theta a / 2)`` (slerp along the shortest arc), with the
same minimum-jerk time law ``s = 10 tau^3 - 15 tau^4 + 6 tau^5``,
``tau = (t - t0) / T``. The duration ``T`` is the shortest one that keeps
the peaks within the limits (min-jerk peaks: ``s' = 15/8``, ``s'' = 10/sqrt(3)``
per unit ``tau``):

* speed ``1.875 D / T <= max_speed`` and rate ``1.875 theta / T <= max_rate``
  (defaults: the model's ``max_speed`` 0.5 m/s and ``max_rate`` 45 deg/s,
  Astrobee's flight limits, docs/architecture.md#physical-defaults-and-their-sources);
* acceleration ``5.774 D / T^2 <= max_acceleration`` and the same for the
  angular acceleration (defaults: half of the force ball over the mass and
  half of the torque ball over the largest principal inertia, which leaves the
  other half of the authority to the feedback).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from cobot_envs.geometry import Quat, Vec3
from cobot_envs.geometry import quat_product as quat_multiply
from cobot_envs.robots.cobot import CobotModel
from cobot_envs.robots.tracker import ReferenceSample
from cobot_envs.validation import check_positive, check_vector

_ZERO: Vec3 = (0.0, 0.0, 0.0)  # a default of make_sample
_S1 = 1.875  # peak of ds/dtau for minimum jerk
_S2 = 10.0 / math.sqrt(3.0)  # peak of |d2s/dtau2|


def _vec3(name: str, v: Sequence[float]) -> Vec3:
    a = check_vector(name, v, 3)
    return (float(a[0]), float(a[1]), float(a[2]))


def _unit_quat(name: str, q: Sequence[float]) -> Quat:
    a = check_vector(name, q, 4)
    n = float(np.linalg.norm(a))
    if not 0.5 < n < 1.5:
        raise ValueError(f"{name} must be a unit quaternion (x, y, z, w), norm is {n}")
    a = a / n
    return (float(a[0]), float(a[1]), float(a[2]), float(a[3]))


def make_sample(position: Sequence[float], quaternion: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
                velocity: Sequence[float] = _ZERO, acceleration: Sequence[float] = _ZERO,
                angular_velocity: Sequence[float] = _ZERO,
                angular_acceleration: Sequence[float] = _ZERO) -> ReferenceSample:
    """A validated :class:`ReferenceSample` from any numeric sequences."""
    return ReferenceSample(_vec3("position", position), _vec3("velocity", velocity),
                           _vec3("acceleration", acceleration),
                           _unit_quat("quaternion", quaternion),
                           _vec3("angular_velocity", angular_velocity),
                           _vec3("angular_acceleration", angular_acceleration))


class HoldPose:
    """A constant set-point (a step reference when far from the robot)."""

    def __init__(self, position: Sequence[float],
                 quaternion: Sequence[float] = (0.0, 0.0, 0.0, 1.0)) -> None:
        self._sample = make_sample(position, quaternion)
        self.duration = 0.0

    def sample(self, t: float) -> ReferenceSample:  # noqa: ARG002 - constant
        """The set-point, whatever ``t``."""
        return self._sample


def min_jerk(tau: float) -> tuple[float, float, float]:
    """``(s, ds/dtau, d2s/dtau2)`` of the minimum-jerk law, clamped to [0, 1]."""
    if tau <= 0.0:
        return 0.0, 0.0, 0.0
    if tau >= 1.0:
        return 1.0, 0.0, 0.0
    t2 = tau * tau
    t3 = t2 * tau
    return (t3 * (10.0 - 15.0 * tau + 6.0 * t2), 30.0 * t2 * (1.0 - 2.0 * tau + t2),
            60.0 * tau * (1.0 - 3.0 * tau + 2.0 * t2))


def _relative_rotation(q0: Quat, q1: Quat) -> tuple[float, Vec3]:
    """Angle in [0, pi] and unit axis (in q0's frame) of the shortest rotation q0 -> q1."""
    x0, y0, z0, w0 = q0
    rel = quat_multiply((-x0, -y0, -z0, w0), q1)
    if rel[3] < 0.0:
        rel = (-rel[0], -rel[1], -rel[2], -rel[3])
    sn = math.sqrt(rel[0] ** 2 + rel[1] ** 2 + rel[2] ** 2)
    angle = 2.0 * math.atan2(sn, rel[3])
    if sn < 1e-12:
        return 0.0, (1.0, 0.0, 0.0)
    return angle, (rel[0] / sn, rel[1] / sn, rel[2] / sn)


class MinJerkPose:
    """Rest-to-rest minimum-jerk position and geodesic-slerp attitude (module doc).

    Args:
        start_position, start_quaternion: Initial pose.
        goal_position, goal_quaternion: Final pose.
        model: Source of the default limits.
        t0: Start time (s).
        max_speed, max_rate, max_acceleration, max_angular_acceleration: Limits
            overriding the model defaults (m/s, rad/s, m/s^2, rad/s^2).
        duration: Fixed duration (s); must respect the limits if given.

    Raises:
        ValueError: On a bad input or a ``duration`` shorter than the limits allow.
    """

    def __init__(self, start_position: Sequence[float], start_quaternion: Sequence[float],
                 goal_position: Sequence[float], goal_quaternion: Sequence[float], *,
                 model: CobotModel | None = None, t0: float = 0.0,
                 max_speed: float | None = None, max_rate: float | None = None,
                 max_acceleration: float | None = None,
                 max_angular_acceleration: float | None = None,
                 duration: float | None = None) -> None:
        model = model or CobotModel()
        self.p0 = _vec3("start_position", start_position)
        self.p1 = _vec3("goal_position", goal_position)
        self.q0 = _unit_quat("start_quaternion", start_quaternion)
        self.q1 = _unit_quat("goal_quaternion", goal_quaternion)
        self.t0 = float(t0)
        v_max = model.max_speed if max_speed is None else max_speed
        w_max = model.max_rate if max_rate is None else max_rate
        a_max = (0.5 * model.force_ball_radius / model.mass
                 if max_acceleration is None else max_acceleration)
        j_max = float(np.max(np.linalg.eigvalsh(model.inertia_matrix)))
        al_max = (0.5 * model.torque_ball_radius / j_max
                  if max_angular_acceleration is None else max_angular_acceleration)
        for name, val in (("max_speed", v_max), ("max_rate", w_max),
                          ("max_acceleration", a_max), ("max_angular_acceleration", al_max)):
            check_positive(f"MinJerkPose.{name}", val)
        self.delta = tuple(b - a for a, b in zip(self.p0, self.p1, strict=True))
        self.distance = math.sqrt(sum(d * d for d in self.delta))
        self.angle, self.axis = _relative_rotation(self.q0, self.q1)
        t_min = max(_S1 * self.distance / v_max, _S1 * self.angle / w_max,
                    math.sqrt(_S2 * self.distance / a_max), math.sqrt(_S2 * self.angle / al_max))
        if duration is None:
            self.duration = t_min
        else:
            check_positive("MinJerkPose.duration", duration)
            if duration < t_min * (1.0 - 1e-9):
                raise ValueError(f"MinJerkPose.duration={duration} is shorter than the "
                                 f"{t_min:.3f} s the speed/rate/acceleration limits allow")
            self.duration = float(duration)
        self.end_time = self.t0 + self.duration

    def sample(self, t: float) -> ReferenceSample:
        """Desired pose, twist and acceleration at time ``t`` (held at the ends)."""
        if self.duration <= 0.0:
            tau, inv_t = (1.0 if t >= self.t0 else 0.0), 0.0
        else:
            inv_t = 1.0 / self.duration
            tau = (t - self.t0) * inv_t
        s, ds, dds = min_jerk(tau)
        ds *= inv_t
        dds *= inv_t * inv_t
        dx, dy, dz = self.delta
        x0, y0, z0 = self.p0
        half = 0.5 * s * self.angle
        sh = math.sin(half)
        ax, ay, az = self.axis
        q = quat_multiply(self.q0, (sh * ax, sh * ay, sh * az, math.cos(half)))
        w = ds * self.angle
        al = dds * self.angle
        return ReferenceSample((x0 + s * dx, y0 + s * dy, z0 + s * dz),
                               (ds * dx, ds * dy, ds * dz), (dds * dx, dds * dy, dds * dz), q,
                               (w * ax, w * ay, w * az), (al * ax, al * ay, al * az))


class WaypointPath:
    """Rest-to-rest :class:`MinJerkPose` segments through a list of poses.

    Args:
        poses: ``[(position, quaternion), ...]``; the first is the start pose.
        model: Source of the default limits.
        t0: Start time (s).
        dwell: Rest at each intermediate waypoint (s).
        **limits: Passed to every :class:`MinJerkPose` (max_speed, ...).
    """

    def __init__(self, poses: Sequence[tuple[Sequence[float], Sequence[float]]], *,
                 model: CobotModel | None = None, t0: float = 0.0, dwell: float = 0.0,
                 **limits: float) -> None:
        if len(poses) < 2:
            raise ValueError(f"WaypointPath.poses needs at least 2 poses, got {len(poses)}")
        if dwell < 0.0:
            raise ValueError(f"WaypointPath.dwell must be >= 0, got {dwell}")
        self.segments: list[MinJerkPose] = []
        t = float(t0)
        for (pa, qa), (pb, qb) in zip(poses[:-1], poses[1:], strict=True):
            seg = MinJerkPose(pa, qa, pb, qb, model=model, t0=t, **limits)
            self.segments.append(seg)
            t = seg.end_time + dwell
        self.t0 = float(t0)
        self.end_time = self.segments[-1].end_time
        self.duration = self.end_time - self.t0

    def sample(self, t: float) -> ReferenceSample:
        """Sample of the segment active at ``t``."""
        for seg in self.segments:
            if t < seg.end_time:
                return seg.sample(t)
        return self.segments[-1].sample(t)
