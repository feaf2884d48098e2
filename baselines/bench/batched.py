"""``cobot bench batched``: sustained env-steps/s of the batched env against the single env.

``python -m baselines.bench.batched [--num-envs 8] [--steps 800] [--rounds 10] [--repeats 3]``
times, paired in one process (single-threaded: the figures are per core), for every config of
:data:`CONFIGS` (the training interfaces: velocity actions at the control rates the RL recipes
use), with uniform random actions:

* ``single``: one :class:`~cobot_envs.envs.parallel.CobotParallelEnv` (numeric infos);
* ``batched``: a :class:`~cobot_envs.envs.batched.BatchedParallelEnv` of ``num_envs`` worlds
  (its env-steps summed over the worlds);
* ``plain``: the same batch with its compiled tracker pass off (each world's own tracker
  calls), what the pass alone gains.

Each of the three starts from ``reset(seed)`` and plays ``steps`` steps (every world of a batch
plays them too; :data:`DEFAULT_STEPS`), its
episodes' resets inside the clock, in ``rounds`` slices that alternate between the three, so
that a change of the machine's load falls on all of them alike. A repeat's rate is its steps
over the process CPU time of its slices (per core, whatever else runs), with the wall-clock
rate beside it; each figure is the median over ``repeats`` with the best beside it, ``ratio``
is batched / single of the CPU-time medians.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable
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


#: Steps each player plays: one whole time-limited navigation episode at 20 Hz (its
#: ``max_steps``); transport and unload episodes end before that with random actions.
DEFAULT_STEPS = 800


def single_player(task: str, config: dict[str, Any], seed: int) -> tuple[Callable[[int], None],
                                                                          Any]:
    """A function playing ``k`` more steps of one env (reset at each episode's end), and the
    env."""
    env = cobot_envs.parallel_env(task, info_schema="numeric", **config)
    rng = np.random.default_rng(seed)
    agents = env.possible_agents
    started = [False]

    def play(k: int) -> None:
        if not started[0]:
            env.reset(seed=seed)
            started[0] = True
        for act in rng.uniform(-1.0, 1.0, (k, env.task.n, 6)):
            if not env.agents:
                env.reset()
            live = env.agents
            env.step({a: act[j] for j, a in enumerate(agents) if a in live})

    return play, env


def batch_player(task: str, config: dict[str, Any], seed: int, num_envs: int,
                 compiled: bool = True) -> tuple[Callable[[int], None], Any]:
    """A function playing ``k`` more batch steps (the ended worlds reset), and the batch
    (``compiled``: its compiled tracker pass where it applies)."""
    batch = BatchedParallelEnv(task, num_envs, **config)
    batch.stepper.compiled = batch.stepper.compiled and compiled
    rng = np.random.default_rng(seed)
    started = [False]

    def play(k: int) -> None:
        if not started[0]:
            batch.reset(seed=seed)
            started[0] = True
        for _ in range(k):
            batch.step(rng.uniform(-1.0, 1.0, (num_envs, batch.n, 6)))
            ended = batch.terminated | batch.truncated
            if ended.any():
                batch.reset(mask=ended)

    return play, batch


def paired(task: str, config: dict[str, Any], steps: int, num_envs: int, rounds: int,
           seed: int) -> dict[str, tuple[float, float]]:
    """``(CPU-time rate, wall rate)`` of single, batched and plain over ``steps`` steps each,
    alternating in ``rounds`` slices."""
    players = {"single": single_player(task, config, seed),
               "batched": batch_player(task, config, seed, num_envs),
               "plain": batch_player(task, config, seed, num_envs, compiled=False)}
    cpu = dict.fromkeys(players, 0.0)
    wall = dict.fromkeys(players, 0.0)
    edges = np.linspace(0, steps, rounds + 1).astype(int)
    for k in np.diff(edges):
        for name, (play, _) in players.items():
            c, w = time.process_time(), time.perf_counter()
            play(int(k))
            cpu[name] += time.process_time() - c
            wall[name] += time.perf_counter() - w
    out = {}
    for name, (_, env) in players.items():
        worlds = 1 if name == "single" else num_envs
        out[name] = (worlds * steps / cpu[name], worlds * steps / wall[name])
        env.close()
    return out


def bench_batched(num_envs: int = 8, steps: int = DEFAULT_STEPS, rounds: int = 10,
                  repeats: int = 3, labels: list[str] | None = None) -> list[dict[str, Any]]:
    """One row per config of :data:`CONFIGS` (``labels``: a subset by label)."""
    rows = []
    for label, task, config in CONFIGS:
        if labels and label not in labels:
            continue
        n_steps = steps
        paired(task, config, 5, 2, 1, 0)  # kernels loaded, pybullet started
        runs = [paired(task, config, n_steps, num_envs, rounds, seed=r) for r in range(repeats)]
        row: dict[str, Any] = {"config": label, "steps": n_steps, "num_envs": num_envs}
        for name in ("single", "batched", "plain"):
            cpu = [r[name][0] for r in runs]
            row[f"{name}_median"] = round(statistics.median(cpu), 1)
            row[f"{name}_best"] = round(max(cpu), 1)
            row[f"{name}_wall_median"] = round(statistics.median(r[name][1] for r in runs), 1)
        row["ratio"] = round(row["batched_median"] / row["single_median"], 3)
        rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    """Run the comparison and print one JSON row per config."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--num-envs", type=int, default=8)
    p.add_argument("--steps", type=int, default=DEFAULT_STEPS)
    p.add_argument("--rounds", type=int, default=10)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--configs", nargs="+", default=None, choices=[c[0] for c in CONFIGS])
    args = p.parse_args(argv)
    rows = bench_batched(args.num_envs, args.steps, args.rounds, args.repeats, args.configs)
    for row in rows:
        print(json.dumps(row), flush=True)
    return rows


if __name__ == "__main__":
    main()
