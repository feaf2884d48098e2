"""``--marl obs_norm=true``: frozen statistics, normalised adapter rows, an actor exported with them."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

needs_benchmarl = pytest.mark.skipif(importlib.util.find_spec("benchmarl") is None,
                                     reason="needs the marl extra")
NAV = {"n_robots": 3, "action_mode": "velocity", "control_hz": 20, "tracker_hz": 20,
       "max_seconds": 2.0}


@needs_benchmarl
def test_statistics_are_seeded_floored_and_normalise_the_adapter_rows():
    import torch

    from agents.policies.learned import normalise_observations
    from baselines.marl import obs_norm
    from baselines.marl.env import CLIP, CobotTorchEnv

    stats = obs_norm.observation_statistics("navigation", NAV, seed=7, num_envs=2, steps=30)
    again = obs_norm.observation_statistics("navigation", NAV, seed=7, num_envs=2, steps=30)
    other = obs_norm.observation_statistics("navigation", NAV, seed=8, num_envs=2, steps=30)
    for key in obs_norm.KEYS:
        np.testing.assert_array_equal(stats[key], again[key])
        assert stats[key].dtype == np.float32
    assert not np.array_equal(stats["obs_mean"], other["obs_mean"])
    assert stats["obs_var"].min() >= obs_norm.VARIANCE_FLOOR * (1 - 1e-6)
    assert stats["obs_var"].max() > 10 * obs_norm.VARIANCE_FLOOR  # positions move
    # the own-position block (metres along the module) is centred by its mean (~8-10 m)
    assert stats["obs_mean"][0] > 5.0

    raw = CobotTorchEnv("navigation", NAV, num_envs=2, seed=3)
    norm = CobotTorchEnv("navigation", NAV, num_envs=2, seed=3, obs_statistics=stats)
    a, b = raw.reset(), norm.reset()
    want = normalise_observations(a["robot", "observation"].numpy(), stats["obs_mean"],
                                  stats["obs_var"], CLIP)
    np.testing.assert_allclose(b["robot", "observation"].numpy(), want, rtol=1e-6, atol=1e-6)
    state = normalise_observations(a["state"].numpy(), stats["state_mean"], stats["state_var"],
                                   CLIP)
    np.testing.assert_allclose(b["state"].numpy(), state, rtol=1e-6, atol=1e-6)
    assert np.abs(b["robot", "observation"].numpy()).max() <= CLIP
    act = torch.zeros(2, 3, 6)
    td_a = raw.step(a.set(("robot", "action"), act))
    td_b = norm.step(b.set(("robot", "action"), act.clone()))
    np.testing.assert_array_equal(td_a["next", "robot", "reward"].numpy(),
                                  td_b["next", "robot", "reward"].numpy())  # rewards untouched
    with pytest.raises(ValueError, match=r"obs_statistics\['obs_mean'\] must have shape"):
        CobotTorchEnv("navigation", NAV, num_envs=1,
                      obs_statistics={**stats, "obs_mean": stats["obs_mean"][:3]})


@pytest.mark.slow
@needs_benchmarl
def test_normalised_run_exports_the_normaliser_and_resumes_with_it(tmp_path):
    import torch
    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from agents.policies.learned import LearnedPolicy, normalise_observations
    from baselines.marl import obs_norm
    from baselines.marl.benchmarl import MarlConfig, build_experiment, newest_checkpoint, train_benchmarl
    from baselines.marl.env import CLIP

    cfg = MarlConfig(task="navigation", env_config=NAV, frames=100, n_envs=2, out=str(tmp_path),
                     frames_per_batch=100, minibatch_size=50, minibatch_iters=2, hidden=[16, 16],
                     checkpoint_every=100, obs_norm=True, initial_std=0.3)
    train_benchmarl(cfg, argv=["train", "navigation"])
    stats = obs_norm.load_statistics(tmp_path)
    policy = LearnedPolicy(tmp_path / "policy.safetensors")
    np.testing.assert_array_equal(policy.obs_mean, stats["obs_mean"])
    exp = build_experiment(cfg, tmp_path / "reload", [], newest_checkpoint(tmp_path), stats)
    raw = torch.randn(4, 3, policy.observation_dim) * 3 + torch.from_numpy(stats["obs_mean"])
    normed = torch.from_numpy(normalise_observations(raw.numpy(), stats["obs_mean"], stats["obs_var"],
                                                     CLIP).astype(np.float32))
    td = TensorDict({"robot": TensorDict({"observation": normed}, [4, 3])}, [4])
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        want = exp.algorithm.get_policy_for_loss("robot")(td)["robot", "action"].numpy()
    got, _ = policy.predict(raw.numpy())  # raw rows in: the policy normalises them itself
    np.testing.assert_allclose(got, want, atol=1e-5)
    # the initial std reached BenchMARL's scale mapping
    assert exp.algorithm_config.scale_mapping == "biased_softplus_0.3"
    (tmp_path / obs_norm.FILE).unlink()
    from dataclasses import replace

    with pytest.raises(ValueError, match="no observation statistics"):
        train_benchmarl(replace(cfg, frames=200), resume=True, argv=["train", "more"])
