"""``cobot bench physics-rate``: the error of a training physics rate against 240 Hz.

``python -m baselines.bench.physics_rate [--rates 120 60] [--seeds 20] [--seconds 10]`` plays
each config of :data:`CONFIGS` (the training interfaces) at the default 240 Hz and at each
lower ``physics_hz``, from the same ``reset(seed)`` and under the same open-loop action sequence
(a smooth random one: every component a random walk clipped to [-0.3, 0.3], held for a
whole control step, drawn once per seed), and compares the true robot states step by step. The
tracker closes the loop on the actions' references at every control step, so the difference
is what the coarser integration does to the tracked flight, not a drift of open-loop physics.

Reported per config and rate, over seeds (median, with the largest beside it): the position
and attitude difference of every robot at 1 s, 5 s and the end of the window, the largest over
the window, and the speed difference at the end. An episode's comparison stops at the first
contact at either rate (contacts are not smooth: after one, the two rollouts are different
events) or at the episode's end, and the report says how many seeds reached the end of the
window contact-free.
"""

from __future__ import annotations

import argparse
import json
import statistics
from typing import Any

import numpy as np

import cobot_envs
from cobot_envs.geometry.quaternion import attitude_error

#: The compared configs: (label, task, config fields).
CONFIGS: tuple[tuple[str, str, dict[str, Any]], ...] = (
    ("navigation-1 velocity 20 Hz", "navigation",
     {"n_robots": 1, "action_mode": "velocity", "control_hz": 20, "tracker_hz": 20}),
    ("navigation-4 velocity 20 Hz", "navigation",
     {"n_robots": 4, "action_mode": "velocity", "control_hz": 20, "tracker_hz": 20}),
    ("navigation-4 setpoint 10 Hz", "navigation",
     {"n_robots": 4, "action_mode": "setpoint", "control_hz": 10, "tracker_hz": 10}),
    ("transport-2 velocity 10 Hz", "transport",
     {"n_robots": 2, "action_mode": "velocity", "control_hz": 10, "tracker_hz": 10}),
)

#: The reference rate (the suite's default ``physics_hz``).
REFERENCE_HZ = 240


def action_sequence(seed: int, steps: int, n: int, step_size: float = 0.05,
                    bound: float = 0.3) -> np.ndarray:
    """A smooth open-loop sequence ``(steps, n, 6)``: random walks clipped to
    ``[-bound, bound]`` (gentle enough that most robots fly seconds without a contact)."""
    rng = np.random.default_rng(seed)
    walk = np.cumsum(rng.normal(0.0, step_size, (steps, n, 6)), axis=0)
    return np.clip(walk, -bound, bound)


def rollout(task: str, config: dict[str, Any], physics_hz: int, seed: int,
            actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """True robot positions, quaternions and velocities after each step ``(steps, n, .)``,
    and the number of steps played before the first contact (or the sequence's end)."""
    env = cobot_envs.parallel_env(task, physics_hz=physics_hz, **config)
    env.reset(seed=seed)
    agents = list(env.possible_agents)
    n = len(agents)
    steps = len(actions)
    pos, quat, vel = np.zeros((steps, n, 3)), np.zeros((steps, n, 4)), np.zeros((steps, n, 3))
    played = steps
    for k in range(steps):
        _, _, term, trunc, _ = env.step({a: actions[k, j] for j, a in enumerate(agents)})
        robots = env.frame.robots
        pos[k], quat[k], vel[k] = robots.position, robots.quaternion, robots.velocity
        if env.frame.contacts or any(term.values()) or any(trunc.values()):
            played = k + 1 if not env.frame.contacts else k
            break
    env.close()
    return pos, quat, vel, played


def compare(task: str, config: dict[str, Any], rate: int, seeds: int, seconds: float
            ) -> dict[str, Any]:
    """The differences of ``rate`` against :data:`REFERENCE_HZ` over ``seeds`` seeds."""
    hz = int(config["control_hz"])
    steps = int(round(seconds * hz))
    marks = {"1 s": hz - 1, "5 s": 5 * hz - 1, "end": steps - 1}
    per: dict[str, list[float]] = {f"position_{m}": [] for m in marks}
    per.update({f"attitude_deg_{m}": [] for m in marks})
    per.update({"position_max": [], "attitude_deg_max": [], "speed_end": []})
    whole = 0
    for seed in range(seeds):
        n = int(config["n_robots"])
        act = action_sequence(seed, steps, n)
        ref = rollout(task, config, REFERENCE_HZ, seed, act)
        low = rollout(task, config, rate, seed, act)
        played = min(ref[3], low[3])
        if played < 1:
            continue
        dp = np.linalg.norm(ref[0][:played] - low[0][:played], axis=-1)  # (steps, n)
        da = np.degrees([[attitude_error(qa, qb) for qa, qb in zip(ra, rb)]
                         for ra, rb in zip(ref[1][:played], low[1][:played])])
        for m, k in marks.items():
            if k < played:
                per[f"position_{m}"].append(float(dp[k].max()))
                per[f"attitude_deg_{m}"].append(float(da[k].max()))
        per["position_max"].append(float(dp.max()))
        per["attitude_deg_max"].append(float(da.max()))
        if played == steps:
            whole += 1
            per["speed_end"].append(float(np.abs(np.linalg.norm(ref[2][-1], axis=-1)
                                                  - np.linalg.norm(low[2][-1], axis=-1)).max()))
    summary: dict[str, Any] = {"seeds": seeds, "contact_free_to_end": whole}
    for key, values in per.items():
        summary[key] = ({"median": statistics.median(values), "max": max(values),
                         "count": len(values)} if values else None)
    return summary


def main(argv: list[str] | None = None, prog: str | None = None) -> dict[str, Any]:
    """Compare every config of :data:`CONFIGS` at ``--rates`` against 240 Hz; print a table."""
    p = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    p.add_argument("--rates", type=int, nargs="+", default=[120, 60],
                   help="physics_hz values compared against 240")
    p.add_argument("--seeds", type=int, default=20, help="seeds per config (0..N-1)")
    p.add_argument("--seconds", type=float, default=10.0, help="compared window (s)")
    p.add_argument("--json", action="store_true", help="print JSON instead of the table")
    args = p.parse_args(argv)
    if args.seeds < 1 or args.seconds < 1.0:
        raise ValueError("cobot bench physics-rate: --seeds must be >= 1 and --seconds >= 1")
    result: dict[str, Any] = {}
    for label, task, config in CONFIGS:
        for rate in args.rates:
            if REFERENCE_HZ % rate and rate % int(config["control_hz"]):
                raise ValueError(f"--rates: {rate} Hz is not a multiple of {label}'s control rate")
            result[f"{label} @ {rate} Hz"] = compare(task, config, rate, args.seeds, args.seconds)
    if args.json:
        print(json.dumps(result, indent=1))
        return result
    print("| config @ physics rate | contact-free seeds | position 1 s / 5 s / end (mm) | "
          "max position (mm) | attitude 1 s / 5 s / end (deg) | max attitude (deg) | "
          "speed at end (mm/s) |")
    print("|---|---:|---|---:|---|---:|---:|")
    for key, s in result.items():
        def cell(name: str, scale: float, s: dict[str, Any] = s) -> str:
            v = s[name]
            return "-" if v is None else f"{v['median'] * scale:.3g} ({v['max'] * scale:.3g})"
        pos = " / ".join(cell(f"position_{m}", 1e3) for m in ("1 s", "5 s", "end"))
        att = " / ".join(cell(f"attitude_deg_{m}", 1.0) for m in ("1 s", "5 s", "end"))
        print(f"| {key} | {s['contact_free_to_end']} of {s['seeds']} | {pos} | "
              f"{cell('position_max', 1e3)} | {att} | {cell('attitude_deg_max', 1.0)} | "
              f"{cell('speed_end', 1e3)} |")
    return result


if __name__ == "__main__":
    main()
