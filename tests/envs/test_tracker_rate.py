"""Setpoint mode's tracker rate: validated, equal to the physics rate by default, held in between."""

from __future__ import annotations

import numpy as np
import pytest

from cobot_envs import registry


def _rollout(**config: object) -> np.ndarray:
    env = registry.parallel_env("navigation", n_robots=1, action_mode="setpoint", control_hz=10,
                                **config)
    obs, _ = env.reset(seed=3)
    out = []
    for k in range(15):
        act = {a: np.full(6, 0.3 if k < 10 else -0.2, dtype=np.float32) for a in env.agents}
        obs, *_ = env.step(act)
        out.append(obs["robot_0"])
    env.close()
    return np.array(out)


def test_tracker_at_physics_rate_is_the_default() -> None:
    assert np.array_equal(_rollout(), _rollout(tracker_hz=240))


def test_held_commands_change_the_flight_slightly_not_qualitatively() -> None:
    fast, held = _rollout(), _rollout(tracker_hz=60)
    assert not np.array_equal(fast, held)  # commands are really held between updates
    pos = slice(0, 3)
    # both fly the same setpoints: positions agree to a few centimetres over 1.5 s
    assert np.abs(fast[:, pos] - held[:, pos]).max() < 0.05
    assert np.abs(held[-1, pos] - held[0, pos]).max() > 0.1  # and the robot really moved


@pytest.mark.parametrize("hz", [7, 50, 480, -60])
def test_bad_tracker_rate_names_the_field(hz: int) -> None:
    with pytest.raises(ValueError, match="tracker_hz"):
        registry.parallel_env("navigation", n_robots=1, action_mode="setpoint", control_hz=10,
                              tracker_hz=hz)


@pytest.mark.parametrize("hz", [240, 60, 10])
def test_goal_as_setpoint_reaches_the_goal_at_every_tracker_rate(hz: int) -> None:
    """Sending the goal (clipped) as the setpoint is enough at any tracker rate: the hold
    loop keeps the PD + SO(3) tracker stable down to one update per 10 Hz step."""
    env = registry.parallel_env("navigation", n_robots=1, action_mode="setpoint", control_hz=10,
                                tracker_hz=hz)
    sl = env.observation_slices
    wins = 0
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        infos: dict = {}
        while env.agents:
            o = obs["robot_0"]
            act = np.clip(np.concatenate([o[sl["goal_position"]], o[sl["goal_attitude"]] / 0.5]),
                          -1.0, 1.0)
            obs, _, _, _, infos = env.step({"robot_0": act})
        wins += bool(infos["robot_0"]["success"]) and infos["robot_0"]["time"] < 15.0
    env.close()
    assert wins == 3
