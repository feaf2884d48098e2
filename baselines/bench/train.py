"""``cobot bench train``: env steps per second *during PPO*, per task and backend, in one run.

For every task (its single-robot Gymnasium config, the same env for every
backend) the benchmark trains PPO for a few iterations of the same size
(``batch`` env steps each: rollout plus 5-10 epochs of updates) and reports
env steps per second over the timed iterations, after one untimed warm-up
iteration (process start-up, Ray actors and graph building are excluded; RLlib
warms up until its remote runners have returned a first batch):

* ``sb3-dummy``: stable-baselines3 PPO on a ``DummyVecEnv`` of ``n_envs`` copies;
* ``sb3-subproc``: the same on a ``SubprocVecEnv`` (one process per copy);
* ``rllib-K``: Ray RLlib PPO (new API stack, one shared policy) with ``K`` env
  runners (0 = sampling in the driver), for each ``K`` in ``runners``.

A backend that is not installed is reported as ``not installed`` rather than
left out (SB3 is the ``train`` extra, Ray the ``rllib`` extra; ``.venv-ray``
of ``.ci/run`` holds both). Torch uses one thread, as the trainers do.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

#: RLlib env-runner counts timed by default.
DEFAULT_RUNNERS: tuple[int, ...] = (0, 1, 2)


def _sb3_rate(cfg: Any, subproc: bool, batch: int, iterations: int) -> float:
    """Env steps/s of SB3 PPO over ``iterations`` timed rollout + update cycles."""
    from stable_baselines3 import PPO

    from baselines.train.sb3 import make_vec_env

    venv = make_vec_env(cfg, subproc=subproc)
    n_steps = max(1, batch // cfg.n_envs)
    model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=min(128, n_steps * cfg.n_envs),
                n_epochs=5, device="cpu", verbose=0, seed=None)
    model.learn(n_steps * cfg.n_envs)  # warm-up iteration
    t0 = time.perf_counter()
    start = model.num_timesteps
    model.learn(iterations * n_steps * cfg.n_envs, reset_num_timesteps=False)
    rate = (model.num_timesteps - start) / (time.perf_counter() - t0)
    venv.close()
    return rate


def _rllib_rate(cfg: Any, runners: int, batch: int, iterations: int) -> float:
    """Env steps/s of RLlib PPO with ``runners`` env runners over ``iterations`` iterations."""
    from baselines.train.rllib import build_ppo

    algo = build_ppo(replace(cfg, num_env_runners=runners), batch=batch).build_algo()

    def steps(result: dict[str, Any]) -> int:
        runners_info = result.get("env_runners", {})
        return int(result.get("num_env_steps_sampled_lifetime",
                              runners_info.get("num_env_steps_sampled_lifetime", 0)))

    first = steps(algo.train())  # warm-up: remote runners may still be starting (0 steps back)
    for _ in range(3):
        if first > 0:
            break
        first = steps(algo.train())
    t0 = time.perf_counter()
    last = first
    for _ in range(iterations):
        last = steps(algo.train())
    rate = (last - first) / (time.perf_counter() - t0)
    algo.stop()
    return rate


def bench_training(tasks: list[str] | None = None, batch: int = 1024, iterations: int = 2,
                   n_envs: int = 4, runners: tuple[int, ...] = DEFAULT_RUNNERS) -> list[dict[str, Any]]:
    """One row per task: env steps/s during PPO for every backend (see module doc).

    Args:
        tasks: Registered task names (default: all).
        batch: Env steps per PPO iteration, the same for every backend.
        iterations: Timed iterations (after one warm-up).
        n_envs: Env copies of the SB3 vector envs.
        runners: RLlib env-runner counts.

    Returns:
        Rows ``{"task", "sb3-dummy", "sb3-subproc", "rllib-0", ...}`` of floats (env steps/s)
        or the string ``"not installed"``.
    """
    from baselines.train.sb3 import TrainConfig
    from cobot_envs import registry

    try:
        import torch

        torch.set_num_threads(1)
        import stable_baselines3  # noqa: F401
        have_sb3 = True
    except ImportError:
        have_sb3 = False
    try:
        import ray  # noqa: F401
        have_ray = True
    except ImportError:
        have_ray = False
    if have_ray:  # one local Ray for every row, sized for the most runners
        from baselines.train.rllib import init_ray

        init_ray(TrainConfig(task="navigation", num_env_runners=max(runners, default=0)))
    rows = []
    for task in tasks or list(registry.TASKS):
        cfg = TrainConfig(task=task, n_envs=n_envs, out="/tmp/cobot_bench_train")
        row: dict[str, Any] = {"task": task, "robots": cfg.n_robots}
        for name, subproc in (("sb3-dummy", False), ("sb3-subproc", True)):
            row[name] = _sb3_rate(cfg, subproc, batch, iterations) if have_sb3 else "not installed"
        for k in runners:
            row[f"rllib-{k}"] = _rllib_rate(cfg, k, batch, iterations) if have_ray else "not installed"
        rows.append(row)
    if have_ray:
        import ray

        ray.shutdown()
    return rows
