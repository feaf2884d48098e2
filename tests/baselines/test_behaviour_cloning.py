"""--bc-episodes: the cloned actor imitates the scripted baseline it was fitted to."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.policies.learned import LearnedPolicy  # noqa: E402
from baselines.behaviour_cloning import collect  # noqa: E402
from baselines.cli import main  # noqa: E402

ENV = {"action_mode": "velocity", "control_hz": 10, "tracker_hz": 10, "max_seconds": 8.0}


def test_zero_timesteps_needs_imitation() -> None:
    from baselines.train import TrainConfig

    with pytest.raises(ValueError, match="timesteps"):
        TrainConfig(task="navigation", timesteps=0)
    assert TrainConfig(task="navigation", timesteps=0, bc_episodes=1).timesteps == 0


def test_collect_records_scripted_actions_of_every_step() -> None:
    obs, act, success = collect("navigation", {"n_robots": 2, **ENV}, episodes=1)
    assert obs.shape[0] == act.shape[0] > 10 and act.shape[1] == 6
    assert np.abs(act).max() <= 1.0 and np.abs(act).max() > 0.1
    assert 0.0 <= success <= 1.0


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


def test_the_expert_starts_every_episode_afresh() -> None:
    """Placement's scripted policy keeps per-episode memory (phase, release): collected
    demonstrations must succeed as often as the evaluator's scripted row does (100 %)."""
    _, _, success = collect("placement", {"max_seconds": 30.0}, episodes=3)
    assert success == 1.0
