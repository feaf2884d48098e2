"""NMPC cost per control step and tracking quality, for ``cobot bench control``.

``python -m baselines.bench.nmpc [--steps N] [--jit]`` prints the JSON of
:func:`bench_nmpc` and :func:`nmpc_tracking_comparison`.

Benchmark scenario: the robot holding a known 5 kg load off-centre tracks a 3-D
Lissajous path with yaw spin and roll (:func:`~agents.control.nmpc_sim.lissajous_trajectory`),
starting 0.3 m and 30 deg off the reference, so the timings include the
saturated transient and the steady tracking. Only ``NmpcController.compute`` is
timed (its own ``solve_time``), not the plant integration; the first call
(cold start) is excluded from the statistics and reported separately.
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from agents.control.nmpc import NmpcConfig, NmpcController
from agents.control.nmpc_model import NmpcModel
from agents.control.nmpc_sim import (
    lissajous_trajectory,
    loaded_plant,
    nmpc_policy,
    simulate_closed_loop,
)
from baselines.common.args import positive_int
from cobot_envs.robots.cobot import CobotModel

#: The benchmark load: 5 kg, CoM 0.4 m out on the gripper side, small box inertia.
BENCH_LOAD_MASS = 5.0
BENCH_LOAD_COM = (0.05, -0.40, 0.05)
BENCH_LOAD_INERTIA = ((0.03, 0.0, 0.0), (0.0, 0.02, 0.0), (0.0, 0.0, 0.03))


def bench_model(robot: CobotModel) -> NmpcModel:
    """Exact model of the robot holding the benchmark load."""
    return NmpcModel.from_load(robot, BENCH_LOAD_MASS, BENCH_LOAD_COM, BENCH_LOAD_INERTIA)


def start_state(traj: Any, position_offset: float, angle_deg: float) -> np.ndarray:
    """The benchmark's start: ``position_offset`` m and ``angle_deg`` off the reference at t = 0."""
    p, q, v, w = traj(np.array([0.0]))
    offset = position_offset * np.array([1.0, -1.0, 1.0]) / np.sqrt(3.0)
    rot = Rotation.from_rotvec(np.radians(angle_deg) * np.array([0.0, 0.6, 0.8]))
    q0 = (Rotation.from_quat(q[0]) * rot).as_quat()
    return np.concatenate([p[0] + offset, q0, v[0], w[0]])


def bench_nmpc(n_steps: int = 200, horizon: int = 20, jit: bool = False,
               qp_solver: str = "hpipm", max_sqp_iterations: int = 2) -> dict:
    """Time ``NmpcController.compute`` in closed loop.

    Args:
        n_steps: Control steps simulated (at 20 Hz).
        horizon: Shooting intervals.
        jit: Compile the stage Jacobian with the C compiler.
        qp_solver: QP solver of the SQP.
        max_sqp_iterations: SQP iterations per step.

    Returns:
        ``median_us``, ``p95_us``, ``mean_us``, ``max_us`` (per solve, microseconds,
        first call excluded), ``first_call_us``, ``build_s``, ``mean_sqp_iterations``,
        ``mean_qp_iterations``, ``fallbacks``, ``rms_position_m``, plus the settings.
    """
    if n_steps < 2:
        raise ValueError(f"n_steps must be at least 2, got {n_steps}")
    robot = CobotModel()
    cfg = NmpcConfig(horizon=horizon, jit=jit, qp_solver=qp_solver,
                     max_sqp_iterations=max_sqp_iterations)
    t0 = time.perf_counter()
    controller = NmpcController(robot, cfg, bench_model(robot))
    build_s = time.perf_counter() - t0
    traj = lissajous_trajectory()
    policy = nmpc_policy(controller, traj)
    rollout = simulate_closed_loop(policy, loaded_plant(robot, bench_model(robot)),
                                   start_state(traj, 0.3, 30.0), traj, n_steps * cfg.dt, cfg.dt)
    infos = policy.infos
    times_us = np.array([i["solve_time"] for i in infos[1:]]) * 1e6
    return {
        "scenario": ("5 kg off-centre load, known model; Lissajous + yaw/roll; "
                     "start 0.3 m, 30 deg off"),
        "horizon": horizon, "control_hz": cfg.control_hz, "qp_solver": qp_solver, "jit": jit,
        "max_sqp_iterations": max_sqp_iterations, "n_steps": n_steps,
        "median_us": float(np.median(times_us)), "p95_us": float(np.percentile(times_us, 95)),
        "mean_us": float(np.mean(times_us)), "max_us": float(np.max(times_us)),
        "first_call_us": float(infos[0]["solve_time"] * 1e6), "build_s": build_s,
        "mean_sqp_iterations": float(np.mean([i["sqp_iterations"] for i in infos])),
        "mean_qp_iterations": float(np.mean([i["qp_iterations"] for i in infos])),
        "fallbacks": int(sum(i["fallback"] for i in infos)),
        "rms_position_m": rollout.rms_position(),
    }


def nmpc_tracking_comparison(duration: float = 12.0, settle: float = 2.0) -> dict:
    """RMS tracking error with the known-load model vs the robot-only model.

    Same plant (robot + benchmark load), same reference and start (0.3 m, 30 deg
    off); the RMS is taken after ``settle`` seconds.

    Returns:
        ``{"known_load": {...}, "robot_only": {...}}`` with ``rms_position_m``,
        ``rms_attitude_deg`` and ``median_solve_us`` each.
    """
    robot = CobotModel()
    truth = bench_model(robot)
    traj = lissajous_trajectory()
    x0 = start_state(traj, 0.3, 30.0)
    out = {}
    for name, model in (("known_load", truth), ("robot_only", NmpcModel.from_robot(robot))):
        controller = NmpcController(robot, NmpcConfig(), model)
        rollout = simulate_closed_loop(nmpc_policy(controller, traj), loaded_plant(robot, truth),
                                       x0, traj, duration, controller.dt)
        out[name] = {
            "rms_position_m": rollout.rms_position(settle),
            "rms_attitude_deg": float(np.degrees(rollout.rms_attitude(settle))),
            "median_solve_us": float(np.median(controller.solve_times) * 1e6),
        }
    return out


def main(argv: list[str] | None = None) -> None:
    """CLI: print the benchmark (and optionally the tracking comparison) as JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=positive_int, default=200)
    parser.add_argument("--horizon", type=positive_int, default=20)
    parser.add_argument("--jit", action="store_true")
    parser.add_argument("--qp-solver", default="hpipm")
    parser.add_argument("--sqp-iterations", type=positive_int, default=2)
    parser.add_argument("--compare", action="store_true", help="also run the RMS comparison")
    args = parser.parse_args(argv)
    result = {"nmpc": bench_nmpc(args.steps, args.horizon, args.jit, args.qp_solver,
                                 args.sqp_iterations)}
    if args.compare:
        result["tracking"] = nmpc_tracking_comparison()
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
