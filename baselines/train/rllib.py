"""``cobot train TASK --backend rllib``: Ray RLlib PPO, new API stack, one shared policy.

The PettingZoo parallel env of the task is wrapped by RLlib's
``ParallelPettingZooEnv``; every robot maps to the policy ``shared``.

* On one machine: ``cobot train navigation --backend rllib --iterations 20
  --num-env-runners 2`` (``ray.init(num_cpus=...)`` is called for you; 0 env
  runners samples in the driver).
* On a cluster: start Ray there (``ray start --head`` on the head node,
  ``ray start --address=HEAD:6379`` on the workers, each with
  ``pip install -e '.[rllib]'``), then run the same command on the head with
  ``--address auto`` (or ``--address HEAD:6379``) and as many
  ``--num-env-runners`` as the cluster has cores to spare. The manifest's
  ``ray`` block records the cluster's nodes and, per env runner, the node it
  ran on and its pid (:func:`runner_placement`), so a run shows where it sampled.

Ray is an extra (``pip install -e '.[rllib]'``); it pins gymnasium 1.2.2.
"""

from __future__ import annotations

import time
from dataclasses import asdict
from typing import Any

from cobot_envs import atomic

_ENV_NAME = "cobot_rllib_env"


def _env_creator(config: dict[str, Any]) -> Any:
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    from cobot_envs import registry

    cfg = dict(config)
    task = cfg.pop("task")
    return ParallelPettingZooEnv(registry.parallel_env(task, **cfg))


def build_ppo(cfg: Any, batch: int) -> Any:
    """RLlib ``PPOConfig`` of ``cfg`` (new API stack, one policy ``shared`` for every robot).

    Args:
        cfg: A :class:`baselines.train.config.TrainConfig` (task, env_config, num_env_runners, seed).
        batch: Env steps per training iteration (``train_batch_size_per_learner``).
    """
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec
    from ray.tune.registry import register_env

    register_env(_ENV_NAME, _env_creator)
    env_config = {"task": cfg.task, **cfg.env_config}
    return (
        PPOConfig()
        .environment(_ENV_NAME, env_config=env_config)
        .framework("torch")
        .env_runners(num_env_runners=cfg.num_env_runners, num_envs_per_env_runner=1,
                     rollout_fragment_length="auto")
        .multi_agent(policies={"shared"},
                     policy_mapping_fn=lambda agent_id, *args, **kwargs: "shared")
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={"shared": RLModuleSpec()}))
        .training(train_batch_size_per_learner=batch, minibatch_size=min(128, batch), num_epochs=5,
                  lr=3e-4)
        .debugging(seed=cfg.seed)
    )


def init_ray(cfg: Any) -> None:
    """Join ``cfg.address`` or start a local Ray with enough CPUs for the env runners."""
    import ray

    if ray.is_initialized():
        return
    if cfg.address:
        ray.init(address=cfg.address, ignore_reinit_error=True)
    else:
        ray.init(num_cpus=max(2, cfg.num_env_runners + 1), include_dashboard=False,
                 ignore_reinit_error=True, log_to_driver=False)


def cluster_nodes() -> list[dict[str, Any]]:
    """The alive nodes of the connected Ray cluster: node id, IP and CPUs."""
    import ray

    return [{"node_id": n["NodeID"], "node_ip": n["NodeManagerAddress"],
             "cpus": n.get("Resources", {}).get("CPU", 0.0)}
            for n in ray.nodes() if n.get("Alive")]


def _where(_runner: Any) -> dict[str, Any]:
    """Node id, node IP and pid of the process this runs in (an env runner)."""
    import os

    import ray

    return {"node_id": ray.get_runtime_context().get_node_id(),
            "node_ip": ray.util.get_node_ip_address(), "pid": os.getpid()}


def runner_placement(algo: Any) -> list[dict[str, Any]]:
    """Where ``algo``'s env runners run: one ``{node_id, node_ip, pid}`` per remote runner,
    or the driver's local runner alone when there are none (``--num-env-runners 0``)."""
    group = algo.env_runner_group
    remote = group.num_remote_env_runners() > 0
    return list(group.foreach_env_runner(_where, local_env_runner=not remote))


def _lifetime(result: dict[str, Any], key: str) -> int | None:
    """A lifetime counter of an RLlib result (top level or under ``env_runners``; a per-agent
    dict is summed), None when the result has none."""
    value = result.get(key, result.get("env_runners", {}).get(key))
    if isinstance(value, dict):
        value = sum(value.values())
    return None if value is None else int(value)


def progress_row(result: dict[str, Any], robots: int, wall: float) -> dict[str, Any]:
    """The ``progress.csv`` row (:data:`baselines.train.records.PROGRESS_COLUMNS`) of one RLlib
    training iteration: its lifetime env and robot (agent) steps, the episodes its env runners
    finished (each ends every robot's), their mean length and mean return per robot (RLlib's
    ``episode_return_mean`` sums the robots'). Success and step reward are not in RLlib's
    results: left empty."""
    runners = result.get("env_runners", {})
    env_steps = _lifetime(result, "num_env_steps_sampled_lifetime") or 0
    robot_steps = _lifetime(result, "num_agent_steps_sampled_lifetime") or env_steps * robots
    episodes = runners.get("num_episodes")
    team_return = runners.get("episode_return_mean")
    return {"robot_steps": robot_steps, "env_steps": env_steps, "wall_seconds": wall,
            "episodes": None if episodes is None else int(episodes) * robots,
            "return": None if team_return is None else float(team_return) / robots,
            "length": runners.get("episode_len_mean")}


def train_rllib(cfg: Any) -> dict[str, Any]:
    """Train ``cfg`` (a :class:`baselines.train.config.TrainConfig`) with RLlib PPO; returns a
    manifest (``rllib_manifest.json``) and writes ``progress.csv``, a row per iteration."""
    try:
        import ray
    except ImportError as exc:
        raise SystemExit(f"--backend rllib needs Ray RLlib ({exc.name} is missing): "
                         "pip install torch==2.13.0 && pip install -e '.[rllib]'") from None
    import torch

    from baselines.train.records import ProgressLog, platform_info, step_counts

    torch.set_num_threads(1)
    run = cfg.run_dir
    run.mkdir(parents=True, exist_ok=True)
    atomic.write_json(run / "config.json", asdict(cfg), indent=2, default=str)
    init_ray(cfg)
    algo = build_ppo(cfg, batch=512 * max(1, cfg.num_env_runners)).build_algo()
    progress = ProgressLog(run, cfg.n_robots)
    t0 = time.perf_counter()
    history = []
    row: dict[str, Any] = {"robot_steps": 0, "env_steps": 0}
    for i in range(cfg.iterations):
        result = algo.train()
        row = progress_row(result, cfg.n_robots, time.perf_counter() - t0)
        progress.append(row)
        history.append({"iteration": i + 1, "env_steps": row["env_steps"],
                        "episode_return_mean": result.get("env_runners", {}).get(
                            "episode_return_mean")})
    wall = time.perf_counter() - t0
    steps = int(row["env_steps"])
    placement = runner_placement(algo)
    ray_info = {"version": ray.__version__, "address": cfg.address, "nodes": cluster_nodes(),
                "env_runners": placement,
                "env_runner_nodes": len({r["node_id"] for r in placement})}
    checkpoint = algo.save(str((run / "rllib_checkpoint").resolve()))
    algo.stop()
    manifest = {"task": cfg.task, "algo": "ppo", "backend": "rllib", "config": asdict(cfg),
                "seed": cfg.seed, "iterations": cfg.iterations,
                **step_counts(row["robot_steps"], steps),
                "wall_time_s": wall, "env_steps_per_s": steps / wall if wall > 0 else None,
                "platform": platform_info(), "ray": ray_info, "history": history,
                "checkpoint": str(getattr(checkpoint, "checkpoint", checkpoint))}
    atomic.write_json(run / "rllib_manifest.json", manifest, indent=2, default=str)
    return manifest
