"""``cobot bench profile``: where the time of a MAPPO iteration goes (collection + update).

``python -m baselines.bench.profile [--case navigation4 transport2 navigation4_b25]
[--iterations 2] [--frames-per-batch 800] [--physics-hz HZ] [--json]`` (also ``cobot bench
profile``) runs BenchMARL's MAPPO with the recipe's settings (hidden ``[128, 128]``, the envs,
``minibatch_size``, ``minibatch_iters`` and options of :data:`CASES`; ``--physics-hz`` sets the
case's ``physics_hz``, 240 unless the case says) for ``iterations`` iterations of
``frames_per_batch`` frames (at least the case's envs, a multiple of them), twice:

1. unprofiled, with ``time.perf_counter`` wrappers around the layers' entry points, which
   give the layers' seconds:

   * ``learner``: BenchMARL's update (``process_batch`` = GAE, the replay buffer's
     ``extend``, every ``_optimizer_loop``: torch forward, backward, Adam);
   * ``collection``: the collector's ``rollout``, made of ``policy + TorchRL`` (the actor's
     forward and the collector's and ``EnvBase.step``'s tensordict work: the collection
     less the adapter's ``_step`` / ``_reset``), the ``adapter`` (:mod:`baselines.marl.env`
     and :mod:`cobot_envs.envs.batched`: dicts and arrays to tensors, the batch's hand-out of
     its worlds' steps, less the suite envs' part) and the ``suite envs``
     (:class:`~cobot_envs.envs.parallel.CobotParallelEnv` ``step`` and ``reset``, and the
     worlds' step the batch runs, :meth:`~cobot_envs.envs.world_stepper.WorldStepper.advance`);
   * ``other``: logging and callbacks inside ``Experiment.run``;

2. under :mod:`cProfile`, which splits the suite envs' time into ``pybullet`` (every
   pybullet C call's own time), each ``cobot_envs/<package>`` (its functions' own time;
   compiled numba kernels count for the function that calls them) and ``numpy / other``
   (the rest). cProfile inflates Python-heavy parts, so these are its fractions, applied to
   the unprofiled suite seconds.

Numba kernels are loaded and pybullet started before either run (:func:`_warm_up`). With
``--plain`` the batch's compiled tracker pass is off
(:attr:`cobot_envs.envs.world_stepper.WorldStepper.compiled`): every world runs its
action mode's own per-robot tracker calls, as the adapter did before the pass (the "before"
column of docs/benchmarks.md). The pass itself (:meth:`~cobot_envs.envs.batched.
WorldStepper._tracker_pass`) counts in the suite envs, as ``cobot_envs/envs``.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import torch


@dataclass(frozen=True)
class Case:
    """One profiled training config (the task, its env config and MAPPO's minibatches)."""

    task: str
    env_config: dict[str, Any]
    minibatch_size: int
    minibatch_iters: int
    marl: dict[str, Any] = field(default_factory=dict)
    n_envs: int = 8


#: The profiled configs: the training interfaces of docs/learning.md and docs/rl_results.md.
CASES: dict[str, Case] = {
    "navigation4": Case("navigation", {"n_robots": 4, "action_mode": "velocity", "control_hz": 20,
                                       "tracker_hz": 20, "goal_bonus": 0.1}, 800, 20),
    "transport2": Case("transport", {"n_robots": 2, "action_mode": "velocity", "control_hz": 10,
                                     "tracker_hz": 10, "energy_weight": 0.0001}, 1000, 12,
                       {"gamma": 0.95}),
    # the first stage of the 4-robot MAPPO recipe of docs/rl_results.md
    # (runs/benchmark/B25_nav4_mappo_s0_arrive)
    "navigation4_b25": Case(
        "navigation", {"n_robots": 4, "action_mode": "setpoint", "control_hz": 10, "tracker_hz": 10,
                       "physics_hz": 60, "finish_at_goal": True, "goal_bonus": 10.0,
                       "energy_weight": 0.0001, "attitude_weight": 1.0, "collision_penalty": 3.0,
                       "separation_weight": 1.0, "wall_weight": 0.5}, 1600, 16,
        {"gamma": 0.95, "obs_norm": True, "initial_std": 0.37}, n_envs=32),
}

#: The nested layers, in print order: (name, parent or "").
LAYERS: tuple[tuple[str, str], ...] = (
    ("total", ""), ("learner", "total"), ("collection", "total"), ("other", "total"),
    ("policy + TorchRL", "collection"), ("adapter", "collection"), ("suite envs", "collection"),
    ("pybullet", "suite envs"))


class Timers:
    """Seconds spent inside wrapped callables (:meth:`wrap`), summed over calls."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    def wrap(self, owner: Any, attr: str, name: str) -> None:
        """Replace ``owner.attr`` (a class or an instance) by a timed call of it, until the
        ``with`` block ends."""
        inner = getattr(owner, attr)
        clock, seconds = time.perf_counter, self.seconds
        seconds.setdefault(name, 0.0)

        def timed(*args: Any, **kwargs: Any) -> Any:
            t = clock()
            try:
                return inner(*args, **kwargs)
            finally:
                seconds[name] += clock() - t

        self._restore.append((owner, attr, vars(owner).get(attr)))
        setattr(owner, attr, timed)

    def __enter__(self) -> Timers:
        self._restore: list[tuple[Any, str, Any]] = []
        return self

    def __exit__(self, *exc: Any) -> None:
        for owner, attr, old in reversed(self._restore):
            if old is None:
                delattr(owner, attr)
            else:
                setattr(owner, attr, old)


def timed_layers(exp: Any, env_cls: type) -> dict[str, float]:
    """The layers' seconds of ``exp.run()`` from perf_counter wrappers (no profiler)."""
    from cobot_envs.envs.parallel import CobotParallelEnv
    from cobot_envs.envs.world_stepper import WorldStepper

    with Timers() as t:
        for attr in ("_step", "_reset"):
            t.wrap(env_cls, attr, "env")
        for attr in ("step", "reset"):
            t.wrap(CobotParallelEnv, attr, "suite envs")
        t.wrap(WorldStepper, "advance", "suite envs")  # the batch's worlds (the pass in it)
        t.wrap(type(exp), "_optimizer_loop", "learner")
        t.wrap(exp.algorithm, "process_batch", "learner")
        for buffer in exp.replay_buffers.values():
            t.wrap(buffer, "extend", "learner")
        t.wrap(exp.collector, "rollout", "collection")
        start = time.perf_counter()
        exp.run()
        total = time.perf_counter() - start
    s = t.seconds
    return {"total": total, "learner": s["learner"], "collection": s["collection"],
            "other": total - s["learner"] - s["collection"],
            "policy + TorchRL": s["collection"] - s["env"], "adapter": s["env"] - s["suite envs"],
            "suite envs": s["suite envs"]}


def suite_split(stats: pstats.Stats) -> dict[str, float]:
    """Own time in the suite envs by part, from a profile: ``pybullet`` (every pybullet C
    call), each ``cobot_envs/<package>`` (its functions' own time) and ``numpy / other``
    (the rest of the cumulative time of ``CobotParallelEnv.step`` and ``reset`` and of
    ``WorldStepper.advance``)."""
    suite = 0.0
    parts: dict[str, float] = {"pybullet": 0.0}
    for (path, _line, fname), row in stats.stats.items():  # type: ignore[attr-defined]
        if (path.endswith("cobot_envs/envs/parallel.py") and fname in ("step", "reset")) or \
                (path.endswith("cobot_envs/envs/world_stepper.py") and fname == "advance"):
            suite += row[3]
        if path == "~" and "pybullet" in fname:
            parts["pybullet"] += row[2]
        elif "cobot_envs/" in path:
            pkg = "cobot_envs/" + path.split("cobot_envs/", 1)[1].split("/", 1)[0]
            pkg = pkg.removesuffix(".py")
            parts[pkg] = parts.get(pkg, 0.0) + row[2]
    parts["numpy / other"] = suite - sum(parts.values())
    return {k: v / suite for k, v in sorted(parts.items(), key=lambda kv: -kv[1])}


def _warm_up(case: Case) -> None:
    """Numba kernels compiled or loaded, pybullet started: outside every timing."""
    import numpy as np

    import cobot_envs

    env = cobot_envs.parallel_env(case.task, **case.env_config)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(5):
        if not env.agents:
            env.reset()
        env.step({a: rng.uniform(-1, 1, 6) for a in env.agents})
    env.close()


def _experiment(case: Case, frames_per_batch: int, iterations: int, run: Path) -> Any:
    from baselines.marl import benchmarl as bm
    from baselines.marl.config import MarlConfig

    cfg = MarlConfig(task=case.task, env_config=dict(case.env_config), n_envs=case.n_envs, seed=0,
                     frames=frames_per_batch * iterations, frames_per_batch=frames_per_batch,
                     minibatch_size=min(case.minibatch_size, frames_per_batch),
                     minibatch_iters=case.minibatch_iters, hidden=[128, 128],
                     checkpoint_every=frames_per_batch * iterations, out=str(run), **case.marl)
    return bm.build_experiment(cfg, run, [])


def profile_case(name: str, frames_per_batch: int = 800, iterations: int = 2,
                 plain: bool = False, physics_hz: int | None = None) -> dict[str, Any]:
    """The layers of ``iterations`` MAPPO iterations of :data:`CASES` ``name`` (its
    ``physics_hz`` replaced when given): seconds of an unprofiled run (perf_counter
    wrappers), and the suite envs' time split by a profiled run of the same config
    (fractions, applied to the unprofiled suite seconds)."""
    from baselines.marl.env import CobotTorchEnv
    from cobot_envs.envs.world_stepper import WorldStepper

    case = CASES[name]
    if physics_hz is not None:
        case = replace(case, env_config={**case.env_config, "physics_hz": physics_hz})
    if frames_per_batch < case.n_envs or frames_per_batch % case.n_envs:
        raise ValueError(f"--frames-per-batch must be a positive multiple of case {name!r}'s "
                         f"{case.n_envs} envs, got {frames_per_batch}")
    torch.set_num_threads(1)
    _warm_up(case)
    pass_on = WorldStepper._tracker_pass
    if plain:
        WorldStepper._tracker_pass = lambda self, dicts: False  # type: ignore[method-assign]
    out: dict[str, Any] = {"case": name, "task": case.task, "env_config": case.env_config,
                           "frames_per_batch": frames_per_batch, "iterations": iterations,
                           "compiled_tracker": not plain}
    try:
        with tempfile.TemporaryDirectory() as tmp:
            exp = _experiment(case, frames_per_batch, iterations, Path(tmp) / "timed")
            layers = timed_layers(exp, CobotTorchEnv)
            exp = _experiment(case, frames_per_batch, iterations, Path(tmp) / "prof")
            prof = cProfile.Profile()
            prof.runcall(exp.run)
    finally:
        WorldStepper._tracker_pass = pass_on  # type: ignore[method-assign]
    fractions = suite_split(pstats.Stats(prof))
    for k, f in fractions.items():
        layers[k] = f * layers["suite envs"]
    total = layers["total"]
    frames = frames_per_batch * iterations
    out["seconds"] = {k: round(v, 3) for k, v in layers.items()}
    out["percent"] = {k: round(100 * v / total, 1) for k, v in layers.items()}
    out["us_per_env_step"] = {k: round(1e6 * v / frames, 1) for k, v in layers.items()}
    return out


def format_profile(result: dict[str, Any]) -> str:
    """A Markdown table of one :func:`profile_case` result."""
    sec, pct, us = result["seconds"], result["percent"], result["us_per_env_step"]
    parents = dict(LAYERS)
    lines = [f"{result['case']} ({result['task']}, {result['env_config']}), "
             f"{result['iterations']} x {result['frames_per_batch']} frames, compiled tracker "
             f"pass {'on' if result['compiled_tracker'] else 'off'}",
             "| layer | part of | s | us per env step | % of total |", "|---|---|---:|---:|---:|"]
    for k in sec:
        parent = parents.get(k, "suite envs")
        lines.append(f"| {k} | {parent or '-'} | {sec[k]:.3f} | {us[k]:.0f} | {pct[k]:.1f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    """Profile the chosen cases and print their tables (or JSON)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--case", nargs="+", choices=list(CASES), default=list(CASES))
    p.add_argument("--iterations", type=int, default=2)
    p.add_argument("--frames-per-batch", type=int, default=800)
    p.add_argument("--plain", action="store_true", help="the batch's compiled tracker pass off")
    p.add_argument("--physics-hz", type=int, default=None,
                   help="the cases' physics rate (default: each case's own, 240 unless it says)")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    results = [profile_case(c, args.frames_per_batch, args.iterations, args.plain, args.physics_hz)
               for c in args.case]
    for r in results:
        print(json.dumps(r) if args.json else format_profile(r) + "\n")
    return results


if __name__ == "__main__":
    main()
