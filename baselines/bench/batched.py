"""``cobot bench batched``: sustained env-steps/s of the batched env against the single env.

``python -m baselines.bench.batched [--num-envs 8] [--steps N] [--repeats 3]`` times, paired in
one process (single-threaded: the figures are per core), for every config of :data:`CONFIGS`
(the training interfaces: velocity actions at the control rates the RL recipes use):

* ``single``: one :class:`~cobot_envs.envs.parallel.CobotParallelEnv` (numeric infos) stepped
  ``steps`` times from ``reset(seed)`` with uniform random actions, resetting at each episode's
  end inside the clock (default ``steps``: the env's ``max_steps``, one time-limited episode);
* ``batched``: a :class:`~cobot_envs.envs.batched.BatchedParallelEnv` of ``num_envs`` worlds
  stepped ``steps`` times (``num_envs * steps`` env steps), the ended worlds reset inside the
  clock;
* ``plain``: the same batch with its compiled tracker pass off (each world's own tracker
  calls), what the pass alone gains.

The two alternate ``repeats`` times; each figure is the median over the repeats with the best
beside it, and ``ratio`` is batched / single of the medians.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from typing import Any

import numpy as np

import cobot_envs
from cobot_envs.envs.batched import BatchedParallelEnv

#: The timed configs: (label, task, config fields).
CONFIGS: tuple[tuple[str, str, dict[str, Any]], ...] = tuple(
    (f"{task}-{n}", task, {"n_robots": n, "action_mode": "velocity", "control_hz": hz,
                           "tracker_hz": hz})
    for task, n, hz in (("navigation", 1, 20), ("navigation", 4, 20), ("navigation", 16, 20),
                        ("transport", 2, 10), ("unload", 4, 20)))


def time_single(task: str, config: dict[str, Any], steps: int, seed: int = 0) -> float:
    """Env-steps/s of one env over ``steps`` steps from a reset, resets inside the clock."""
    env = cobot_envs.parallel_env(task, info_schema="numeric", **config)
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1.0, 1.0, (steps, env.task.n, 6))
    agents = env.possible_agents
    start = time.perf_counter()
    env.reset(seed=seed)
    for act in actions:
        if not env.agents:
            env.reset()
        live = env.agents
        env.step({a: act[j] for j, a in enumerate(agents) if a in live})
    rate = steps / (time.perf_counter() - start)
    env.close()
    return rate


def time_batched(task: str, config: dict[str, Any], steps: int, num_envs: int,
                 seed: int = 0, compiled: bool = True) -> float:
    """Env-steps/s (summed over the worlds) of a batch over ``steps`` batch steps
    (``compiled``: its compiled tracker pass where it applies)."""
    batch = BatchedParallelEnv(task, num_envs, **config)
    batch.stepper.compiled = batch.stepper.compiled and compiled
    rng = np.random.default_rng(seed)
    shape = (num_envs, batch.n, 6)
    start = time.perf_counter()
    batch.reset(seed=seed)
    for _ in range(steps):
        batch.step(rng.uniform(-1.0, 1.0, shape))
        ended = batch.terminated | batch.truncated
        if ended.any():
            batch.reset(mask=ended)
    rate = num_envs * steps / (time.perf_counter() - start)
    batch.close()
    return rate


def bench_batched(num_envs: int = 8, steps: int | None = None, repeats: int = 3,
                  labels: list[str] | None = None) -> list[dict[str, Any]]:
    """One row per config of :data:`CONFIGS` (``labels``: a subset by label)."""
    rows = []
    for label, task, config in CONFIGS:
        if labels and label not in labels:
            continue
        n_steps = steps or cobot_envs.parallel_env(task, **config).max_steps
        time_single(task, config, 5)  # kernels loaded, pybullet started
        single, batched, plain = [], [], []
        for r in range(repeats):
            single.append(time_single(task, config, n_steps, seed=r))
            batched.append(time_batched(task, config, n_steps, num_envs, seed=r))
            plain.append(time_batched(task, config, n_steps, num_envs, seed=r, compiled=False))
        rows.append({"config": label, "steps": n_steps, "num_envs": num_envs,
                     "single_median": round(statistics.median(single), 1),
                     "single_best": round(max(single), 1),
                     "batched_median": round(statistics.median(batched), 1),
                     "batched_best": round(max(batched), 1),
                     "plain_median": round(statistics.median(plain), 1),
                     "ratio": round(statistics.median(batched) / statistics.median(single), 3)})
    return rows


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    """Run the comparison and print one JSON row per config."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--num-envs", type=int, default=8)
    p.add_argument("--steps", type=int, default=None)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--configs", nargs="+", default=None, choices=[c[0] for c in CONFIGS])
    args = p.parse_args(argv)
    rows = bench_batched(args.num_envs, args.steps, args.repeats, args.configs)
    for row in rows:
        print(json.dumps(row))
    return rows


if __name__ == "__main__":
    main()
