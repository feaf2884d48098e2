"""--bc-episodes: the cloned actor imitates the scripted baseline it was fitted to."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.policies.learned import LearnedPolicy  # noqa: E402
from baselines.cli import main  # noqa: E402
from baselines.train.imitation import collect  # noqa: E402

ENV = {"action_mode": "velocity", "control_hz": 10, "tracker_hz": 10, "max_seconds": 8.0}


def test_zero_timesteps_needs_imitation() -> None:
    from baselines.train.sb3 import TrainConfig

    with pytest.raises(ValueError, match="timesteps"):
        TrainConfig(task="navigation", timesteps=0)
    assert TrainConfig(task="navigation", timesteps=0, bc_episodes=1).timesteps == 0


def test_collect_records_scripted_actions_of_every_step() -> None:
    obs, act, success = collect("navigation", {"n_robots": 2, **ENV}, episodes=1)
    assert obs.shape[0] == act.shape[0] > 10 and act.shape[1] == 6
    assert np.abs(act).max() <= 1.0 and np.abs(act).max() > 0.1
    assert 0.0 <= success <= 1.0


@pytest.mark.slow
def test_cloned_actor_is_close_to_the_scripted_one(tmp_path) -> None:
    out = tmp_path / "bc"
    env_args = [a for k, v in ENV.items() for a in ("--env", f"{k}={v}")]
    assert main(["train", "navigation", "--timesteps", "0", "--n-envs", "1",  # imitation only
                 "--bc-episodes", "10", "--bc-epochs", "60",
                 "--dagger-iterations", "1", "--eval-episodes", "1",
                 "--out", str(out), *env_args]) == 0
    manifest = json.loads((out / "policy.json").read_text())
    bc = manifest["behaviour_cloning"]
    assert bc["episodes"] == 10 and bc["samples"] > bc["bc_samples"] > 300
    assert bc["mse_after"] < 0.2 * bc["mse_before"]
    (dagger,) = bc["dagger"]  # one DAgger round: the learner flew, the expert labelled
    assert dagger["samples"] == bc["samples"] > 0 and 0.0 <= dagger["learner_success"] <= 1.0
    assert (out / "checkpoints" / "model_0_steps.zip").exists()  # the imitation alone
    assert manifest["timesteps"] == 0  # no PPO step: the exported actor is the imitation
    assert manifest["wall_time_s"] >= bc["wall_time_s"] > 0  # wall time counts the imitation
    # held-out episodes: the exported actor acts like the scripted policy
    obs, act, _ = collect("navigation", {"n_robots": 1, **ENV}, episodes=2, seed=7)
    mine, _ = LearnedPolicy(out / "policy.safetensors").predict(obs)
    err = float(np.mean((mine - act) ** 2))
    assert err < 0.5 * float(np.mean(act ** 2))  # it generalises, from 10 episodes


@pytest.mark.slow
def test_the_expert_starts_every_episode_afresh() -> None:
    """Placement's scripted policy keeps per-episode memory (phase, release): collected
    demonstrations must succeed as often as the evaluator's scripted row does (100 %)."""
    _, _, success = collect("placement", {"max_seconds": 30.0}, episodes=3)
    assert success == 1.0


def test_precision_weighting_favours_small_corrective_actions() -> None:
    from baselines.train.imitation import PRECISION_FLOOR, sample_weights
    from baselines.train.sb3 import TrainConfig

    act = np.array([[0.0] * 6, [1.0] * 6, [0.1] * 6, [-1.0, 1.0, -1.0, 1.0, -1.0, 1.0]])
    w = sample_weights(act, "precision")
    assert w.mean() == pytest.approx(1.0)
    assert w[0] / w[1] == pytest.approx((1.0 + PRECISION_FLOOR) / PRECISION_FLOOR)
    assert w[0] > w[2] > w[1] == pytest.approx(w[3])
    np.testing.assert_array_equal(sample_weights(act), np.ones(4))
    with pytest.raises(ValueError, match="weighting"):
        sample_weights(act, "inverse")
    with pytest.raises(ValueError, match="bc_weighting"):
        TrainConfig(task="navigation", bc_weighting="inverse")


def test_precision_weighted_fit_is_closer_on_small_actions() -> None:
    """One actor, two fits of the same data: the weighted fit errs less on the small
    actions (the last centimetres) than the uniform fit does."""
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    import cobot_envs  # noqa: F401 - registers the Gymnasium IDs
    from baselines.train.imitation import clone

    obs, act, _ = collect("navigation", {"n_robots": 1, **ENV}, episodes=3)
    small = np.sqrt((act ** 2).mean(axis=1)) < 0.1
    assert small.sum() > 20
    errors = {}
    for weighting in ("uniform", "precision"):
        venv = VecNormalize(DummyVecEnv([lambda: gym.make("cobot/Navigation-v0", **ENV)]))
        model = PPO("MlpPolicy", venv, seed=0, device="cpu",
                    policy_kwargs={"net_arch": [32, 32]})
        clone(model, venv, obs, act, epochs=20, seed=0, weighting=weighting)
        x = venv.normalize_obs(obs)
        mine, _ = model.predict(x, deterministic=True)
        errors[weighting] = float(np.mean((np.clip(mine, -1, 1)[small] - act[small]) ** 2))
    print(f"MSE on small actions: {errors}")  # the README's figure (pytest -s)
    assert errors["precision"] < errors["uniform"]
