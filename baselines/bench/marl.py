"""MARL backend throughput: env-steps/s of the env alone, TorchRL's wrapper, the batched adapter.

``python -m baselines.bench.marl [--steps 400] [--repeats 2]`` times, interleaved on the same
config (navigation, 4 robots, velocity mode at 20 Hz: the config the MAPPO run trains),
with uniform random actions, resets included:

* ``env``: :class:`cobot_envs.envs.parallel.CobotParallelEnv` stepped with dicts;
* ``pettingzoo_wrapper``: TorchRL's ``PettingZooWrapper`` over the same env
  (``info_schema="numeric"``), ``rollout(steps)``;
* ``adapter_b{1,8}``: :class:`baselines.marl.env.CobotTorchEnv` with 1 and 8 envs,
  ``rollout`` (env steps counted over the batch).

Prints one JSON object: the best of ``repeats`` for each (robust on a shared machine).
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np
import torch

import cobot_envs

CONFIG: dict[str, Any] = {"n_robots": 4, "action_mode": "velocity", "control_hz": 20,
                          "tracker_hz": 20}


def env_alone(steps: int) -> float:
    """Env-steps/s of the bare ParallelEnv."""
    env = cobot_envs.parallel_env("navigation", **CONFIG)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    t = time.perf_counter()
    for _ in range(steps):
        if not env.agents:
            env.reset()
        env.step({a: rng.uniform(-1, 1, 6) for a in env.agents})
    return steps / (time.perf_counter() - t)


def wrapper(steps: int) -> float:
    """Env-steps/s of TorchRL's PettingZooWrapper."""
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    env = PettingZooWrapper(env=cobot_envs.parallel_env("navigation", info_schema="numeric",
                                                        **CONFIG),
                            use_mask=False, categorical_actions=False, return_state=True)
    env.set_seed(0)
    t = time.perf_counter()
    env.rollout(steps, break_when_any_done=False)
    return steps / (time.perf_counter() - t)


def adapter(steps: int, num_envs: int) -> float:
    """Env-steps/s (summed over the batch) of the batched adapter."""
    from baselines.marl.env import CobotTorchEnv

    env = CobotTorchEnv("navigation", CONFIG, num_envs=num_envs, seed=0)
    per = max(1, steps // num_envs)
    t = time.perf_counter()
    env.rollout(per, break_when_any_done=False)
    return per * num_envs / (time.perf_counter() - t)


def main(argv: list[str] | None = None) -> dict[str, float]:
    """Run the comparison and print it."""
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--steps", type=int, default=400)
    p.add_argument("--repeats", type=int, default=2)
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    best: dict[str, float] = {}
    for _ in range(args.repeats):
        for name, fn in (("env", lambda: env_alone(args.steps)),
                         ("pettingzoo_wrapper", lambda: wrapper(args.steps)),
                         ("adapter_b1", lambda: adapter(args.steps, 1)),
                         ("adapter_b8", lambda: adapter(args.steps, 8))):
            best[name] = round(max(best.get(name, 0.0), fn()), 1)
    print(json.dumps(best))
    return best


if __name__ == "__main__":
    main()
