"""Velocity action mode: linear-velocity and body-rate demands tracked with feed-forward."""

from __future__ import annotations

import numpy as np
import pytest

from agents.policies.registry import make_scripted
from cobot_envs import registry


def _fly(action: np.ndarray, steps: int, **config: object) -> tuple[np.ndarray, dict]:
    env = registry.parallel_env("navigation", n_robots=1, action_mode="velocity", **config)
    obs, _ = env.reset(seed=1)
    for _ in range(steps):
        obs, *_ = env.step({"robot_0": action.astype(np.float32)})
    env.close()
    return obs["robot_0"], env.observation_slices


@pytest.mark.parametrize("hz", [(60, 0), (10, 10)])
def test_constant_demand_gives_that_velocity_and_rate(hz: tuple[int, int]) -> None:
    control, tracker = hz
    act = np.array([0.3, -0.2, 0.1, 0.0, 0.0, 0.4])
    obs, sl = _fly(act, 4 * control, control_hz=control, tracker_hz=tracker)
    # 4 s is ~10 time constants of the k_v = 2.4 /s velocity loop: no steady lag
    np.testing.assert_allclose(obs[sl["velocity"]], act[:3] * 0.5, atol=2e-3)
    np.testing.assert_allclose(obs[sl["angular_velocity"]], act[3:] * np.radians(45.0),
                               atol=5e-3)


def test_scales_are_config_fields() -> None:
    act = np.array([1.0, 0, 0, 0, 0, 0])
    obs, sl = _fly(act, 180, velocity_scale=0.2)
    assert obs[sl["velocity"]][0] == pytest.approx(0.2, abs=2e-3)
    with pytest.raises(ValueError, match="rate_scale"):
        registry.parallel_env("navigation", action_mode="velocity", rate_scale=-1.0)


def test_scripted_approach_succeeds_in_velocity_mode_at_10_hz() -> None:
    env = registry.parallel_env("approach", action_mode="velocity", control_hz=10, tracker_hz=10)
    policy = make_scripted("approach", env)
    wins = 0
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        infos: dict = {}
        while env.agents:
            act, _ = policy.predict(obs)
            obs, _, _, _, infos = env.step(act)
        wins += bool(infos["robot_0"]["success"])
    env.close()
    assert wins == 3
