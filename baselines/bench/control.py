"""``cobot bench control``: per-step cost of the controllers and NMPC vs PD + SO(3).

* :func:`bench_control` times PD + SO(3), the allocation, the whole tracker
  step (PD + SO(3) + allocation) and one warm-started NMPC solve at a 20-step
  horizon, each as median and 95th percentile in microseconds.
* :func:`compare_nmpc_pd` flies the same Lissajous reference (yaw spin and
  roll) on the same plant, the robot rigidly holding a 5 kg load 0.4 m off
  its CoM (eq. 14-15, DOP853), with PD + SO(3) (which knows only the robot)
  and with NMPC given the load; RMS errors after the first 2 s.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def bench_control(nmpc_steps: int = 200) -> list[dict[str, Any]]:
    """Rows ``{component, median_us, p95_us}`` for ``cobot bench control``."""
    from baselines.bench.tracker import bench_tracker

    t = bench_tracker()
    rows = [
        {"component": "pd_so3", "median_us": t["pd_so3_us"]["median"], "p95_us": t["pd_so3_us"]["p95"]},
        {"component": "allocation", "median_us": t["allocation_us"]["median"],
         "p95_us": t["allocation_us"]["p95"]},
        {"component": "pd_so3+allocation", "median_us": t["step_us"]["median"],
         "p95_us": t["step_us"]["p95"]},
    ]
    try:
        from baselines.bench.nmpc import bench_nmpc
    except ImportError as exc:  # the mpc extra is optional
        rows.append({"component": f"nmpc (unavailable: {exc})", "median_us": float("nan"),
                     "p95_us": float("nan")})
        return rows
    n = bench_nmpc(n_steps=nmpc_steps, horizon=20)
    rows.append({"component": "nmpc_h20", "median_us": n["median_us"], "p95_us": n["p95_us"]})
    return rows


def _tracker_policy(tracker: Any, traj: Any) -> Any:
    """Wrap the PD + SO(3) tracker as ``policy(state13, t) -> u`` on a trajectory function."""
    from cobot_envs.robots.state import BodyState
    from cobot_envs.robots.tracker import ReferenceSample

    h = 1e-3

    def policy(x: np.ndarray, t: float) -> np.ndarray:
        p, q, v, w = traj(np.array([t, t - h, t + h]))
        acc = (v[2] - v[1]) / (2 * h)
        alpha = (w[2] - w[1]) / (2 * h)
        ref = ReferenceSample(tuple(p[0]), tuple(v[0]), tuple(acc), tuple(q[0]), tuple(w[0]),
                              tuple(alpha))
        return tracker.step(BodyState.from_vector(x), ref).u

    return policy


def compare_nmpc_pd(duration: float = 12.0, settle: float = 2.0) -> dict[str, dict[str, float]]:
    """RMS tracking errors of PD + SO(3) and NMPC on the same loaded plant and reference."""
    from agents.control.nmpc import NmpcConfig, NmpcController
    from agents.control.nmpc_model import NmpcModel
    from agents.control.nmpc_sim import lissajous_trajectory, loaded_plant, nmpc_policy, simulate_closed_loop
    from baselines.bench.nmpc import bench_model, start_state
    from cobot_envs.robots.cobot import CobotModel
    from cobot_envs.robots.tracker import PoseTracker

    robot = CobotModel()
    truth = bench_model(robot)
    traj = lissajous_trajectory()
    x0 = start_state(traj, 0.3, 30.0)
    plant = loaded_plant(robot, truth)
    out: dict[str, dict[str, float]] = {}

    def score(name: str, rollout: Any) -> None:
        out[name] = {"rms_position_m": rollout.rms_position(settle),
                     "rms_attitude_deg": float(np.degrees(rollout.rms_attitude(settle)))}

    score("pd_so3_robot_model_60hz", simulate_closed_loop(
        _tracker_policy(PoseTracker(robot), traj), plant, x0, traj, duration, 1.0 / 60.0))
    for name, model in (("nmpc_known_load_20hz", truth),
                        ("nmpc_robot_model_20hz", NmpcModel.from_robot(robot))):
        controller = NmpcController(robot, NmpcConfig(), model)
        score(name, simulate_closed_loop(nmpc_policy(controller, traj), plant, x0, traj,
                                         duration, controller.dt))
    return out
