"""BatchedParallelEnv: world ``b`` of a batch reproduces a single env reset with ``seed + b``,
bitwise, through resets and per-robot termination; bad input is refused by name."""

from __future__ import annotations

import numpy as np
import pytest

import cobot_envs
from cobot_envs.envs.batched import BatchedParallelEnv

CONFIG = {"n_robots": 2, "action_mode": "velocity", "control_hz": 20, "tracker_hz": 20,
          "max_seconds": 1.5}
KEYS = ("success", "robot_collisions", "cost")


def _single(seed: int, actions: np.ndarray, config: dict, task: str = "navigation"
            ) -> list[tuple]:
    """The single env's rollout (observation rows, rewards, ends, infos) with resets."""
    env = cobot_envs.parallel_env(task, info_schema="numeric", **config)
    obs, _ = env.reset(seed=seed)
    agents = env.possible_agents
    rows = np.stack([obs[a] for a in agents])
    out = []
    for act in actions:
        live = list(env.agents)
        obs, rew, term, trunc, infos = env.step({a: act[j] for j, a in enumerate(agents)
                                                 if a in live})
        for j, a in enumerate(agents):
            if a in obs:
                rows[j] = obs[a]
        ended = not env.agents
        out.append((rows.copy(), [rew.get(a, 0.0) for a in agents],
                    ended and any(term.values()), ended and any(trunc.values()),
                    [[infos[a][k] if a in infos else 0.0 for a in agents] for k in KEYS]))
        if ended:
            obs, _ = env.reset()
            rows = np.stack([obs[a] for a in agents])
    return out


@pytest.mark.parametrize("task,extra,compiled", [
    ("navigation", {}, True),
    ("navigation", {"physics_hz": 60}, True),
    ("navigation", {"finish_at_goal": True, "goal_tolerance": 0.6}, True),
    ("navigation", {"finish_at_goal": True, "goal_tolerance": 0.6, "physics_hz": 60}, True),
    ("navigation", {"action_mode": "setpoint"}, True),
    ("navigation", {"tracker_hz": 40}, False),
    ("navigation", {"tracker_hz": 60, "physics_hz": 60, "action_mode": "setpoint"}, False),
    ("transport", {"control_hz": 10, "tracker_hz": 10}, True),
    ("transport", {"control_hz": 10, "tracker_hz": 10, "physics_hz": 60}, True)])
def test_each_world_is_the_single_env(task: str, extra: dict, compiled: bool) -> None:
    config = {**CONFIG, **extra}
    k, steps = 3, 70  # at most 30 steps an episode: two resets in every world
    rng = np.random.default_rng(5)
    actions = rng.uniform(-1.2, 1.2, (steps, k, 2, 6))  # beyond the box: clipped alike
    batch = BatchedParallelEnv(task, k, info_keys=KEYS, **config)
    assert batch.stepper.compiled is compiled  # one tracker interval a step: the compiled pass
    batch.reset(seed=40)
    got = []
    for t in range(steps):
        batch.step(actions[t])
        got.append((batch.obs.copy(), batch.rewards.copy(), batch.terminated.copy(),
                    batch.truncated.copy(), {key: batch.info[key].copy() for key in KEYS}))
        ended = batch.terminated | batch.truncated
        if ended.any():
            batch.reset(mask=ended)
    ends = 0
    for b in range(k):
        want = _single(40 + b, actions[:, b], config, task)
        for t, (obs, rew, term, trunc, info) in enumerate(want):
            g_obs, g_rew, g_term, g_trunc, g_info = got[t]
            assert np.array_equal(g_obs[b], obs), (b, t)
            assert g_rew[b].tolist() == rew, (b, t)
            assert (bool(g_term[b]), bool(g_trunc[b])) == (term, trunc), (b, t)
            for j, key in enumerate(KEYS):
                assert g_info[key][b].tolist() == info[j], (b, t, key)
            ends += term or trunc
    assert ends >= 2 * k  # the resets were exercised
    batch.close()


def test_bad_input_is_named() -> None:
    with pytest.raises(ValueError, match="num_envs"):
        BatchedParallelEnv("navigation", 0, **CONFIG)
    with pytest.raises(ValueError, match="info_keys.*'at_goal'.*'transport'"):
        BatchedParallelEnv("transport", 1, info_keys=("at_goal",), **CONFIG)
    with pytest.raises(ValueError, match="info_keys.*'nope'"):
        BatchedParallelEnv("navigation", 1, info_keys=("nope",), **CONFIG)
    batch = BatchedParallelEnv("navigation", 2, **CONFIG)
    batch.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions must have shape \(2, 2, 6\)"):
        batch.step(np.zeros((2, 6)))
    batch.close()


def test_step_arrays_is_step() -> None:
    """The single env's array step and dict step are one step: the same numbers, bitwise,
    finishers and the numeric info keys included, whatever the info schema."""
    config = {**CONFIG, "physics_hz": 60, "finish_at_goal": True, "goal_tolerance": 1.0,
              "attitude_tolerance": 3.2, "speed_tolerance": 2.0}
    rng = np.random.default_rng(3)
    actions = rng.uniform(-1.2, 1.2, (120, 2, 6))
    by_dict = cobot_envs.parallel_env("navigation", info_schema="numeric", **config)
    by_rows = cobot_envs.parallel_env("navigation", **config)  # default schema: numeric rows
    by_dict.reset(seed=9)
    by_rows.reset(seed=9)
    agents = by_dict.possible_agents
    finished = 0
    for act in actions:
        live = list(by_dict.agents)
        obs, rew, term, trunc, infos = by_dict.step({a: act[j] for j, a in enumerate(agents)
                                                     if a in live})
        act = act.copy()
        act[[j for j, a in enumerate(agents) if a not in live]] = np.nan  # ignored rows
        res = by_rows.step_arrays(act, KEYS)
        assert res.live.tolist() == [a in live for a in agents]
        for j, a in enumerate(agents):
            if a in live:
                assert np.array_equal(res.obs[j], obs[a])
                assert res.rewards[j] == rew[a] and bool(res.terminated[j]) == term[a]
                assert [res.info[k, j] for k in range(len(KEYS))] == [infos[a][k] for k in KEYS]
                assert res.truncated == trunc[a]
            else:
                assert res.rewards[j] == 0.0 and not res.info[:, j].any()
        finished += int(res.terminated.sum()) if by_dict.agents else 0  # alone
        assert res.ended == (not by_dict.agents) and by_rows.agents == by_dict.agents
        if res.ended:  # both continue their own generators: the same next episode
            by_dict.reset()
            by_rows.reset()
    assert finished >= 2  # robots finished alone (the others went on)
    with pytest.raises(ValueError, match="info_keys.*'nope'"):
        by_rows.step_arrays(np.zeros((2, 6)), ("nope",))
    by_dict.close()
    by_rows.close()


def test_bad_array_actions_are_named() -> None:
    env = cobot_envs.parallel_env("navigation", **CONFIG)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"step_arrays: actions must have shape \(2, 6\)"):
        env.step_arrays(np.zeros((3, 6)))
    with pytest.raises(ValueError, match="action for agent 'robot_1' is not finite at index 2"):
        env.step_arrays(np.array([[0.0] * 6, [0.0, 0.0, np.inf, 0.0, 0.0, 0.0]]))
    with pytest.raises(ValueError, match="shape"):
        env.step_arrays(np.full((2, 6), "1"))
    env.close()
    batch = BatchedParallelEnv("navigation", 2, **CONFIG)
    batch.reset(seed=0)
    bad = np.zeros((2, 2, 6))
    bad[1, 0, 4] = np.nan
    with pytest.raises(ValueError, match="world 1, action for agent 'robot_0' is not finite"):
        batch.step(bad)
    assert [e._step_count for e in batch.envs] == [0, 0]  # checked before any world moved
    batch.close()
