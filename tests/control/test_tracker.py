"""6-DoF pose tracker: convergence, far goals, pose noise and an unmodelled load, on eq. 6 (RK4)
and in the pybullet world.

The 100-case numbers come from ``agents.control.studies.convergence_study(100)``;
here a seeded sample of 6 keeps the file fast.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.control.reference import HoldPose, make_sample
from agents.control.studies import (
    convergence_study,
    far_goal_study,
    load_study,
    noise_study,
)
from baselines.bench.tracker import bench_tracker
from cobot_envs.robots.allocation import allocate
from cobot_envs.robots.state import BodyState
from cobot_envs.robots.tracker import PoseTracker, TrackerGains


def test_gains_are_validated() -> None:
    with pytest.raises(ValueError, match="k_x"):
        TrackerGains(k_x=0.0)
    with pytest.raises(ValueError, match="speed_limit"):
        TrackerGains(speed_limit=-1.0)
    g = TrackerGains.from_bandwidth()
    assert g.k_x == pytest.approx(1.44) and g.k_r == pytest.approx(18.0)
    assert g.k_v == pytest.approx(2.4) and g.k_omega == pytest.approx(6.0)


def test_step_is_law_then_allocation_and_zero_at_the_reference() -> None:
    tracker = PoseTracker()
    state = BodyState(np.array([0.3, -0.1, 0.2]), np.array([0.1, 0.2, -0.3, 0.927]) /
                      np.linalg.norm([0.1, 0.2, -0.3, 0.927]), np.array([0.05, 0, 0]),
                      np.array([0.1, -0.2, 0.05]))
    ref = make_sample((0, 0, 0))
    out = tracker.step(state, ref)
    wrench, _, _ = tracker.wrench(state, ref)
    assert np.array_equal(out.u, allocate(tracker.model, wrench).u)
    assert np.array_equal(out.wrench, wrench)
    assert out.position_error == pytest.approx(np.linalg.norm(state.position))
    at_ref = BodyState(np.zeros(3), np.array([0, 0, 0, 1.0]), np.zeros(3), np.zeros(3))
    assert np.allclose(tracker.step(at_ref, ref).u, 0.0, atol=1e-15)


@pytest.mark.slow
def test_convergence_from_random_initial_conditions() -> None:
    res = convergence_study(n=6, seed=0, duration=20.0)
    assert res["all_converged"]
    assert res["t_converged_max"] < 12.0
    # log error norm (errors over 2 cm / 1 deg) decays at ~1.1 /s (position loop w_n = 1.2)
    assert 0.8 < res["rate_min"] <= res["rate_median"] < 1.6
    assert res["attitude_rate_median"] > 2.0
    assert res["u_max"] <= 1.0
    # the sample covers the large-error corner of the specification
    angles = [c["angle0_deg"] for c in res["cases"]]
    assert max(angles) > 120.0


@pytest.mark.slow
@pytest.mark.parametrize("control_hz", [50.0, 240.0])
def test_170_degree_error_with_30_deg_s_rate_converges(control_hz: float) -> None:
    from agents.control.studies import convergence_case

    axis = np.array([1.0, 1.0, 0.0]) / math.sqrt(2)
    q = np.concatenate([axis * math.sin(math.radians(85)), [math.cos(math.radians(85))]])
    rate = -np.array([0.0, 0.0, 1.0]) * math.radians(30)
    case = convergence_case(BodyState(np.array([2.0, 0, 0]), q, np.zeros(3), rate),
                            duration=20.0, control_hz=control_hz)
    assert case["converged"] and case["t_converged"] < 12.0
    assert case["final_position_error"] < 1e-5 and case["final_attitude_error_deg"] < 1e-4


@pytest.mark.slow
@pytest.mark.parametrize("gains", [TrackerGains(),
                                   TrackerGains(speed_limit=math.inf, rate_limit=math.inf)],
                         ids=["limited", "plain-eq9-10"])
def test_far_goal_without_overshoot_and_bounded_commands(gains: TrackerGains) -> None:
    res = far_goal_study(gains=gains, duration=35.0)
    assert res["u_max"] <= 1.0
    assert res["overshoot"] < 0.10
    assert res["final_position_error"] < 1e-3
    if gains.speed_limit is None:  # default: model limits respected, never saturates
        assert res["max_speed"] <= 0.5 + 1e-6 and res["max_rate_deg_s"] <= 45.0 + 1e-3
    else:  # plain law: the allocation saturates (reported), still no wind-up
        assert res["saturation_fraction"] > 0.0


def test_saturation_is_reported() -> None:
    tracker = PoseTracker(gains=TrackerGains(speed_limit=math.inf, rate_limit=math.inf))
    far = BodyState(np.array([50.0, 0, 0]), np.array([0, 0, 0, 1.0]), np.zeros(3), np.zeros(3))
    out = tracker.step(far, HoldPose((0, 0, 0)).sample(0.0))
    assert out.saturated and out.force_scale < 1.0 and np.max(np.abs(out.u)) <= 1.0
    assert tracker.saturation_fraction == 1.0


@pytest.mark.slow
def test_pose_noise_steady_state() -> None:
    res = noise_study(duration=20.0, settle=8.0)
    # 5 mm / 0.5 deg measurement noise -> sub-millimetre, ~0.1 deg true error
    assert res["rms_position_error"] < 2e-3 and res["max_position_error"] < 5e-3
    assert res["rms_attitude_error_deg"] < 0.2 and res["max_attitude_error_deg"] < 0.5
    assert res["u_max"] <= 1.0


def test_unmodelled_off_centre_load_stays_stable() -> None:
    res = load_study(duration=35.0, settle=25.0)
    assert res["stable"]
    assert res["transient_max_position_error"] < 0.3
    assert res["transient_max_attitude_error_deg"] < 60.0
    # zero gravity: no constant disturbance, so no steady-state offset even unmodelled
    assert res["max_position_error"] < 1e-3 and res["max_attitude_error_deg"] < 0.05


def test_bench_tracker_reports_median_and_p95() -> None:
    res = bench_tracker(n=300, warmup=20)
    for key in ("pd_so3_us", "allocation_us", "step_us"):
        assert 0.0 < res[key]["median"] <= res[key]["p95"]
