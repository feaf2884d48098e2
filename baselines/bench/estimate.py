"""Wall times of the estimation pipeline, for ``cobot bench estimate``.

:func:`bench_estimate` returns rows ``{"component", "wall_s", "kind", "basis"}``:

* ``excitation_design_j1``: one J1 design (T_f = 20 s, n = 3, 3 SLSQP starts,
  the ``cobot estimate`` defaults) - measured;
* ``estimate_processing``: Algorithm 1 on one record (C = 10 cycles at 150 Hz,
  paper noise, harmonics 3..10), processing only - measured (median of
  ``repeats``);
* ``tracking_<ctrl>_per_cycle``: one 20 s period flown in pybullet (300 Hz
  physics) with the loaded robot, NMPC at 20 Hz or PD + SO(3) at 50 Hz -
  measured over ``timed_cycles`` periods;
* ``full_reproduction_25_<ctrl>``: ``cobot estimate --loads 5 --trajectories 5
  --tracking <ctrl>`` (5 designs + 25 x (10 tracked cycles + processing)) -
  **extrapolated** from the rows above, for 1 process and for 2 workers
  (``--workers 2``; assumes two free cores, so a loaded machine is slower).

``python -m baselines.bench.estimate [--json]`` prints them.
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np

from baselines.common.args import seed_int


def bench_estimate(seed: int = 0, repeats: int = 3, timed_cycles: int = 1,
                   controllers: tuple[str, ...] = ("nmpc", "pd")) -> list[dict[str, Any]]:
    """Rows of wall times (s); see the module docstring.

    Args:
        seed: Seed of the load, the design and the noise.
        repeats: Repeats of the processing timing (median).
        timed_cycles: Periods flown per controller to time the tracking.
        controllers: Pybullet trackers to time (``"nmpc"``, ``"pd"``).
    """
    from agents.estimation.estimator import EstimatorConfig, estimate_inertial_parameters
    from agents.estimation.excitation import ExcitationConfig, design_excitation
    from agents.estimation.load_bodies import draw_pybullet_loads
    from agents.estimation.processing import DEFAULT_SAMPLE_HZ
    from agents.estimation.pybullet_tracking import PybulletTracking
    from agents.estimation.study import PAPER_POSE_NOISE, PerfectTracking
    from cobot_envs.robots.cobot import CobotModel

    model = CobotModel()
    load = draw_pybullet_loads(1, model, np.random.default_rng([seed, 1]))[0][0]
    t0 = time.perf_counter()
    traj = design_excitation(ExcitationConfig(seed=seed, restarts=3)).trajectory
    design_s = time.perf_counter() - t0
    t, pose, wrench, _ = PerfectTracking()(traj, model, load, seed)
    cfg = EstimatorConfig(pose_noise_std=PAPER_POSE_NOISE)
    proc = []
    for _ in range(repeats):
        t1 = time.perf_counter()
        estimate_inertial_parameters(t, pose, wrench, traj.period, cfg, load)
        proc.append(time.perf_counter() - t1)
    processing_s = float(np.median(proc))
    rows: list[dict[str, Any]] = [
        {"component": "excitation_design_j1", "wall_s": design_s, "kind": "measured",
         "basis": "T_f 20 s, n 3, 3 SLSQP starts"},
        {"component": "estimate_processing", "wall_s": processing_s, "kind": "measured",
         "basis": f"median of {repeats}; C 10 at {DEFAULT_SAMPLE_HZ:g} Hz, paper noise, n 3..10"},
    ]
    for ctrl in controllers:
        tracker = PybulletTracking(ctrl, cycles=timed_cycles)
        t1 = time.perf_counter()
        tracker(traj, model, load, seed)
        per_cycle = (time.perf_counter() - t1) / timed_cycles
        info = tracker.last_info
        rows.append({"component": f"tracking_{ctrl}_per_cycle", "wall_s": per_cycle,
                     "kind": "measured",
                     "basis": f"{timed_cycles} x 20 s in pybullet at {info['physics_hz']} Hz, "
                              f"{ctrl} at {info['control_hz']:g} Hz "
                              f"(median control step {info['median_control_us']:.0f} us)"})
        one = 10 * per_cycle + processing_s
        full = 5 * design_s + 25 * one
        rows.append({"component": f"full_reproduction_25_{ctrl}", "wall_s": full,
                     "kind": "extrapolated",
                     "basis": "5 designs + 25 x (10 cycles tracked + processing), 1 process"})
        rows.append({"component": f"full_reproduction_25_{ctrl}_2_workers",
                     "wall_s": 5 * design_s + 25 * one / 2, "kind": "extrapolated",
                     "basis": "same with --workers 2 (two free cores assumed)"})
    return rows


def main(argv: list[str] | None = None) -> int:
    """Print :func:`bench_estimate` as a table or JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--seed", type=seed_int, default=0)
    args = parser.parse_args(argv)
    rows = bench_estimate(seed=args.seed)
    if args.json:
        print(json.dumps(rows, indent=1))
    else:
        for r in rows:
            print(f"{r['component']:<40} {r['wall_s']:10.2f} s  {r['kind']:<12} {r['basis']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
