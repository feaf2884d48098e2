"""Allocation: exact inside the polytope, |u| <= 1 always, torque first when saturated."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cobot_envs.robots.allocation import allocate
from cobot_envs.robots.cobot import CobotModel

MODEL = CobotModel()
wrenches = st.lists(st.floats(-60, 60, allow_nan=False), min_size=6, max_size=6).map(np.array)


def test_exact_inside_polytope() -> None:
    rng = np.random.default_rng(0)
    for _ in range(200):
        u = rng.uniform(-1, 1, 6)
        w = MODEL.actuation_matrix @ u
        res = allocate(MODEL, w)
        assert not res.saturated
        np.testing.assert_allclose(MODEL.actuation_matrix @ res.u, w, atol=1e-10)


@settings(max_examples=300, deadline=None)
@given(wrenches)
def test_never_exceeds_unit_and_keeps_directions(w: np.ndarray) -> None:
    res = allocate(MODEL, w)
    assert np.max(np.abs(res.u)) <= 1.0 + 1e-12
    out = MODEL.actuation_matrix @ res.u
    np.testing.assert_allclose(out[:3], res.force_scale * w[:3], atol=1e-8)
    np.testing.assert_allclose(out[3:], res.torque_scale * w[3:], atol=1e-8)
    if res.saturated:
        # torque first: force is only reduced while the full torque is delivered
        assert res.torque_scale == pytest.approx(1.0) or res.force_scale == 0.0
        # and the scaled solution touches the boundary (no needless reduction)
        assert np.max(np.abs(res.u)) == pytest.approx(1.0, abs=1e-9)


def test_force_ball_is_reachable_exactly() -> None:
    for d in np.eye(3):
        res = allocate(MODEL, np.r_[d * MODEL.force_ball_radius * 0.999, 0, 0, 0])
        assert not res.saturated


def test_bad_wrench_raises() -> None:
    with pytest.raises(ValueError, match="shape"):
        allocate(MODEL, np.zeros(5))
    with pytest.raises(ValueError, match="index 2"):
        allocate(MODEL, np.array([0, 0, np.nan, 0, 0, 0]))
