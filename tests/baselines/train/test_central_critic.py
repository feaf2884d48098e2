"""Centralised critic: the critic sees the global state, the (exported) actor does not."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import torch as th  # noqa: E402

from agents.policies.learned import LearnedPolicy, export_sb3  # noqa: E402
from baselines.train.sb3 import TrainConfig, make_vec_env  # noqa: E402

ENV = {"n_robots": 2, "action_mode": "setpoint", "control_hz": 10, "tracker_hz": 10}


def _model(cfg: TrainConfig):  # noqa: ANN202
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from baselines.train.central_critic import CentralCriticPolicy

    venv = VecNormalize(make_vec_env(cfg), norm_obs=True, norm_reward=True, clip_obs=10.0)
    model = PPO(CentralCriticPolicy, venv, device="cpu", n_steps=32, batch_size=32, n_epochs=2,
                policy_kwargs={"actor_dim": venv.venv.actor_dim}, seed=0)
    return model, venv


def test_slots_observe_own_observation_then_state() -> None:
    cfg = TrainConfig(task="navigation", n_envs=1, env_config=ENV, central_critic=True)
    vec = make_vec_env(cfg)
    obs = vec.reset()
    inner = vec.venv
    env = inner.envs[0]
    assert obs.shape == (2, inner.actor_dim + env.state_space.shape[0])
    np.testing.assert_array_equal(obs[0, inner.actor_dim:], env.state())
    np.testing.assert_array_equal(obs[1, inner.actor_dim:], env.state())
    assert not np.array_equal(obs[0, : inner.actor_dim], obs[1, : inner.actor_dim])
    vec.close()


def test_actor_ignores_the_state_the_critic_reads_it(tmp_path) -> None:
    cfg = TrainConfig(task="navigation", n_envs=1, env_config=ENV, central_critic=True)
    model, venv = _model(cfg)
    model.learn(64)
    obs = venv.normalize_obs(venv.get_original_obs())
    k = venv.venv.actor_dim
    moved = obs.copy()
    moved[:, k:] += 3.0
    pol = model.policy
    with th.no_grad():
        a0 = pol.get_distribution(th.as_tensor(obs)).distribution.mean
        a1 = pol.get_distribution(th.as_tensor(moved)).distribution.mean
        v0, v1 = pol.predict_values(th.as_tensor(obs)), pol.predict_values(th.as_tensor(moved))
    assert th.equal(a0, a1)
    assert not th.allclose(v0, v1)
    # the exported actor is the decentralised one: own observation in, same action out
    path = export_sb3(model, tmp_path / "p.safetensors", {"task": "navigation"}, venv)
    actor = LearnedPolicy(path)
    assert actor.observation_dim == k
    raw = venv.get_original_obs()
    mine, _ = actor.predict(raw[:, :k])
    np.testing.assert_allclose(mine, np.clip(a0.numpy(), -1, 1), atol=1e-5)
    venv.close()


def test_central_critic_needs_several_robots() -> None:
    with pytest.raises(ValueError, match="central_critic"):
        TrainConfig(task="navigation", env_config={"n_robots": 1}, central_critic=True)
