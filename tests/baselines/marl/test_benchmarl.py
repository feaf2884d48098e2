"""The MARL backend: numeric infos, TorchRL wrapping, BenchMARL smoke runs (skipped without
the ``marl`` extra)."""

from __future__ import annotations

import importlib.util
import json
import math

import numpy as np
import pytest

import cobot_envs
from cobot_envs.envs.info_schema import TRUNCATION_CODES, numeric_keys

needs_torchrl = pytest.mark.skipif(importlib.util.find_spec("torchrl") is None,
                                   reason="the marl extra (torchrl) is not installed")
needs_benchmarl = pytest.mark.skipif(importlib.util.find_spec("benchmarl") is None,
                                     reason="the marl extra (benchmarl) is not installed")
NAV = {"n_robots": 3, "action_mode": "velocity", "control_hz": 20, "tracker_hz": 20,
       "max_seconds": 2.0}


def test_numeric_info_schema_same_keys_floats_codes():
    env = cobot_envs.parallel_env("navigation", info_schema="numeric", **NAV)
    keys = numeric_keys(env.task.info_metrics)
    _, infos = env.reset(seed=3)
    assert all(tuple(i) == keys and set(map(type, i.values())) == {float} for i in infos.values())
    rng = np.random.default_rng(0)
    while env.agents:
        _, _, _, truncs, infos = env.step({a: rng.uniform(-1, 1, 6) for a in env.agents})
        assert all(tuple(i) == keys and set(map(type, i.values())) == {float}
                   for i in infos.values())
    assert any(truncs.values())
    assert infos["robot_0"]["truncation"] == TRUNCATION_CODES.index("time_limit") == 1
    assert infos["robot_0"]["time"] == pytest.approx(2.0)
    assert 0.0 <= infos["robot_0"]["at_goal"] <= 1.0


def test_goal_bonus_adds_per_robot_reward_at_goal():
    loose = {**NAV, "goal_tolerance": 20.0, "attitude_tolerance": 3.2, "speed_tolerance": 10.0}

    def first_rewards(bonus: float) -> list[float]:
        env = cobot_envs.parallel_env("navigation", goal_bonus=bonus, **loose)
        env.reset(seed=5)
        _, rewards, terms, _, infos = env.step({a: np.zeros(6) for a in env.agents})
        assert all(terms.values()) and infos["robot_0"]["at_goal"] == 1.0  # all at goal
        return list(rewards.values())

    np.testing.assert_allclose(np.subtract(first_rewards(0.5), first_rewards(0.0)), 0.5)
    with pytest.raises(ValueError, match="goal_bonus"):
        cobot_envs.parallel_env("navigation", goal_bonus=-1.0)


def test_default_info_schema_keeps_strings():
    env = cobot_envs.parallel_env("navigation", **NAV)
    _, infos = env.reset(seed=3)
    assert infos["robot_0"]["failure"] == "" and infos["robot_0"]["truncation_reason"] == ""
    with pytest.raises(ValueError, match="info_schema"):
        cobot_envs.parallel_env("navigation", info_schema="strings")


def test_benchmarl_backend_without_the_extra_names_it(capsys, monkeypatch, tmp_path):
    import importlib.util

    from baselines.cli import main

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "benchmarl" else real(name, *a))
    assert main(["train", "navigation", "--backend", "benchmarl", "--out",
                 str(tmp_path / "r")]) == 2
    err = [x for x in capsys.readouterr().err.strip().splitlines()
           if not x.startswith("pybullet build time")]
    assert len(err) == 1 and "'benchmarl'" in err[0] and ".[marl]" in err[0]
    assert not (tmp_path / "r").exists()


def test_marl_config_rejects_bad_values():
    from baselines.marl.config import MarlConfig

    with pytest.raises(ValueError, match="MarlConfig.algorithm"):
        MarlConfig(task="navigation", algorithm="qmix")
    with pytest.raises(ValueError, match="frames_per_batch"):
        MarlConfig(task="navigation", n_envs=3, frames_per_batch=100)
    with pytest.raises(ValueError, match=r"MarlConfig.gamma must be in \(0, 1\], got 1.5"):
        MarlConfig(task="navigation", gamma=1.5)
    with pytest.raises(ValueError, match="MarlConfig.eval_episodes must be an integer >= 0, got -1"):
        MarlConfig(task="navigation", eval_episodes=-1)


@needs_torchrl
def test_pettingzoo_wrapper_check_env_specs():
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs

    env = PettingZooWrapper(env=cobot_envs.parallel_env("navigation", info_schema="numeric",
                                                        **NAV),
                            use_mask=False, categorical_actions=False, return_state=True)
    check_env_specs(env, seed=0)
    assert env.group_map == {"robot": ["robot_0", "robot_1", "robot_2"]}


@needs_torchrl
def test_batched_adapter_check_env_specs_and_autoreset():
    from torchrl.envs.utils import check_env_specs

    from baselines.marl.env import CobotTorchEnv

    env = CobotTorchEnv("navigation", {**NAV, "max_seconds": 0.5}, num_envs=2, seed=1)
    check_env_specs(env, seed=0)
    td = env.rollout(25, break_when_any_done=False)  # 10-step episodes, reset inside
    assert td.batch_size == (2, 25)
    assert td["robot", "observation"].shape == (2, 25, 3, env.obs_dim)
    assert td["next", "done"].sum().item() == 2 * 2  # steps 10 and 20 of each env
    assert math.isfinite(float(td["next", "robot", "reward"].sum()))


@needs_torchrl
@pytest.mark.parametrize("task", ["transport", "placement", "grasp", "approach"])
def test_batched_adapter_wraps_every_task_not_only_navigation(task):
    """Only navigation has ``at_goal``; the adapter carries the keys each task has (no
    KeyError on a task without it)."""
    from torchrl.envs.utils import check_env_specs

    from baselines.marl.env import CobotTorchEnv

    env = CobotTorchEnv(task, {"max_seconds": 0.5, "control_hz": 10}, num_envs=2, seed=1)
    assert env.info_keys == ("success", "agent_collisions", "robot_collisions")
    check_env_specs(env, seed=0)
    td = env.rollout(7, break_when_any_done=False)  # 5-step episodes, reset inside
    assert td["next", "done"].sum().item() == 2
    assert set(td["next", "robot", "info"].keys()) == set(env.info_keys)
    nav = CobotTorchEnv("navigation", NAV, num_envs=1)
    assert nav.info_keys == ("success", "at_goal", "agent_collisions", "robot_collisions")


@needs_torchrl
def test_batched_adapter_with_a_robot_finished_alone():
    """Per-robot termination (``finish_at_goal``): a finished robot gets no action, reward 0
    and keeps its last observation; the env is done only when its episode ends."""
    import torch

    from baselines.marl.env import CobotTorchEnv

    env = CobotTorchEnv("navigation", {**NAV, "finish_at_goal": True}, num_envs=1, seed=1)
    td = env.reset()
    inner = env.envs[0]
    inner.agents = inner.agents[1:]  # as if robot_0 had reached its goal and been parked
    before = td["robot", "observation"][0, 0].clone()
    td["robot", "action"] = torch.zeros(1, 3, 6)
    out = env.step(td)["next"]
    assert out["robot", "reward"][0, 0, 0].item() == 0.0
    assert out["robot", "reward"][0, 1, 0].item() != 0.0
    assert torch.equal(out["robot", "observation"][0, 0], before)
    assert not out["done"].any()


@pytest.mark.slow
@needs_benchmarl
@pytest.mark.parametrize("algorithm", ["mappo", "ippo", "masac"])
def test_benchmarl_smoke_run_checkpoint_manifest_export(tmp_path, algorithm):
    import torch
    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from agents.policies.learned import LearnedPolicy
    from baselines.marl.benchmarl import MarlConfig, build_experiment, newest_checkpoint, train_benchmarl

    cfg = MarlConfig(task="navigation", algorithm=algorithm, env_config=NAV, frames=200,
                     n_envs=2, out=str(tmp_path), frames_per_batch=100, minibatch_size=50,
                     minibatch_iters=2, hidden=[16, 16], checkpoint_every=100, gamma=0.95,
                     eval_episodes=2 if algorithm == "ippo" else 0)
    manifest = train_benchmarl(cfg, argv=["train", "navigation"])
    assert newest_checkpoint(tmp_path).name == "checkpoint_200.pt"
    saved = json.loads((tmp_path / "manifest.json").read_text())
    assert saved["algo"] == algorithm and saved["env_steps"] == 200 == manifest["env_steps"]
    assert saved["library_versions"]["benchmarl"] == "1.5.2"
    assert saved["command"] == "cobot train navigation" and saved["wall_seconds"] > 0
    # the keys every cobot train manifest has (robot steps, like SB3's timesteps)
    assert saved["timesteps"] == saved["robot_steps"] == 200 * 3 and saved["seed"] == 0
    assert saved["wall_time_s"] == saved["wall_seconds"]
    shipped = json.loads((tmp_path / "policy.json").read_text())
    if algorithm == "ippo":  # the final check: the greedy actor on seeds 10000+
        from baselines.train.sb3 import evaluate_success

        again = evaluate_success("navigation", NAV, LearnedPolicy(tmp_path / "policy.safetensors"), 2)
        assert saved["success_rate"] == shipped["success_rate"] == again
    else:
        assert saved["success_rate"] is None and shipped["success_rate"] is None
    from baselines.train.records import PROGRESS_COLUMNS, read_progress

    rows = (tmp_path / "progress.csv").read_text().splitlines()
    assert rows[0] == ",".join(PROGRESS_COLUMNS) and len(rows) == 3
    progress = read_progress(tmp_path)
    assert progress["env_steps"].tolist() == [100, 200]
    assert progress["robot_steps"].tolist() == [300, 600]
    # the exported numpy actor is the torch actor's deterministic action
    exp = build_experiment(cfg, tmp_path / "reload", [], newest_checkpoint(tmp_path))
    assert exp.config.gamma == 0.95 and saved["config"]["gamma"] == 0.95
    policy = LearnedPolicy(tmp_path / "policy.safetensors")
    obs = torch.randn(5, 3, policy.observation_dim)
    td = TensorDict({"robot": TensorDict({"observation": obs}, [5, 3])}, [5])
    actor = exp.algorithm.get_policy_for_loss("robot")
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        want = actor(td)["robot", "action"].numpy()
    got, _ = policy.predict(obs.numpy())
    np.testing.assert_allclose(got, want, atol=1e-5)
    assert np.abs(want).max() > 1e-3
    if algorithm == "mappo":  # --resume continues from the newest checkpoint
        from dataclasses import replace

        again = train_benchmarl(replace(cfg, frames=300), resume=True, argv=["train", "more"])
        assert newest_checkpoint(tmp_path).name == "checkpoint_300.pt"
        assert again["commands"] == ["cobot train navigation", "cobot train more"]
        assert again["wall_seconds"] > saved["wall_seconds"]


def test_marl_overrides_reach_the_config_with_marlconfigs_own_defaults():
    from baselines.cli import build_parser
    from baselines.marl.config import MarlConfig
    from baselines.train.command import marl_config_from_args

    args = build_parser().parse_args(["train", "navigation", "--backend", "benchmarl",
                                      "--n-robots", "2", "--checkpoint-every", "80000",
                                      "--marl", "gamma=0.95", "--marl", "hidden=[32,32]"])
    cfg = marl_config_from_args(args)
    assert cfg.gamma == 0.95 and cfg.hidden == [32, 32]
    assert cfg.checkpoint_every == 40_000  # robot steps on the command line, env steps here
    plain = MarlConfig(task="navigation")
    assert cfg.minibatch_iters == plain.minibatch_iters and cfg.frames == plain.frames


@pytest.mark.slow
@needs_benchmarl
def test_learner_threads_hold_for_the_update_only(tmp_path, monkeypatch):
    import torch

    from baselines.marl import benchmarl as bm
    from baselines.marl.config import MarlConfig
    from baselines.marl.env import CobotTorchEnv

    seen = {"update": set(), "collection": set()}
    loop = bm.AtomicExperiment._optimizer_loop

    def update(self, group):
        seen["update"].add(torch.get_num_threads())
        return loop(self, group)

    step = CobotTorchEnv._step

    def collect(self, td):
        seen["collection"].add(torch.get_num_threads())
        return step(self, td)

    monkeypatch.setattr(bm.AtomicExperiment, "_optimizer_loop", update)
    monkeypatch.setattr(CobotTorchEnv, "_step", collect)
    before = torch.get_num_threads()
    cfg = MarlConfig(task="navigation", env_config=NAV, frames=200, n_envs=2,
                     out=str(tmp_path / "run"), frames_per_batch=100, minibatch_size=50,
                     minibatch_iters=1, hidden=[16, 16], checkpoint_every=100,
                     learner_threads=before + 1)
    bm.train_benchmarl(cfg, argv=["train"])
    assert seen == {"update": {before + 1}, "collection": {before}}
    assert torch.get_num_threads() == before
