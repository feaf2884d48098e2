"""``cobot train`` smoke tests: tiny budgets, export equals SB3's actor, resume continues."""

import json
import re

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from baselines.cli import main  # noqa: E402

FAST = ["--n-envs", "2", "--eval-episodes", "1", "--env", "control_hz=10", "--env", "max_seconds=5"]


@pytest.mark.slow
def test_train_exports_actor_equal_to_sb3(tmp_path) -> None:
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.policies.learned import LearnedPolicy
    from baselines.train.checkpoints import load_normaliser
    from cobot_envs.envs.single import CobotEnv

    out = tmp_path / "run"
    assert main(["train", "navigation", "--timesteps", "2048", "--out", str(out), *FAST]) == 0
    manifest = json.loads((out / "policy.json").read_text())
    assert manifest["timesteps"] == 2048 and manifest["task"] == "navigation"
    assert 0.0 <= manifest["success_rate"] <= 1.0
    pol = LearnedPolicy(out / "policy.safetensors")
    env = CobotEnv("navigation", n_robots=1, control_hz=10, max_seconds=5)
    obs, _ = env.reset(seed=3)
    model = PPO.load(out / "checkpoints" / "model_2048_steps.zip", device="cpu")
    norm = load_normaliser(DummyVecEnv([lambda: CobotEnv("navigation", n_robots=1)]),
                           out / "checkpoints" / "vecnormalize_2048_steps")
    want, _ = model.predict(norm.normalize_obs(obs[None]), deterministic=True)
    got, _ = pol.predict(obs)
    np.testing.assert_allclose(got, np.clip(want[0], -1, 1), atol=1e-5)
    env.close()


def test_sac_export_equals_sb3s_deterministic_actor(tmp_path) -> None:
    from stable_baselines3 import SAC
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.policies.learned import LearnedPolicy
    from baselines.train.checkpoints import load_normaliser
    from cobot_envs.envs.single import CobotEnv

    out = tmp_path / "sac"
    assert main(["train", "navigation", "--algo", "sac", "--timesteps", "512", "--out", str(out),
                 *FAST]) == 0
    manifest = json.loads((out / "policy.json").read_text())
    assert manifest["algo"] == "sac" and manifest["activation"] == "relu" and manifest["squash"]
    pol = LearnedPolicy(out / "policy.safetensors")
    model = SAC.load(out / "checkpoints" / "model_512_steps.zip", device="cpu")
    norm = load_normaliser(DummyVecEnv([lambda: CobotEnv("navigation", n_robots=1)]),
                           out / "checkpoints" / "vecnormalize_512_steps")
    env = CobotEnv("navigation", n_robots=1, control_hz=10, max_seconds=5)
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        want, _ = model.predict(norm.normalize_obs(obs[None]), deterministic=True)
        got, _ = pol.predict(obs)
        np.testing.assert_allclose(got, want[0], atol=1e-5)
        assert np.abs(got).max() < 1.0  # tanh-squashed, not clipped
    env.close()


@pytest.mark.slow
def test_resume_continues_from_checkpoint(tmp_path, capsys) -> None:
    out = tmp_path / "run"
    args = ["train", "navigation", "--out", str(out), "--checkpoint-every", "512", *FAST]
    assert main([*args, "--timesteps", "1024"]) == 0
    first = (out / "progress.csv").read_text().count("\n")
    # a fresh run into the same directory would mix two runs' checkpoints and history
    assert main([*args, "--timesteps", "2048"]) == 2
    assert re.search("already holds another run.*--resume", capsys.readouterr().err)
    assert main([*args, "--timesteps", "2048", "--resume"]) == 0
    manifest = json.loads((out / "policy.json").read_text())
    assert manifest["resumed_from"] == 1024
    assert manifest["timesteps"] == 2048
    legs = manifest["history"]  # both legs, each with its own command
    assert [(leg["from_timesteps"], leg["to_timesteps"]) for leg in legs] == [(0, 1024), (1024, 2048)]
    assert "--resume" in legs[1]["command"] and "--resume" not in legs[0]["command"]
    assert manifest["wall_time_total_s"] == pytest.approx(sum(leg["wall_time_s"] for leg in legs))
    assert (out / "checkpoints" / "model_2048_steps.zip").exists()
    assert (out / "progress.csv").read_text().count("\n") >= first


def test_multi_robot_parameter_sharing_smoke(tmp_path) -> None:
    out = tmp_path / "run4"
    assert main(["train", "navigation", "--n-robots", "2", "--timesteps", "1024",
                 "--out", str(out), *FAST]) == 0
    manifest = json.loads((out / "policy.json").read_text())
    assert manifest["config"]["env_config"]["n_robots"] == 2
    assert manifest["timesteps"] >= 1024


@pytest.mark.slow
def test_central_critic_and_warm_start_from_the_cli(tmp_path) -> None:
    from agents.policies.learned import LearnedPolicy
    from cobot_envs import registry

    out = tmp_path / "cc"
    assert main(["train", "navigation", "--n-robots", "2", "--timesteps", "512", "--out", str(out),
                 "--central-critic", "--init-from", "navigation-1", "--action-mode", "setpoint",
                 *FAST]) == 0
    manifest = json.loads((out / "policy.json").read_text())
    assert manifest["config"]["central_critic"] is True
    assert manifest["init_from"]["new_slices"] == ["neighbors"]
    from agents.policies.learned import shipped_weights

    source = json.loads(shipped_weights("navigation-1").with_suffix(".json").read_text())
    # the source run's cost comes along: the pipeline's wall time is both runs'
    assert manifest["init_from"]["wall_time_total_s"] == source["wall_time_total_s"] > 0
    env = registry.parallel_env("navigation", **manifest["config"]["env_config"])
    # the exported actor reads the robot's own observation only
    assert LearnedPolicy(out / "policy.safetensors").observation_dim == \
        env.observation_space("robot_0").shape[0]


def test_hyperparameter_overrides_are_checked_and_saved(tmp_path, capsys) -> None:
    out = tmp_path / "hp"
    assert main(["train", "navigation", "--timesteps", "256", "--out", str(out),
                 "--ppo", "policy_kwargs.log_std_init=-2", "--ppo", "n_steps=64",
                 "--ppo", "batch_size=64", *FAST]) == 0
    ppo = json.loads((out / "config.json").read_text())["ppo"]
    assert ppo["policy_kwargs"]["log_std_init"] == -2 and ppo["n_steps"] == 64
    assert ppo["learning_rate"] == 3e-4  # the other defaults stay
    assert main(["train", "navigation", "--ppo", "lr=1", "--out", str(out)]) == 2
    assert "unknown key" in capsys.readouterr().err


@pytest.mark.slow
def test_critic_warmup_keeps_the_actor_and_trains_the_critic(tmp_path) -> None:
    """Rollouts of 512 steps (2 envs x 256); checkpoints every 512 steps are written at the
    end of each rollout, before its update: 512 = the initial model, 1024 = after one
    warm-up update, and the final 1536 is after the first normal update."""
    import torch
    from stable_baselines3 import PPO

    from baselines.train.sb3 import TrainConfig

    with pytest.raises(ValueError, match="critic_warmup"):
        TrainConfig(task="navigation", algo="sac", critic_warmup=10)
    out = tmp_path / "warm"
    assert main(["train", "navigation", "--timesteps", "1536", "--critic-warmup", "1024",
                 "--checkpoint-every", "512", "--out", str(out), *FAST]) == 0

    def parts(steps: int) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        p = PPO.load(out / "checkpoints" / f"model_{steps}_steps.zip", device="cpu").policy
        actor = [*p.mlp_extractor.policy_net.parameters(), *p.action_net.parameters(), p.log_std]
        critic = [*p.mlp_extractor.value_net.parameters(), *p.value_net.parameters()]
        return [t.detach().clone() for t in actor], [t.detach().clone() for t in critic]

    a0, c0 = parts(512)
    a1, c1 = parts(1024)
    a2, _ = parts(1536)
    assert all(torch.equal(x, y) for x, y in zip(a0, a1, strict=True))  # actor frozen
    assert not all(torch.equal(x, y) for x, y in zip(c0, c1, strict=True))  # critic learnt
    assert not all(torch.equal(x, y) for x, y in zip(a1, a2, strict=True))  # then the actor
    assert json.loads((out / "config.json").read_text())["critic_warmup"] == 1024
    (leg,) = json.loads((out / "policy.json").read_text())["history"]  # one fresh leg
    assert leg["from_timesteps"] == 0 and leg["to_timesteps"] == 1536


@pytest.mark.slow
def test_freeze_obs_norm_keeps_the_imitation_statistics(tmp_path) -> None:
    """After behaviour cloning, PPO's VecNormalize keeps the demonstrations' observation
    statistics with --freeze-obs-norm (reward statistics still update); without it they
    drift."""
    from safetensors.numpy import load_file

    from baselines.train.sb3 import TrainConfig

    with pytest.raises(ValueError, match="freeze_obs_norm"):
        TrainConfig(task="navigation", freeze_obs_norm=True)

    def stats(out, steps: int) -> tuple[np.ndarray, float]:
        t = load_file(str(out / "checkpoints" / f"vecnormalize_{steps}_steps.safetensors"))
        return t["obs_rms.mean"], float(t["ret_rms.count"][0])

    means = {}
    for flag in ([], ["--freeze-obs-norm"]):
        out = tmp_path / ("frozen" if flag else "drift")
        assert main(["train", "navigation", "--timesteps", "1024", "--bc-episodes", "1",
                     "--bc-epochs", "1", "--out", str(out), *flag, *FAST]) == 0
        (m0, r0), (m1, r1) = stats(out, 0), stats(out, 1024)
        assert r1 > r0  # the reward statistics learn in both cases
        means[bool(flag)] = np.abs(m1 - m0).max()
    assert means[True] == 0.0 < means[False]


@pytest.mark.slow
def test_sigterm_stops_cleanly_with_a_checkpoint_an_export_and_a_leg(tmp_path) -> None:
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "baselines.cli", "train", "navigation", "--timesteps", "10000000",
           "--checkpoint-every", "100000000", "--ppo", "n_steps=64", "--ppo", "batch_size=64",
           "--out", str(out), *FAST]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    progress = out / "progress.csv"
    deadline = time.time() + 120
    while time.time() < deadline and (not progress.exists()
                                      or progress.read_text().count("\n") < 3):
        time.sleep(0.5)
    assert progress.exists(), proc.stderr.read().decode()[-2000:]
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err.decode()[-2000:]
    manifest = json.loads((out / "policy.json").read_text())
    steps = manifest["timesteps"]
    assert manifest["stopped"] is True and manifest["success_rate"] is None
    assert 128 <= steps < 10_000_000
    legs = json.loads((out / "history.json").read_text())
    assert [(leg["from_timesteps"], leg["to_timesteps"]) for leg in legs] == [(0, steps)]
    assert (out / "checkpoints" / f"model_{steps}_steps.zip").exists()
