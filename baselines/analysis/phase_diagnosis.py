"""Where a learned policy of a phased task departs from the scripted one, phase by phase.

``python -m baselines.analysis.phase_diagnosis --weights W --seed S --steps N [--fly scripted]``
flies one seeded episode (at most ``N`` control steps) with the learned policy (or the
scripted one) and, at every state visited, compares the learned action with the scripted
label: per observed phase the robot-steps spent in it, the mean absolute error per action
component and the mean absolute label. A small error where the scripted policy flies and
an error as large as the label where the learner flies means the fit is good on the
demonstrations and the learner leaves them (compounding error), not a poor fit. It also
prints how the episode ended (loads stowed, collisions, failure, time).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from baselines.common.seeds import HELDOUT_SEED


@dataclass
class PhaseReport:
    """What :func:`phase_errors` measured."""

    steps: int
    #: phase index -> robot-steps, mean |learned - label| per component, mean |label|
    phases: dict[int, dict[str, Any]] = field(default_factory=dict)
    end: dict[str, Any] = field(default_factory=dict)


def phase_errors(task: str, env_config: dict[str, Any], weights: str, seed: int,
                 max_steps: int, fly: str = "learned") -> PhaseReport:
    """Fly one episode of ``task`` with ``fly`` (``learned`` or ``scripted``) and compare the
    learned policy ``weights`` with the scripted labels at every state, per observed phase."""
    from agents.policies.learned import LearnedPolicy
    from agents.policies.registry import make_scripted
    from cobot_envs import registry

    if fly not in ("learned", "scripted"):
        raise ValueError(f"phase_errors: fly must be 'learned' or 'scripted', got {fly!r}")
    env = registry.parallel_env(task, **env_config)
    phase = env.observation_slices.get("phase")
    if phase is None:
        env.close()
        raise ValueError(f"phase_errors: task {task!r} has no 'phase' observation block")
    expert = make_scripted(task, env, None)
    learner = LearnedPolicy(weights)
    obs, _ = env.reset(seed=seed)
    expert.reset()
    err: dict[int, list[np.ndarray]] = {}
    mag: dict[int, list[np.ndarray]] = {}
    info: dict[str, Any] = {}
    steps = 0
    while env.agents and steps < max_steps:
        label, _ = expert.predict(obs)
        mine, _ = learner.predict(obs)
        for a in env.agents:
            p = int(np.argmax(obs[a][phase]))
            lab = np.clip(np.asarray(label[a], dtype=np.float64), -1.0, 1.0)
            err.setdefault(p, []).append(np.abs(mine[a] - lab))
            mag.setdefault(p, []).append(np.abs(lab))
        obs, _, _, _, infos = env.step(mine if fly == "learned" else label)
        info = next(iter(infos.values()), info)
        steps += 1
    env.close()
    report = PhaseReport(steps)
    for p in sorted(err):
        report.phases[p] = {"robot_steps": len(err[p]),
                            "mean_abs_error": np.mean(err[p], axis=0).round(4).tolist(),
                            "mean_abs_label": np.mean(mag[p], axis=0).round(4).tolist()}
    keep = ("loads_stowed", "loads_total", "collisions", "robot_collisions", "failure",
            "truncation_reason", "time")
    report.end = {k: info[k] for k in keep if k in info}
    return report


def main(argv: list[str] | None = None, prog: str | None = None) -> int:
    """Command line: print the report as JSON."""
    p = argparse.ArgumentParser(prog=prog, description=__doc__)
    p.add_argument("--task", default="unload")
    p.add_argument("--weights", required=True, help=".safetensors file (manifest beside it)")
    p.add_argument("--seed", type=int, default=HELDOUT_SEED)
    p.add_argument("--steps", type=int, default=400, help="at most this many control steps")
    p.add_argument("--fly", choices=["learned", "scripted"], default="learned")
    p.add_argument("--env", action="append", default=[], metavar="FIELD=VALUE",
                   help="task config (default: n_robots=4, n_loads=3 for unload)")
    args = p.parse_args(argv)
    config: dict[str, Any] = {"n_robots": 4, "n_loads": 3} if args.task == "unload" else {}
    for item in args.env:
        key, _, value = item.partition("=")
        config[key] = json.loads(value)
    report = phase_errors(args.task, config, args.weights, args.seed, args.steps, args.fly)
    print(json.dumps({"steps": report.steps, "phases": report.phases, "end": report.end},
                     indent=1, default=str))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
