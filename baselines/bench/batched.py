"""``cobot bench batched``: sustained env-steps/s of the batched env against the single env.

``python -m baselines.bench.batched [--num-envs 8] [--steps 800] [--rounds 10] [--repeats 3]
[--plain]`` times, paired in one process (single-threaded: the figures are per core), for every
config of :data:`CONFIGS` (the training interfaces: velocity actions at the control rates the RL
recipes use), with uniform random actions, the players of :data:`PLAYERS`:

* ``single_240`` / ``single_60``: one :class:`~cobot_envs.envs.parallel.CobotParallelEnv`
  (numeric infos) at ``physics_hz`` 240 (the default) / 60;
* ``batched_60`` / ``batched_240``: a :class:`~cobot_envs.envs.batched.BatchedParallelEnv` of
  ``num_envs`` worlds at that physics rate (its env-steps summed over the worlds), carrying the
  numeric info keys the MARL adapter asks for (:data:`INFO_KEYS`);
* with ``--plain``, ``plain_60``: the 60 Hz batch with its compiled tracker pass off (each
  world's own tracker calls), what the pass alone gains.

Each starts from ``reset(seed)`` and plays ``steps`` steps (every world of a batch plays them
too; :data:`DEFAULT_STEPS`), its episodes' resets inside the clock, in ``rounds`` slices that
alternate between the players, so that a change of the machine's load falls on all of them
alike. A repeat's rate is its steps over the process CPU time of its slices (per core, whatever
else runs), with the wall-clock rate beside it; each figure is the median over ``repeats`` with
the best beside it, and ``<player>_ratio`` is the player's CPU-time median over
``single_240``'s (the single env as it is used today).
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
from cobot_envs.envs.info_schema import numeric_keys
from cobot_envs.registry import make_task

#: The timed configs: (label, task, config fields).
CONFIGS: tuple[tuple[str, str, dict[str, Any]], ...] = tuple(
    (f"{task}-{n}", task, {"n_robots": n, "action_mode": "velocity", "control_hz": hz,
                           "tracker_hz": hz})
    for task, n, hz in (("navigation", 1, 20), ("navigation", 4, 20), ("navigation", 16, 20),
                        ("transport", 2, 10), ("unload", 4, 20)))
#: The players: name -> (batched, physics_hz, compiled tracker pass); the first is the
#: reference of every ratio.
PLAYERS: dict[str, tuple[bool, int, bool]] = {
    "single_240": (False, 240, True), "single_60": (False, 60, True),
    "batched_60": (True, 60, True), "batched_240": (True, 240, True)}
#: The ``--plain`` player.
PLAIN: dict[str, tuple[bool, int, bool]] = {"plain_60": (True, 60, False)}
#: The numeric info keys the batches carry: those of ``baselines.marl.env.INFO_KEYS`` (kept
#: equal by ``tests/baselines/bench/test_bench_batched.py``) that the task has.
INFO_KEYS: tuple[str, ...] = ("success", "at_goal", "agent_collisions", "robot_collisions")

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
    (``compiled``: its compiled tracker pass where it applies; the :data:`INFO_KEYS` of the
    task carried)."""
    schema = numeric_keys(make_task(task, **config).info_metrics)
    batch = BatchedParallelEnv(task, num_envs, tuple(k for k in INFO_KEYS if k in schema),
                               **config)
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
           seed: int, players: dict[str, tuple[bool, int, bool]] | None = None
           ) -> dict[str, tuple[float, float]]:
    """``(CPU-time rate, wall rate)`` of each of ``players`` (default :data:`PLAYERS`) over
    ``steps`` steps each, alternating in ``rounds`` slices."""
    made = {}
    for name, (batched, hz, compiled) in (players or PLAYERS).items():
        cfg = {**config, "physics_hz": hz}
        made[name] = (batch_player(task, cfg, seed, num_envs, compiled) if batched else
                      single_player(task, cfg, seed)) + (num_envs if batched else 1,)
    cpu = dict.fromkeys(made, 0.0)
    wall = dict.fromkeys(made, 0.0)
    edges = np.linspace(0, steps, rounds + 1).astype(int)
    for k in np.diff(edges):
        for name, (play, _, _) in made.items():
            c, w = time.process_time(), time.perf_counter()
            play(int(k))
            cpu[name] += time.process_time() - c
            wall[name] += time.perf_counter() - w
    out = {}
    for name, (_, env, worlds) in made.items():
        out[name] = (worlds * steps / cpu[name], worlds * steps / wall[name])
        env.close()
    return out


def bench_batched(num_envs: int = 8, steps: int = DEFAULT_STEPS, rounds: int = 10,
                  repeats: int = 3, labels: list[str] | None = None, plain: bool = False
                  ) -> list[dict[str, Any]]:
    """One row per config of :data:`CONFIGS` (``labels``: a subset by label; ``plain``: the
    :data:`PLAIN` player too)."""
    players = {**PLAYERS, **(PLAIN if plain else {})}
    reference = next(iter(PLAYERS))
    rows = []
    for label, task, config in CONFIGS:
        if labels and label not in labels:
            continue
        paired(task, config, 5, 2, 1, 0, players)  # kernels loaded, pybullet started
        runs = [paired(task, config, steps, num_envs, rounds, r, players) for r in range(repeats)]
        row: dict[str, Any] = {"config": label, "steps": steps, "num_envs": num_envs}
        for name in players:
            cpu = [r[name][0] for r in runs]
            row[f"{name}_median"] = round(statistics.median(cpu), 1)
            row[f"{name}_best"] = round(max(cpu), 1)
            row[f"{name}_wall_median"] = round(statistics.median(r[name][1] for r in runs), 1)
        for name in players:
            if name != reference:
                row[f"{name}_ratio"] = round(row[f"{name}_median"] / row[f"{reference}_median"],
                                             3)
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
    p.add_argument("--plain", action="store_true", help="also the batch without its compiled "
                                                        "tracker pass (plain_60)")
    args = p.parse_args(argv)
    rows = bench_batched(args.num_envs, args.steps, args.rounds, args.repeats, args.configs,
                         args.plain)
    for row in rows:
        print(json.dumps(row), flush=True)
    return rows


if __name__ == "__main__":
    main()
