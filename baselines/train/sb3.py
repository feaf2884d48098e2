"""``cobot train TASK``: PPO (or SAC) with stable-baselines3, or PPO on Ray RLlib.

SB3 backend. Single-robot configs (``--n-robots 1``) train on the Gymnasium
adapter through a ``DummyVecEnv`` (faster than ``SubprocVecEnv`` for cheap
envs on 2 cores). Multi-robot configs share one policy across robots through
:class:`baselines.train.shared_vec_env.SharedPolicyVecEnv` (black-death semantics,
agents may finish at different times; SuperSuit 3.11's ``black_death_v3``
never ends an episode on a time limit, see that module). Observations
and rewards are normalised by ``VecNormalize``. Every run directory holds
``config.json`` (the typed :class:`baselines.train.config.TrainConfig`), TensorBoard logs,
``checkpoints/`` (every ``--checkpoint-every`` steps, normaliser statistics as
safetensors; ``--resume`` continues from the newest without unpickling anything:
:mod:`baselines.train.checkpoints`), ``progress.csv`` (learning curve, one row per
update: :mod:`baselines.train.records`) and, at the end, the exported actor
``policy.safetensors`` + ``policy.json`` manifest (with the platform it ran on).
The command line is :mod:`baselines.train.command`.

Envs are seeded by us (SB3's ``seed=`` fails on SuperSuit vector envs).
"""

from __future__ import annotations

import contextlib
import json
import shlex
import sys
import time
from collections.abc import Iterator
from dataclasses import asdict
from pathlib import Path
from typing import Any

from baselines.common.extras import require
from baselines.common.seeds import TRAINING_CHECK_SEED
from baselines.train.config import TrainConfig
from baselines.train.legs import Stop, stoppable


def make_vec_env(cfg: TrainConfig, n_envs: int | None = None, seed: int | None = None,
                 subproc: bool = False) -> Any:
    """SB3 vector env of ``cfg``'s task: Gymnasium adapter or shared-policy multi-robot adapter.

    Args:
        cfg: The run.
        n_envs: Env copies (default ``cfg.n_envs``).
        seed: Base seed (default ``cfg.seed``); copy ``i`` gets ``seed + i``.
        subproc: Single-robot only: one process per copy (``SubprocVecEnv``) instead of
            ``DummyVecEnv`` (used by ``cobot bench train``).
    """
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

    from cobot_envs import registry

    n = n_envs or cfg.n_envs
    base_seed = cfg.seed if seed is None else seed
    if cfg.n_robots == 1:
        from cobot_envs.envs.single import CobotEnv

        def factory(i: int) -> Any:
            def make() -> Any:
                env = CobotEnv(cfg.task, **cfg.env_config)
                env.reset(seed=base_seed + i)
                env.action_space.seed(base_seed + i)
                return env
            return make

        vec = (SubprocVecEnv if subproc else DummyVecEnv)([factory(i) for i in range(n)])
        vec.seed(base_seed)
        return VecMonitor(vec)
    from baselines.train.shared_vec_env import SharedPolicyVecEnv

    vec = SharedPolicyVecEnv(lambda: registry.parallel_env(cfg.task, **cfg.env_config), n,
                             seed=base_seed, central_state=cfg.central_critic)
    return VecMonitor(vec)


@contextlib.contextmanager
def frozen_actor(model: Any) -> Iterator[None]:
    """Within the block PPO updates only the critic: the actor's layers, action head and
    ``log_std`` get no gradient (Adam skips them), so a behaviour-cloned or warm-started
    actor is kept while the value function catches up with it (``--critic-warmup``)."""
    policy = model.policy
    params = [*policy.mlp_extractor.policy_net.parameters(), *policy.action_net.parameters()]
    if getattr(policy, "log_std", None) is not None:
        params.append(policy.log_std)
    flags = [p.requires_grad for p in params]
    for p in params:
        p.requires_grad_(False)
    try:
        yield
    finally:
        for p, flag in zip(params, flags, strict=True):
            p.requires_grad_(flag)


def evaluate_success(task: str, env_config: dict[str, Any], policy: Any, episodes: int,
                     seed: int = TRAINING_CHECK_SEED) -> float:
    """Success rate of ``policy`` (``predict`` like SB3) over seeded episodes: the team's
    ``success`` at the episode's last step (robots that finished alone, under per-robot
    termination, count with their team, not as failures)."""
    from cobot_envs import registry

    wins = 0
    env = registry.parallel_env(task, **env_config)
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        infos: dict[str, dict[str, Any]] = {}
        while env.agents:
            act, _ = policy.predict({a: obs[a] for a in env.agents})
            obs, _, term, trunc, infos = env.step({a: act[a] for a in env.agents})
        wins += int(bool(next(iter(infos.values()), {}).get("success")))
    env.close()
    return wins / max(episodes, 1)


def build_model(cfg: TrainConfig, venv: Any, run: Path) -> Any:
    """A fresh SB3 model of ``cfg`` on the normalised ``venv`` (seeded policy init)."""
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.utils import set_random_seed

    kwargs = cfg.ppo if cfg.algo == "ppo" else cfg.sac
    # envs are seeded in make_vec_env; SB3's seed= would reseed them through venv.seed()
    set_random_seed(cfg.seed)
    policy: Any = "MlpPolicy"
    if cfg.central_critic:
        from baselines.train.central_critic import CentralCriticPolicy

        policy = CentralCriticPolicy
        kwargs = {**kwargs, "policy_kwargs": {**kwargs.get("policy_kwargs", {}),
                                              "actor_dim": venv.venv.actor_dim}}
    algo_cls = PPO if cfg.algo == "ppo" else SAC
    return algo_cls(policy, venv, device="cpu", verbose=0, tensorboard_log=str(run / "tb"),
                    **kwargs)


def stop_check(stop: Stop) -> Any:
    """An SB3 callback that takes an asked-for stop (:func:`baselines.train.legs.stoppable`)
    after an env step, where SB3's loop can end cleanly."""
    from stable_baselines3.common.callbacks import BaseCallback

    class StopCheck(BaseCallback):
        def _on_step(self) -> bool:
            stop.check()
            return True

    return StopCheck()


def train_sb3(cfg: TrainConfig, resume: bool = False, argv: list[str] | None = None) -> dict[str, Any]:
    """Train with SB3 and export the actor; returns the manifest.

    ``resume`` continues from the newest checkpoint, read without unpickling
    (:mod:`baselines.train.checkpoints`). Ctrl-C or SIGTERM during PPO/SAC ends the run
    early but cleanly: a checkpoint, the export and a ``history`` leg of the steps done,
    ``"stopped": true`` and no final check (``success_rate`` None); ``--resume`` goes on."""
    require("cobot train", "torch", "stable_baselines3")
    import torch
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.policies.learned import LearnedPolicy, export_sb3
    from baselines.train.checkpoints import (
        latest_checkpoint,
        load_normaliser,
        load_parameters,
        save_checkpoint,
    )
    from baselines.train.legs import begin_leg, checkpoint_leg, finish_leg
    from baselines.train.records import ProgressLog, platform_info, progress_callback, step_counts
    from cobot_envs import atomic

    torch.set_num_threads(1)
    t_start = time.perf_counter()  # wall time counts the imitation phase too
    pretrain = 0.0
    run = cfg.run_dir
    stale = [n for n in ("checkpoints", "progress.csv", "history.json") if (run / n).exists()]
    if stale and not resume:
        raise FileExistsError(f"run directory {run} already holds another run ({', '.join(stale)}):"
                              f" pass --resume to continue it, or choose a new --out")
    skipped: list[str] = []
    latest = latest_checkpoint(run, skipped) if resume else None
    run.mkdir(parents=True, exist_ok=True)
    start = latest[1] if latest is not None else 0
    command = "cobot " + " ".join(shlex.quote(a) for a in (argv or sys.argv[1:]))
    begin_leg(run, command, start, resume, skipped, progress_until=start)
    venv = make_vec_env(cfg)
    if latest is not None:
        path = latest[0]
        venv = load_normaliser(venv, run / "checkpoints" / f"vecnormalize_{start}_steps")
        model = build_model(cfg, venv, run)
        load_parameters(model, path, start)
    else:
        venv = VecNormalize(venv, norm_obs=True, norm_reward=True, clip_obs=10.0)
        model = build_model(cfg, venv, run)
        if cfg.init_from:
            init_info = _warm_start(cfg, model, venv)
            atomic.write_json(run / "init_from.json", init_info, indent=2)
        if cfg.bc_episodes:
            from baselines.train.imitation import dagger

            bc = dagger(model, venv, cfg.task, cfg.env_config, cfg.bc_episodes,
                        cfg.dagger_iterations, epochs=cfg.bc_epochs, seed=cfg.seed,
                        variant=cfg.bc_variant or None, weighting=cfg.bc_weighting,
                        noise=cfg.bc_noise)
            pretrain = time.perf_counter() - t_start
            bc["wall_time_s"] = pretrain
            atomic.write_json(run / "behaviour_cloning.json", bc, indent=2)
            save_checkpoint(model, run)  # model_0_steps: the imitation alone
            checkpoint_leg(run, 0, pretrain)
    atomic.write_json(run / "config.json", asdict(cfg), indent=2, default=str)
    if cfg.freeze_obs_norm:
        from baselines.train.frozen_norm import freeze_observation_statistics

        freeze_observation_statistics(venv)
    t0 = time.perf_counter()

    def checkpoint(model: Any, run: Path) -> None:
        save_checkpoint(model, run)
        checkpoint_leg(run, int(model.num_timesteps), time.perf_counter() - t0 + pretrain)

    fresh = latest is None
    log_every = int(cfg.ppo.get("n_steps", 256)) * cfg.n_envs * cfg.n_robots
    # the critic warm-up (actor frozen: the critic learns the imitation's values first),
    # then PPO proper; a resumed run skips what it has done already
    with stoppable() as stop:
        for end, phase in ((min(cfg.critic_warmup, cfg.timesteps), frozen_actor),
                           (cfg.timesteps, None)):
            done = int(model.num_timesteps)
            if end <= done:
                continue
            callback = progress_callback(cfg.task, run, cfg.timesteps, done, cfg.checkpoint_every,
                                         log_every, checkpoint, cfg.n_robots)
            with phase(model) if phase else contextlib.nullcontext():
                model.learn(end - done, callback=[callback, stop_check(stop)],
                            reset_num_timesteps=fresh,
                            tb_log_name=cfg.algo)
            fresh = False
    ProgressLog(run, cfg.n_robots)  # imitation only: the header, no PPO rows
    checkpoint(model, run)
    wall = time.perf_counter() - t0 + pretrain
    manifest: dict[str, Any] = {
        "task": cfg.task, "algo": cfg.algo, "backend": "sb3", "command": command,
        "config": asdict(cfg), "seed": cfg.seed,
        # SB3 counts a step of each robot (the shared policy's vector env has a slot per robot)
        **step_counts(model.num_timesteps, model.num_timesteps // cfg.n_robots),
        "wall_time_s": wall, "platform": platform_info(),
        "resumed_from": start if latest is not None else None,
        # Ctrl-C / SIGTERM: the steps so far are checkpointed, exported and recorded as a leg
        "stopped": stop.stopped,
    }
    for key, name in (("init_from", "init_from.json"), ("behaviour_cloning", "behaviour_cloning.json")):
        if (run / name).exists():
            manifest[key] = json.loads((run / name).read_text())
    weights = run / "policy.safetensors"
    export_sb3(model, weights, manifest, vec_normalize=venv)
    policy = LearnedPolicy(weights)
    # a stopped run skips its final check (None): the stop asked for it to end now
    manifest["success_rate"] = None if stop.stopped else evaluate_success(
        cfg.task, cfg.env_config, policy, cfg.eval_episodes)
    manifest["history"] = finish_leg(run, manifest["timesteps"], wall, manifest["success_rate"],
                                     stop.stopped)
    manifest["wall_time_total_s"] = sum(leg["wall_time_s"] for leg in manifest["history"])
    export_sb3(model, weights, manifest, vec_normalize=venv)
    venv.close()
    return manifest


def _warm_start(cfg: TrainConfig, model: Any, venv: Any) -> dict[str, Any]:
    from agents.policies.learned import shipped_weights
    from baselines.train.warm_start import warm_start
    from cobot_envs import registry

    path = Path(cfg.init_from)
    if not path.exists() and path.suffix != ".safetensors":
        path = shipped_weights(cfg.init_from)
    if not path.exists():
        raise SystemExit(f"--init-from {cfg.init_from!r}: no such weights file or shipped "
                         f"policy ({path})")
    env = registry.parallel_env(cfg.task, **cfg.env_config)
    try:
        return warm_start(model, venv, path, dict(env.observation_slices))
    finally:
        env.close()


