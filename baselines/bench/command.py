"""``cobot bench WHAT``: the sub-command that runs one benchmark of this package and prints it.

* ``cobot bench world``: physics steps per second of :class:`ZeroGWorld` with
  1, 4 and 16 robots next to a bare pybullet floor loop measured in the same
  run (same bodies; one ``stepSimulation`` plus the same number of force
  applications and state reads per step, nothing else).
* ``cobot bench drift``: momentum and energy drift of a torque-free tumble
  versus physics rate and body rate.
* ``cobot bench control``: microseconds per control step of PD + SO(3),
  allocation and NMPC (when the controllers are installed).
* ``cobot bench envs``: env-steps/s and agent-steps/s of every task next to
  its floor loop, and memory per env.
* ``cobot bench vision``: render and marker-detection cost per frame, and env-steps/s
  with cameras (and the marker detector) on next to the same env with cameras off.
* ``cobot bench estimate``: wall times of excitation design, processing and
  a full Fig. 8 reproduction.
* ``cobot bench profile``: the time split of a MAPPO iteration (learner, policy + TorchRL,
  adapter, the suite envs by part) on 4-robot navigation and 2-robot transport.
* ``cobot bench batched``: sustained env-steps/s of the batched env next to the single env.
* ``cobot bench physics-rate``: the tracked flight's error at a training physics rate (120,
  60 Hz) against 240 Hz (also ``python -m baselines.bench.physics_rate`` with its options).
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from baselines.common.args import positive_int


def _print_table(rows: list[dict[str, Any]]) -> None:
    keys = list(rows[0])
    print(" | ".join(f"{k:>18}" for k in keys))
    for r in rows:
        print(" | ".join(f"{v:>18.4g}" if isinstance(v, float) else f"{v!s:>18}" for v in r.values()))


def run(args: argparse.Namespace) -> int:
    """Run the selected benchmark and print (or dump as JSON) its figures."""
    if args.target == "world":
        from baselines.bench.world import bench_world

        rows = [bench_world(n, steps=args.steps) for n in (1, 4, 16)]
    elif args.target == "drift":
        from baselines.bench.drift import drift_study

        rows = drift_study()
    elif args.target == "control":
        from baselines.bench.control import bench_control, compare_nmpc_pd

        rows = bench_control()
        comparison = compare_nmpc_pd()
        rows += [{"component": f"tracking RMS: {k}", "median_us": v["rms_position_m"],
                  "p95_us": v["rms_attitude_deg"]} for k, v in comparison.items()]
    elif args.target == "envs":
        from baselines.bench.envs import bench_envs, format_rows

        rows = bench_envs()
        print(json.dumps(rows, indent=2) if args.json else format_rows(rows))
        return 0
    elif args.target == "vision":
        from baselines.bench.vision import bench_vision, format_vision

        result = bench_vision(episodes=args.episodes)
        print(json.dumps(result, indent=2) if args.json else format_vision(result))
        return 0
    elif args.target == "profile":
        from baselines.bench.profile import CASES, format_profile, profile_case

        results = [profile_case(c, iterations=args.iterations) for c in CASES]
        print(json.dumps(results, indent=2) if args.json else
              "\n\n".join(format_profile(r) for r in results))
        return 0
    elif args.target == "physics-rate":
        from baselines.bench.physics_rate import main as physics_rate

        physics_rate(["--json"] if args.json else [], prog="cobot bench physics-rate")
        return 0
    elif args.target == "batched":
        from baselines.bench.batched import bench_batched

        rows = bench_batched()
    elif args.target == "train":
        from baselines.bench.train import bench_training

        rows = bench_training(tasks=args.tasks, iterations=args.iterations)
    else:  # estimate
        from baselines.bench.estimate import bench_estimate

        rows = bench_estimate()
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        _print_table(rows)
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``cobot bench``."""
    p = sub.add_parser("bench", help="benchmarks: world, drift, control, envs, estimate, train, "
                                     "vision, profile, batched, physics-rate")
    p.add_argument("target", choices=["world", "drift", "control", "envs", "estimate", "train",
                                      "vision", "profile", "batched", "physics-rate"])
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--steps", type=positive_int, default=2000, help="physics steps per timing (world)")
    p.add_argument("--tasks", nargs="+", default=None, help="tasks (train; default all)")
    p.add_argument("--iterations", type=positive_int, default=2,
                   help="timed PPO iterations (train), MAPPO iterations (profile)")
    p.add_argument("--episodes", type=positive_int, default=3, help="timed episodes per env (vision)")
    p.set_defaults(func=run)
