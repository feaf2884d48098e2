"""One seeded episode of ``cobot evaluate``: the random policy, :class:`EpisodeResult` and
:func:`run_episode` (the bottom of the evaluator: it imports no other evaluator module)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


class RandomPolicy:
    """Uniform random actions (seeded), with SB3's ``predict``.

    ``reset(episode_seed)`` reseeds from ``(seed, episode_seed)``, so an episode's
    actions depend on its own seed only (not on which episodes ran before).
    """

    def __init__(self, seed: int = 0) -> None:
        self.seed = seed
        self.rng = np.random.default_rng(seed)

    def reset(self, episode_seed: int | None = None) -> None:
        """Reseed for an episode (no argument: keep the current stream)."""
        if episode_seed is not None:
            self.rng = np.random.default_rng([self.seed, episode_seed])

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[Any, Any]:
        """Random actions shaped like the observation container."""
        if isinstance(observation, dict):
            return {a: self.rng.uniform(-1, 1, 6).astype(np.float32) for a in observation}, state
        obs = np.asarray(observation)
        shape = (6,) if obs.ndim == 1 else (obs.shape[0], 6)
        return self.rng.uniform(-1, 1, shape).astype(np.float32), state


@dataclass
class EpisodeResult:
    """Metrics of one episode (JSON-ready)."""

    seed: int
    success: bool
    units: int  # what success counts: 1 per episode, or loads for unload
    units_done: int
    time: float
    steps: int
    min_separation: float
    min_wall_gap: float
    collisions: float
    robot_collisions: float
    peak_impulse: float
    energy: float
    failure: str
    truncation: str
    extra: dict[str, float] = field(default_factory=dict)


def run_episode(env: Any, policy: Any, seed: int, task: str) -> EpisodeResult:
    """One seeded episode of a parallel env with a ``predict`` policy."""
    obs, _ = env.reset(seed=seed)
    if isinstance(policy, RandomPolicy):
        policy.reset(seed)
    elif hasattr(policy, "reset"):
        policy.reset()
    info: dict[str, Any] = {}
    steps, start = 0, True
    while env.agents:
        act, _ = policy.predict(obs, episode_start=start)
        start = False
        if len(act) != len(env.agents):  # robots that finished alone (per-robot termination)
            act = {a: act[a] for a in env.agents}
        obs, _, _, _, infos = env.step(act)
        info = next(iter(infos.values()))
        steps += 1
    peak = max((v for k, v in info.items() if k.startswith("peak_impulse_")), default=0.0)
    if task == "unload":
        units, done = int(info["loads_total"]), int(info["loads_stowed"])
    else:
        units, done = 1, int(bool(info["success"]))
        if task == "navigation" and info["robot_collisions"] > 0:
            done = 0
    keep = ("distance_to_goal", "standoff_error", "grasp_distance", "load_distance_to_goal",
            "slot_distance", "load_mass", "loads_stowed")
    return EpisodeResult(seed, done == units, units, done, float(info["time"]), steps,
                         float(info["min_separation"]), float(info["min_wall_gap"]),
                         float(info["collisions"]), float(info["robot_collisions"]), float(peak),
                         float(info["energy"]), str(info["failure"]),
                         str(info["truncation_reason"]),
                         {k: float(info[k]) for k in keep if k in info})
