"""``cobot bench``: benchmarks that print figures (never unit tests).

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
* ``cobot bench estimate``: wall times of excitation design, processing and
  a full Fig. 8 reproduction.
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np


def _robot_grid(n: int) -> list[list[float]]:
    xs = np.linspace(0.8, 7.2, max(1, (n + 3) // 4))
    pts = []
    for x in xs:
        for y, z in ((-0.5, -0.5), (0.5, -0.5), (-0.5, 0.5), (0.5, 0.5)):
            pts.append([float(x), y, z])
    return pts[:n]


def bench_world(n_robots: int, steps: int = 2000, repeats: int = 3) -> dict[str, float]:
    """Steps per second of the world and of a bare floor loop, same bodies, same run."""
    from cobot_envs.envs.bench import floor_substep
    from cobot_envs.robots.cobot import CobotModel
    from cobot_envs.world.sim import WorldConfig, ZeroGWorld

    model = CobotModel()
    world = ZeroGWorld(WorldConfig())
    rng = np.random.default_rng(0)
    ids = [world.add_robot(model, p) for p in _robot_grid(n_robots)]
    for rid in ids:
        world.set_rotor_commands(rid, rng.uniform(-0.01, 0.01, 6))
    cid = world.client
    uids = [world._bodies[i].uid for i in ids]  # noqa: SLF001 - the floor uses the same bodies
    wrench = [model.actuation_matrix @ world._bodies[i].u_cmd for i in ids]  # noqa: SLF001

    wrenches = [(w[:3].tolist(), w[3:].tolist()) for w in wrench]

    def floor() -> None:
        floor_substep(cid, uids, wrenches)

    best_world, best_floor = 0.0, 0.0
    for _ in range(repeats):  # interleaved, best of N: robust on a noisy shared machine
        t0 = time.perf_counter()
        for _ in range(steps):
            floor()
        best_floor = max(best_floor, steps / (time.perf_counter() - t0))
        t0 = time.perf_counter()
        world.step(steps)
        best_world = max(best_world, steps / (time.perf_counter() - t0))
    world.close()
    return {"robots": n_robots, "world_steps_per_s": best_world,
            "floor_steps_per_s": best_floor, "ratio": best_world / best_floor}


def drift_study(rates: tuple[float, ...] = (0.2, 1.2), hzs: tuple[int, ...] = (240, 480, 960, 1920),
                duration: float = 20.0) -> list[dict[str, float]]:
    """Relative drift of inertial angular momentum and kinetic energy of a free tumble."""
    from cobot_envs.loads import LoadSpec
    from cobot_envs.world.sim import WorldConfig, ZeroGWorld

    inertia = ((0.10, 0.0, 0.0), (0.0, 0.2, 0.0), (0.0, 0.0, 0.27))
    spec = LoadSpec(size=(0.3, 0.3, 0.3), mass=5.0, inertia=inertia)
    j = np.array(inertia)
    out = []
    for rate in rates:
        omega0 = rate * np.array([0.6, 0.3, -0.74]) / np.linalg.norm([0.6, 0.3, -0.74])
        for hz, exact in [(h, False) for h in hzs] + [(240, True)]:
            cfg = WorldConfig(physics_hz=hz, with_station=False, exact_free_flight=exact)
            with ZeroGWorld(cfg) as world:
                lid = world.add_load(spec, [0, 0, 0], angular_velocity_body=omega0)

                def invariants(lid: int = lid) -> tuple[np.ndarray, float]:
                    st = world.load_state(lid)
                    w = st.angular_velocity
                    return st.rotation @ (j @ w), 0.5 * float(w @ j @ w)

                h0, e0 = invariants()
                dh, de = 0.0, 0.0
                for _ in range(int(duration)):
                    world.step(hz)
                    h, e = invariants()
                    dh = max(dh, float(np.linalg.norm(h - h0) / np.linalg.norm(h0)))
                    de = max(de, abs(e - e0) / e0)
            out.append({"rate_rad_s": rate, "physics_hz": hz, "exact_free_flight": exact,
                        "momentum_drift": dh,
                        "energy_drift": de})
    return out


def _print_table(rows: list[dict[str, Any]]) -> None:
    keys = list(rows[0])
    print(" | ".join(f"{k:>18}" for k in keys))
    for r in rows:
        print(" | ".join(f"{v:>18.4g}" if isinstance(v, float) else f"{v!s:>18}" for v in r.values()))


def run(args: argparse.Namespace) -> int:
    """Run the selected benchmark and print (or dump as JSON) its figures."""
    if args.target == "world":
        rows = [bench_world(n, steps=args.steps) for n in (1, 4, 16)]
    elif args.target == "drift":
        rows = drift_study()
    elif args.target == "control":
        from agents.control.bench import bench_control, compare_nmpc_pd

        rows = bench_control()
        comparison = compare_nmpc_pd()
        rows += [{"component": f"tracking RMS: {k}", "median_us": v["rms_position_m"],
                  "p95_us": v["rms_attitude_deg"]} for k, v in comparison.items()]
    elif args.target == "envs":
        from cobot_envs.envs.bench import bench_envs

        rows = bench_envs()
    elif args.target == "train":
        from baselines.bench_train import bench_training

        rows = bench_training(tasks=args.tasks, iterations=args.iterations)
    else:  # estimate
        from agents.estimation.bench import bench_estimate

        rows = bench_estimate()
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        _print_table(rows)
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``cobot bench``."""
    p = sub.add_parser("bench", help="benchmarks: world, drift, control, envs, estimate, train")
    p.add_argument("target", choices=["world", "drift", "control", "envs", "estimate", "train"])
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--steps", type=int, default=2000, help="physics steps per timing (world)")
    p.add_argument("--tasks", nargs="+", default=None, help="tasks (train; default all)")
    p.add_argument("--iterations", type=int, default=2, help="timed PPO iterations (train)")
    p.set_defaults(func=run)
