"""Minimum-jerk / slerp references (agents.control.reference)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from agents.control.reference import HoldPose, MinJerkPose, WaypointPath, make_sample, min_jerk
from cobot_envs.robots.cobot import CobotModel
from cobot_envs.robots.laws import attitude_angle

Q1 = tuple(Rotation.from_rotvec([0.3, -1.2, 2.0]).as_quat())


def test_min_jerk_law() -> None:
    assert min_jerk(0.0) == (0.0, 0.0, 0.0) and min_jerk(1.0) == (1.0, 0.0, 0.0)
    assert min_jerk(0.5)[0] == pytest.approx(0.5) and min_jerk(0.5)[1] == pytest.approx(1.875)


def test_limits_from_the_model_and_ends_at_rest() -> None:
    model = CobotModel()
    ref = MinJerkPose((0, 0, 0), (0, 0, 0, 1), (3.0, -1.0, 0.5), Q1, model=model)
    ts = np.linspace(-1.0, ref.duration + 1.0, 4001)
    samples = [ref.sample(t) for t in ts]
    speed = max(np.linalg.norm(s.velocity) for s in samples)
    rate = max(np.linalg.norm(s.angular_velocity) for s in samples)
    assert speed <= model.max_speed * (1 + 1e-9) and rate <= model.max_rate * (1 + 1e-9)
    assert max(speed / model.max_speed, rate / model.max_rate) == pytest.approx(1.0, rel=1e-3)
    end = ref.sample(ref.duration + 5.0)
    assert end.position == pytest.approx((3.0, -1.0, 0.5))
    assert attitude_angle(end.quaternion, Q1) < 1e-9
    assert end.velocity == (0.0, 0.0, 0.0) and end.angular_velocity == (0.0, 0.0, 0.0)


def test_derivatives_are_consistent() -> None:
    ref = MinJerkPose((0, 0, 0), (0, 0, 0, 1), (1.0, 2.0, -0.5), Q1)
    h = 1e-5
    for t in np.linspace(0.1, ref.duration - 0.1, 7):
        a, b, c = ref.sample(t - h), ref.sample(t), ref.sample(t + h)
        assert np.allclose((np.array(c.position) - a.position) / (2 * h), b.velocity, atol=1e-8)
        assert np.allclose((np.array(c.velocity) - a.velocity) / (2 * h), b.acceleration,
                           atol=1e-7)
        # body rate of the desired frame: R^T R' = S(w_d)
        ra, rc = Rotation.from_quat(a.quaternion), Rotation.from_quat(c.quaternion)
        w_fd = (ra.inv() * rc).as_rotvec() / (2 * h)
        assert np.allclose(w_fd, b.angular_velocity, atol=1e-7)
        assert np.allclose((np.array(c.angular_velocity) - a.angular_velocity) / (2 * h),
                           b.angular_acceleration, atol=1e-7)


def test_duration_validation_waypoints_and_hold() -> None:
    with pytest.raises(ValueError, match="duration"):
        MinJerkPose((0, 0, 0), (0, 0, 0, 1), (5, 0, 0), (0, 0, 0, 1), duration=1.0)
    with pytest.raises(ValueError, match="max_speed"):
        MinJerkPose((0, 0, 0), (0, 0, 0, 1), (5, 0, 0), (0, 0, 0, 1), max_speed=-1.0)
    with pytest.raises(ValueError, match="quaternion"):
        make_sample((0, 0, 0), (0, 0, 0, 0))
    path = WaypointPath([((0, 0, 0), (0, 0, 0, 1)), ((1, 0, 0), (0, 0, 0, 1)),
                         ((1, 1, 0), Q1)], dwell=2.0)
    t_mid = path.segments[0].end_time + 1.0
    assert path.sample(t_mid).position == pytest.approx((1.0, 0.0, 0.0))
    assert path.sample(path.end_time).position == pytest.approx((1.0, 1.0, 0.0))
    assert HoldPose((1, 2, 3)).sample(math.pi).position == (1.0, 2.0, 3.0)
