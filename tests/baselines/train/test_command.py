"""``cobot train``'s options come from the config fields: one default each, robot steps for
every backend, and the default path of every backend runs."""

from __future__ import annotations

import importlib.util
import json

import pytest

from baselines.cli import build_parser, main
from baselines.common.options import PerConfig, cli_fields, default_of, dest_of
from baselines.marl.config import MarlConfig
from baselines.train.command import CONFIGS, config_from_args, marl_config_from_args
from baselines.train.config import TrainConfig


def _train_parser():
    sub = next(a for a in build_parser()._actions if a.dest == "command")  # noqa: SLF001
    return sub.choices["train"]


def _parse(*argv: str):
    return build_parser().parse_args(["train", "navigation", *argv])


def test_every_cli_default_is_its_config_fields_default() -> None:
    actions = {a.dest: a for a in _train_parser()._actions}  # noqa: SLF001
    seen = 0
    for label, cls in CONFIGS.items():
        for f in cli_fields(cls):
            action = actions[dest_of(f)]
            if "via" in f.metadata:  # --marl KEY=VALUE: the help lists the field's default
                assert action.default is None
                assert f"{f.name}={json.dumps(default_of(f))}" in action.help
                continue
            if isinstance(default_of(f), dict):  # --ppo KEY=VALUE: items over the default
                assert action.default is None
                continue
            default = action.default
            if isinstance(default, PerConfig):
                default = default.value(label)
            assert default == default_of(f), f"--{dest_of(f)} of {cls.__name__}.{f.name}"
            if f.name == "backend":  # --backend also picks BenchMARL (MarlConfig)
                assert list(action.choices) == [*f.metadata["choices"], "benchmarl"]
            elif f.metadata.get("choices"):
                assert list(action.choices) == list(f.metadata["choices"])
            seen += 1
    assert seen >= 25


def test_default_arguments_build_the_configs_own_defaults() -> None:
    assert config_from_args(_parse()) == TrainConfig(task="navigation")
    single = dict(TrainConfig(task="navigation").env_config)
    assert marl_config_from_args(_parse("--backend", "benchmarl")) == \
        MarlConfig(task="navigation", env_config=single)
    keys = {f.name for f in cli_fields(MarlConfig) if f.metadata.get("via") == "marl"}
    assert keys == {"frames_per_batch", "minibatch_size", "minibatch_iters", "lr", "gamma", "hidden",
                    "initial_std", "entropy_coef", "normalize_advantage", "obs_norm", "init_from",
                    "cost", "cost_limit", "cost_multiplier", "cost_step", "cost_start", "cost_max",
                    "learner_threads"}
    cfg = marl_config_from_args(_parse("--backend", "benchmarl", "--marl", "obs_norm=true",
                                       "--marl", "normalize_advantage=true", "--marl",
                                       "init_from=runs/a", "--marl", "initial_std=0.37",
                                       "--marl", "cost=cost", "--marl", "cost_start=6400"))
    assert (cfg.obs_norm, cfg.normalize_advantage, cfg.init_from, cfg.initial_std) == \
        (True, True, "runs/a", 0.37)
    assert (cfg.cost, cfg.cost_start, cfg.lagrangian().start) == ("cost", 6400, 6400)


def test_the_benchmarl_command_a_new_user_tries_is_a_valid_config() -> None:
    """``--n-robots 4 --timesteps 8000``: 8000 robot steps = 2000 env steps; the checkpoint
    interval stays MarlConfig's (it was the CLI's 50 000, not a multiple of 4000)."""
    cfg = marl_config_from_args(_parse("--backend", "benchmarl", "--algorithm", "mappo",
                                       "--n-robots", "4", "--timesteps", "8000", "--out", "runs/x"))
    assert (cfg.frames, cfg.checkpoint_every, cfg.env_config["n_robots"]) == (2000, 40_000, 4)
    cfg = marl_config_from_args(_parse("--backend", "benchmarl", "--n-robots", "2",
                                       "--checkpoint-every", "80000", "--marl",
                                       "frames_per_batch=2000"))
    assert (cfg.checkpoint_every, cfg.frames_per_batch) == (40_000, 2000)


@pytest.mark.parametrize("argv, message", [
    (["--timesteps", "8001"], "--timesteps 8001: counts robot steps; here it must be a multiple "
                              "of 4 (4 robots)"),
    (["--checkpoint-every", "50000"], "--checkpoint-every 50000: counts robot steps; here it "
                                      "must be a multiple of 16000 (4 robots x "
                                      "frames_per_batch=4000 env steps), e.g. 48000"),
    (["--marl", "frames_per_batch=1000", "--checkpoint-every", "6000"],
     "multiple of 4000 (4 robots x frames_per_batch=1000 env steps)"),
    (["--marl", "batch=1"], "--marl 'batch': unknown key"),
])
def test_robot_steps_that_do_not_divide_name_the_option(capsys, tmp_path, argv, message) -> None:
    assert main(["train", "navigation", "--backend", "benchmarl", "--n-robots", "4", *argv,
                 "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "r").exists()


def test_config_checks_come_from_the_declared_fields() -> None:
    with pytest.raises(ValueError, match=r"TrainConfig.algo must be one of \('ppo', 'sac'\)"):
        TrainConfig(task="navigation", algo="a2c")
    with pytest.raises(ValueError, match="TrainConfig.n_envs must be an integer >= 1, got 0"):
        TrainConfig(task="navigation", n_envs=0)
    with pytest.raises(ValueError, match="TrainConfig.seed must be a number, got True"):
        TrainConfig(task="navigation", seed=True)
    with pytest.raises(ValueError, match="MarlConfig.checkpoint_every=1000 must be a multiple "
                                         "of frames_per_batch=4000"):
        MarlConfig(task="navigation", checkpoint_every=1000)


@pytest.mark.slow
def test_default_path_sb3(tmp_path) -> None:
    """Every training default (8 envs, 256-step rollouts: one rollout is 2048 robot steps);
    only the final check is cut to one episode."""
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "sb3"
    assert main(["train", "navigation", "--timesteps", "2048", "--eval-episodes", "1",
                 "--out", str(out)]) == 0
    manifest = json.loads((out / "policy.json").read_text())
    assert (manifest["robot_steps"], manifest["env_steps"], manifest["timesteps"]) == (2048,) * 3
    assert manifest["seed"] == 0 and manifest["config"]["checkpoint_every"] == 50_000


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("benchmarl") is None,
                    reason="the marl extra (benchmarl) is not installed")
def test_default_path_benchmarl(tmp_path) -> None:
    """MAPPO with the defaults of every budget (4000 env steps a batch, 8 envs, checkpoints
    every 40 000): 8000 robot steps of 2 robots are one batch. One minibatch pass of a small
    net keeps the update cheap; 2-s episodes make training episodes end."""
    out = tmp_path / "mappo"
    assert main(["train", "navigation", "--backend", "benchmarl", "--algorithm", "mappo",
                 "--n-robots", "2", "--timesteps", "8000", "--marl", "minibatch_iters=1",
                 "--marl", "hidden=[16,16]", "--env", "max_seconds=2", "--out", str(out)]) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert (manifest["robot_steps"], manifest["env_steps"], manifest["timesteps"]) == \
        (8000, 4000, 8000)
    assert manifest["seed"] == 0 and manifest["config"]["checkpoint_every"] == 40_000
    from baselines.train.records import read_progress

    row = {k: v.tolist() for k, v in read_progress(out).items()}
    assert row["robot_steps"] == [8000] and row["env_steps"] == [4000]
    # 2-s episodes at 60 Hz end every 120 steps in each of 8 envs: 33 per env, 2 robots each
    assert row["episodes"] == [8 * (4000 // 8 // 120) * 2]
    assert 0.0 <= row["success"][0] <= 1.0 and 0.0 <= row["collision_episodes"][0] <= 1.0
    # the return column is BenchMARL's own mean episode reward of the batch
    (logged,) = out.glob("benchmarl/*/*/scalars/collection_reward_episode_reward_mean.csv")
    want = float(logged.read_text().split(",")[-1])
    assert row["return"][0] == pytest.approx(want, rel=1e-5)


def test_default_path_rllib(tmp_path) -> None:
    pytest.importorskip("ray.rllib")
    out = tmp_path / "rllib"
    assert main(["train", "navigation", "--backend", "rllib", "--iterations", "1",
                 "--out", str(out)]) == 0
    manifest = json.loads((out / "rllib_manifest.json").read_text())
    assert manifest["robot_steps"] == manifest["env_steps"] == manifest["timesteps"] > 0
    assert manifest["seed"] == 0
