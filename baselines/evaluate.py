"""``cobot evaluate``: score a policy on every task over seeded episodes.

    cobot evaluate --policy scripted --out results/eval            # 100 episodes per task
    cobot evaluate --policy random --out /tmp/eval --quick          # 5 episodes per task
    cobot evaluate --policy scripted --tasks transport --episodes 20 --out DIR
    cobot evaluate --policy scripted --tasks unload --workers 2 --out DIR

Prints a table and writes ``DIR/evaluation.json`` (summaries and every
episode), ``DIR/evaluation.md`` and ``DIR/evaluation.csv``. Columns: success
rate with its Wilson 95 % interval (for ``unload`` the rate of loads stowed,
over all loads), time to success, minimum robot separation, collisions
(contact onsets: robot-robot, robot-wall, load-wall ...), peak contact
impulse, energy (rotor power proxy). Success for ``navigation`` also needs
zero robot collisions. Any object with SB3's ``predict`` can be scored
through :func:`evaluate_policy`.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

#: Evaluation settings per row: (row name, task, env config, scripted variant).
ROWS: tuple[tuple[str, str, dict[str, Any], str | None], ...] = (
    ("navigation", "navigation", {"n_robots": 4}, None),
    ("approach", "approach", {}, None),
    ("grasp", "grasp", {}, None),
    ("transport-centralised", "transport", {"n_robots": 2}, "centralised"),
    ("transport-decentralised", "transport", {"n_robots": 2}, "decentralised"),
    ("placement", "placement", {}, None),
    ("unload", "unload", {"n_robots": 4, "n_loads": 3}, None),
)

#: Acceptance targets of the issue (success fraction) per row.
TARGETS: dict[str, float] = {"navigation": 0.95, "approach": 0.95, "grasp": 0.95,
                             "transport-centralised": 0.95, "transport-decentralised": 0.95,
                             "placement": 0.95, "unload": 0.90}


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % by default)."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


class RandomPolicy:
    """Uniform random actions (seeded), with SB3's ``predict``."""

    def __init__(self, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)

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
    if hasattr(policy, "reset"):
        policy.reset()
    info: dict[str, Any] = {}
    steps, start = 0, True
    while env.agents:
        act, _ = policy.predict(obs, episode_start=start)
        start = False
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


def summarise(name: str, task: str, results: list[EpisodeResult]) -> dict[str, Any]:
    """Row of the evaluation table."""
    units = sum(r.units for r in results)
    done = sum(r.units_done for r in results)
    lo, hi = wilson_interval(done, units)
    times = [r.time for r in results if r.success]
    seps = [r.min_separation for r in results if r.min_separation < 1e3]
    return {"row": name, "task": task, "episodes": len(results), "units": units,
            "success_rate": done / units if units else 0.0, "ci95_low": lo, "ci95_high": hi,
            "episode_success_rate": float(np.mean([r.success for r in results])),
            "time_to_goal_mean": float(np.mean(times)) if times else float("nan"),
            "min_separation": float(min(seps)) if seps else float("nan"),
            "collisions_mean": float(np.mean([r.collisions for r in results])),
            "robot_collisions_total": float(sum(r.robot_collisions for r in results)),
            "peak_impulse_max": float(max(r.peak_impulse for r in results)),
            "energy_mean": float(np.mean([r.energy for r in results])),
            "target": TARGETS.get(name),
            "failures": sorted({r.failure or r.truncation for r in results if not r.success})}


def _episodes(task: str, make_policy: Callable[[Any], Any], seeds: list[int],
              config: dict[str, Any], name: str, progress: bool) -> list[EpisodeResult]:
    from cobot_envs import registry

    env = registry.parallel_env(task, **config)
    policy = make_policy(env)
    results = []
    for seed in seeds:
        results.append(run_episode(env, policy, seed, task))
        if progress:
            r = results[-1]
            print(f"  {name} seed {seed}: "
                  f"{'ok' if r.success else 'FAIL ' + (r.failure or r.truncation)} "
                  f"t={r.time:.1f}s", flush=True)
    env.close()
    return results


def _worker(args: tuple[Any, ...]) -> list[EpisodeResult]:
    task, variant, seeds, config, name, progress = args
    return _episodes(task, scripted_factory(task, variant) if variant != "<random>"
                     else (lambda env: RandomPolicy(seeds[0])), seeds, config, name, progress)


def evaluate_policy(task: str, make_policy: Callable[[Any], Any], episodes: int = 100,
                    seed: int = 0, config: dict[str, Any] | None = None,
                    name: str | None = None, progress: bool = False, workers: int = 1,
                    variant: str | None = None) -> dict[str, Any]:
    """Score ``make_policy(env)`` on ``task`` over seeds ``seed .. seed + episodes - 1``.

    Every episode is seeded on its own (``env.reset(seed=s)``, policy reset), so the
    result does not depend on ``workers``; with ``workers > 1`` the seeds are split
    over processes, each rebuilding the scripted policy ``variant`` (``make_policy``
    is then not used: it may not pickle).

    Returns:
        ``{"summary": row dict, "episodes": [EpisodeResult dicts], "config": config}``.
    """
    config = dict(config or {})
    name = name or task
    seeds = list(range(seed, seed + episodes))
    t0 = time.perf_counter()
    if workers <= 1:
        results = _episodes(task, make_policy, seeds, config, name, progress)
    else:
        import multiprocessing as mp

        chunks = [seeds[k::workers] for k in range(workers) if seeds[k::workers]]
        with mp.get_context("spawn").Pool(len(chunks)) as pool:
            parts = pool.map(_worker, [(task, variant, c, config, name, progress)
                                       for c in chunks])
        results = sorted((r for p in parts for r in p), key=lambda r: r.seed)
    summary = summarise(name, task, results)
    summary["wall_seconds"] = time.perf_counter() - t0
    return {"summary": summary, "episodes": [r.__dict__ for r in results], "config": config}


def scripted_factory(task: str, variant: str | None) -> Callable[[Any], Any]:
    """``env -> scripted policy`` of a task."""
    from agents.policies.registry import make_scripted

    return lambda env: make_scripted(task, env, variant)


def rows_for(tasks: list[str] | None) -> list[tuple[str, str, dict[str, Any], str | None]]:
    """The rows selected by task or row names (all by default)."""
    if not tasks:
        return list(ROWS)
    out = [r for r in ROWS if r[0] in tasks or r[1] in tasks]
    unknown = set(tasks) - {r[0] for r in ROWS} - {r[1] for r in ROWS}
    if unknown:
        raise ValueError(f"unknown task/row {sorted(unknown)}; rows: {[r[0] for r in ROWS]}")
    return out


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.3g}"
    return str(v)


COLUMNS = ("row", "episodes", "success_rate", "ci95_low", "ci95_high", "time_to_goal_mean",
           "min_separation", "collisions_mean", "peak_impulse_max", "energy_mean")


def markdown(rows: list[dict[str, Any]], header: str = "") -> str:
    """The evaluation table in Markdown."""
    lines = [header] if header else []
    lines += ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(_fmt(r[c]) for c in COLUMNS) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def write_outputs(out: Path, payload: dict[str, Any]) -> None:
    """evaluation.json / .md / .csv in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    rows = [r["summary"] for r in payload["results"]]
    (out / "evaluation.json").write_text(json.dumps(payload, indent=1, default=float))
    (out / "evaluation.md").write_text(markdown(rows, f"# cobot evaluate --policy "
                                                      f"{payload['policy']}\n"))
    with open(out / "evaluation.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(COLUMNS) + ["target", "wall_seconds"],
                                extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)


def run(args: argparse.Namespace) -> int:
    """Evaluate, print the table, write the files; returns 0."""
    episodes = args.episodes if args.episodes is not None else (5 if args.quick else 100)
    results = []
    for name, task, config, variant in rows_for(args.tasks):
        if args.policy == "learned":
            from agents.policies.learned import LearnedPolicy, shipped_weights

            weights = shipped_weights(task)
            if not weights.exists():
                print(f"{name:24s} no shipped weights ({weights.name})", flush=True)
                continue
            trained = json.loads(weights.with_suffix(".json").read_text())["config"]["env_config"]
            if trained.get("n_robots", 1) != config.get("n_robots", 1):
                config = {**config, "n_robots": trained.get("n_robots", 1)}
                name = f"{name}-{config['n_robots']}robot"
            # the trained rates, action mode and reward weights; the same scenarios and
            # success criteria as the other policies
            config = {**config, **trained}
            factory = (lambda w: lambda env: LearnedPolicy(w))(weights)
            variant = None
        elif args.policy == "scripted":
            from agents.policies.registry import SCRIPTED_MODE

            config = {**config, "action_mode": SCRIPTED_MODE[task]}
            factory = scripted_factory(task, variant)
        else:
            if variant == "decentralised":
                continue  # one random row per task
            config = {**config, "action_mode": "wrench"}
            factory = (lambda seed: lambda env: RandomPolicy(seed))(args.seed)
            variant = "<random>"
        res = evaluate_policy(task, factory, episodes, args.seed, config, name,
                              progress=args.verbose, workers=args.workers, variant=variant)
        results.append(res)
        s = res["summary"]
        print(f"{name:24s} success {s['success_rate']:.3f} "
              f"[{s['ci95_low']:.3f}, {s['ci95_high']:.3f}] over {s['units']} "
              f"({s['wall_seconds']:.0f} s)", flush=True)
    payload = {"policy": args.policy, "episodes": episodes, "seed": args.seed,
               "results": results}
    write_outputs(Path(args.out), payload)
    print(markdown([r["summary"] for r in results]))
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``cobot evaluate``."""
    p = sub.add_parser("evaluate", help="score scripted or random policies on every task")
    p.add_argument("--policy", choices=["scripted", "random", "learned"], default="scripted")
    p.add_argument("--out", required=True, help="output folder (JSON, Markdown, CSV)")
    p.add_argument("--quick", action="store_true", help="5 episodes per task")
    p.add_argument("--episodes", type=int, default=None, help="episodes per task (default 100)")
    p.add_argument("--seed", type=int, default=0, help="first episode seed")
    p.add_argument("--tasks", nargs="*", default=None, help="rows or tasks (default: all)")
    p.add_argument("--verbose", action="store_true", help="print every episode")
    p.add_argument("--workers", type=int, default=1, help="processes per row (seeds split)")
    p.set_defaults(func=run)
