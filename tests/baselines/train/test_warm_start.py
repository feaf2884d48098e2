"""--init-from: a warm-started actor acts exactly like its source on the inputs they share."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.policies.learned import LearnedPolicy, WeightsError, shipped_weights  # noqa: E402
from baselines.train.sb3 import TrainConfig, make_vec_env  # noqa: E402
from baselines.train.warm_start import column_map, warm_start  # noqa: E402
from cobot_envs import registry  # noqa: E402

ENV = {"n_robots": 2, "action_mode": "setpoint", "control_hz": 10, "tracker_hz": 10,
       "k_neighbors": 1}


def test_column_map_matches_by_name_and_size() -> None:
    tgt = {"a": slice(0, 3), "neighbors": slice(3, 10), "t": slice(10, 11)}
    src = {"a": slice(0, 3), "neighbors": slice(3, 3), "t": slice(3, 4)}
    t, s, new, grown = column_map(tgt, src)
    assert t.tolist() == [0, 1, 2, 10] and s.tolist() == [0, 1, 2, 3] and new == ["neighbors"]
    assert grown == []


def test_column_map_keeps_the_leading_block_of_a_grown_slice() -> None:
    # a one-neighbour source (7 columns) in a three-neighbour target (21): nearest first
    src = {"a": slice(0, 3), "neighbors": slice(3, 10), "t": slice(10, 11)}
    tgt = {"a": slice(0, 3), "neighbors": slice(3, 24), "t": slice(24, 25)}
    t, s, new, grown = column_map(tgt, src)
    assert t.tolist() == [0, 1, 2, *range(3, 10), 24] and s.tolist() == list(range(11))
    assert new == [] and grown == ["neighbors"]
    # a slice that shrank starts from zero weights
    t, s, new, grown = column_map(src, tgt)
    assert t.tolist() == [0, 1, 2, 10] and new == ["neighbors"] and grown == []


def test_warm_start_reproduces_source_actions(tmp_path) -> None:
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.policies.learned import export_sb3

    cfg = TrainConfig(task="navigation", n_envs=1, env_config=ENV, init_from="navigation-1")
    venv = VecNormalize(make_vec_env(cfg), norm_obs=True, norm_reward=True, clip_obs=10.0)
    model = PPO("MlpPolicy", venv, device="cpu", n_steps=16, batch_size=16)
    env = registry.parallel_env("navigation", **ENV)
    info = warm_start(model, venv, shipped_weights("navigation-1"), env.observation_slices)
    assert info["new_slices"] == ["neighbors"] and info["copied_inputs"] == 31
    out = export_sb3(model, tmp_path / "w.safetensors", {"task": "navigation"}, vec_normalize=venv)
    warm, src = LearnedPolicy(out), LearnedPolicy(shipped_weights("navigation-1"))
    sl = env.observation_slices["neighbors"]
    obs, _ = env.reset(seed=3)
    for _ in range(5):
        a_warm, _ = warm.predict(obs)
        shared = {a: np.delete(o, np.arange(sl.start, sl.stop)) for a, o in obs.items()}
        a_src, _ = src.predict(shared)
        for agent in obs:
            np.testing.assert_allclose(a_warm[agent], a_src[agent], atol=1e-5)
        assert any(np.abs(a_src[a]).max() > 0.05 for a in obs)  # the policy does act
        obs, *_ = env.step(a_src)
    env.close()
    venv.close()


def test_warm_start_rejects_other_hidden_sizes(tmp_path) -> None:
    from stable_baselines3 import PPO

    cfg = TrainConfig(task="navigation", n_envs=1, env_config=ENV)
    venv = make_vec_env(cfg)
    model = PPO("MlpPolicy", venv, device="cpu", n_steps=16, batch_size=16,
                policy_kwargs={"net_arch": [32, 32]})
    env = registry.parallel_env("navigation", **ENV)
    with pytest.raises(WeightsError, match="hidden layers"):
        warm_start(model, None, shipped_weights("navigation-1"), env.observation_slices)
    env.close()
    venv.close()


def test_warm_start_refuses_a_phase_experts_file() -> None:
    """A file of several experts cannot silently become one PPO actor (its first expert)."""
    from stable_baselines3 import PPO

    from agents.policies.learned import WEIGHTS_DIR

    path = WEIGHTS_DIR / "studies" / "unload-phase-experts" / "policy.safetensors"
    cfg = TrainConfig(task="navigation", n_envs=1, env_config=ENV)
    venv = make_vec_env(cfg)
    model = PPO("MlpPolicy", venv, device="cpu", n_steps=16, batch_size=16)
    env = registry.parallel_env("navigation", **ENV)
    with pytest.raises(WeightsError, match="phase_experts.*6 experts"):
        warm_start(model, None, path, env.observation_slices)
    env.close()
    venv.close()


def test_warm_start_from_fewer_robots_keeps_the_nearest_neighbour_weights(tmp_path) -> None:
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.policies.learned import export_sb3

    def model_of(env_config):
        cfg = TrainConfig(task="navigation", n_envs=1, env_config=env_config)
        venv = VecNormalize(make_vec_env(cfg), norm_obs=True, norm_reward=True, clip_obs=10.0)
        return PPO("MlpPolicy", venv, device="cpu", n_steps=16, batch_size=16, seed=1), venv

    two = {**ENV, "k_neighbors": 3}  # 2 robots: 1 neighbour in the observation
    three = {**ENV, "n_robots": 3, "k_neighbors": 3}  # 2 neighbours
    model, venv = model_of(two)
    src_file = export_sb3(model, tmp_path / "two.safetensors",
                          {"task": "navigation", "config": {"env_config": two}}, vec_normalize=venv)
    model3, venv3 = model_of(three)
    env = registry.parallel_env("navigation", **three)
    info = warm_start(model3, venv3, src_file, env.observation_slices)
    assert info["grown_slices"] == ["neighbors"] and info["new_slices"] == []
    warm = LearnedPolicy(export_sb3(model3, tmp_path / "three.safetensors", {"task": "navigation"},
                                    vec_normalize=venv3))
    src = LearnedPolicy(src_file)
    sl = env.observation_slices["neighbors"]
    width = (sl.stop - sl.start) // 2
    obs, _ = env.reset(seed=4)
    a_warm, _ = warm.predict(obs)
    # the source sees the nearest neighbour only: the second block removed
    a_src, _ = src.predict({a: np.delete(o, np.arange(sl.start + width, sl.stop))
                            for a, o in obs.items()})
    for agent in obs:
        np.testing.assert_allclose(a_warm[agent], a_src[agent], atol=1e-5)
    env.close()
    venv.close()
    venv3.close()
