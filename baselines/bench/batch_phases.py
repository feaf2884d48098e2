"""Where a batched world-step spends its time: ``perf_counter`` around each phase.

``python -m baselines.bench.batch_phases [--configs navigation-1 navigation-4] [--num-envs 8]
[--steps 300] [--physics-hz 60]`` plays ``steps`` batch steps (uniform random actions, the ended
worlds reset) of :class:`~cobot_envs.envs.batched.BatchedParallelEnv` with the MARL adapter's
info keys (:data:`baselines.bench.batched.INFO_KEYS`), once plain (its CPU time per world-step,
the reference) and once with a ``perf_counter`` wrapper around each function of :data:`PHASES`
(no profiler). Each phase's inclusive and exclusive (less the phases inside it) microseconds
per world-step (one step of one world, all its robots) are reported; the wrappers' own cost is
in the gap between the wrapped and the plain totals.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from typing import Any

from baselines.bench.batched import CONFIGS, batch_player

#: The timed phases: label -> (module or class path, attribute); ``task.`` names the task
#: class of the config.
PHASES: dict[str, tuple[str, str]] = {
    "batch step": ("cobot_envs.envs.batched.BatchedParallelEnv", "step"),
    "resets": ("cobot_envs.envs.batched.BatchedParallelEnv", "reset"),
    "validation": ("cobot_envs.envs.batched", "validate_action_rows"),
    "tracker pass": ("cobot_envs.envs.world_stepper.WorldStepper", "_tracker_pass"),
    "physics": ("cobot_envs.envs.stepping", "simulate_worlds"),
    "rotor commands": ("cobot_envs.envs.stepping", "set_rotor_commands_worlds"),
    "substeps (pybullet)": ("cobot_envs.world.sim.ZeroGWorld", "step"),
    "read": ("cobot_envs.envs.stepping", "read_frames"),
    "state reads (pybullet)": ("cobot_envs.envs.stepping", "read_states"),
    "conclude": ("cobot_envs.envs.parallel.CobotParallelEnv", "_conclude"),
    "score": ("task", "score_step"),
    "observation": ("cobot_envs.envs.parallel.CobotParallelEnv", "_observation"),
    "task observe": ("task", "observe"),
    "infos": ("cobot_envs.envs.batched", "numeric_rows"),
}


def _owner(path: str, task_class: type) -> Any:
    import importlib

    if path == "task":
        return task_class
    try:
        return importlib.import_module(path)
    except ModuleNotFoundError:
        module, name = path.rsplit(".", 1)
        return getattr(importlib.import_module(module), name)


class PhaseTimer:
    """Inclusive and exclusive ``perf_counter`` seconds of wrapped functions (nested calls:
    a phase's exclusive time leaves out the phases called inside it)."""

    def __init__(self) -> None:
        self.inclusive: dict[str, float] = {}
        self.exclusive: dict[str, float] = {}
        self.calls: dict[str, int] = {}
        self._stack: list[float] = []
        self._restore: list[tuple[Any, str, Any]] = []

    def wrap(self, owner: Any, attr: str, label: str) -> None:
        """Time ``owner.attr`` under ``label`` until :meth:`restore`."""
        func = getattr(owner, attr)
        self._restore.append((owner, attr, owner.__dict__.get(attr)))
        stack, inc, exc, calls = self._stack, self.inclusive, self.exclusive, self.calls

        def timed(*args: Any, **kwargs: Any) -> Any:
            stack.append(0.0)
            start = time.perf_counter()
            try:
                return func(*args, **kwargs)
            finally:
                took = time.perf_counter() - start
                inner = stack.pop()
                inc[label] = inc.get(label, 0.0) + took
                exc[label] = exc.get(label, 0.0) + took - inner
                calls[label] = calls.get(label, 0) + 1
                if stack:
                    stack[-1] += took

        setattr(owner, attr, timed)

    def restore(self) -> None:
        """Put every wrapped function back."""
        for owner, attr, old in reversed(self._restore):
            if old is None:
                delattr(owner, attr)
            else:
                setattr(owner, attr, old)
        self._restore.clear()


def _played(play: Callable[[int], None], steps: int) -> float:
    start = time.process_time()
    play(steps)
    return time.process_time() - start


def batch_phases(label: str, num_envs: int = 8, steps: int = 300, physics_hz: int = 60,
                 seed: int = 0) -> dict[str, Any]:
    """The phases of ``steps`` batch steps of config ``label`` (:data:`~baselines.bench.
    batched.CONFIGS`): microseconds per world-step, inclusive and exclusive, and the plain
    (unwrapped) CPU time per world-step."""
    task, config = {c[0]: (c[1], c[2]) for c in CONFIGS}[label]
    config = {**config, "physics_hz": physics_hz}
    play, batch = batch_player(task, config, seed, num_envs)
    play(5)  # kernels loaded, pybullet started
    world_steps = steps * num_envs
    plain = _played(play, steps)
    timer = PhaseTimer()
    task_class = type(batch.envs[0].task)
    try:
        for name, (path, attr) in PHASES.items():
            timer.wrap(_owner(path, task_class), attr, name)
        wrapped = _played(play, steps)
    finally:
        timer.restore()
        batch.close()
    us = 1e6 / world_steps
    return {"config": label, "physics_hz": physics_hz, "num_envs": num_envs, "steps": steps,
            "plain_us": round(plain * us, 1), "wrapped_us": round(wrapped * us, 1),
            "phases": {name: {"inclusive_us": round(timer.inclusive[name] * us, 1),
                              "exclusive_us": round(timer.exclusive[name] * us, 1),
                              "calls_per_world_step": round(timer.calls[name] / world_steps, 3)}
                       for name in PHASES if name in timer.calls}}


def format_phases(result: dict[str, Any]) -> str:
    """A text table of :func:`batch_phases`'s result."""
    lines = [f"{result['config']} at {result['physics_hz']} Hz, {result['num_envs']} worlds: "
             f"{result['plain_us']} us per world-step plain, {result['wrapped_us']} wrapped",
             f"{'phase':26s} {'incl us':>9s} {'excl us':>9s} {'calls':>7s}"]
    for name, p in result["phases"].items():
        lines.append(f"{name:26s} {p['inclusive_us']:9.1f} {p['exclusive_us']:9.1f} "
                     f"{p['calls_per_world_step']:7.3f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    """Print the phases of each config (``--json``: one JSON row per config)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--configs", nargs="+", default=["navigation-1", "navigation-4"],
                   choices=[c[0] for c in CONFIGS])
    p.add_argument("--num-envs", type=int, default=8)
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--physics-hz", type=int, default=60)
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    rows = []
    for label in args.configs:
        row = batch_phases(label, args.num_envs, args.steps, args.physics_hz)
        print(json.dumps(row) if args.json else format_phases(row) + "\n", flush=True)
        rows.append(row)
    return rows


if __name__ == "__main__":
    main()
