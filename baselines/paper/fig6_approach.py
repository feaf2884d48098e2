"""``cobot approach``: reproduce the paper's Fig. 6 (three-phase approach and grasp).

Runs :func:`agents.control.approach_study.run_approach` in the pybullet world: the
paper's small object drifting at 0.03 m/s along Y, the robot 1 m away at rest.
Writes to ``--out``:

* ``approach.json``: the time series (``t``, ``distance`` gripper point to
  grasp point, ``phase``, ``standoff``), ``grasp_time``, the phase start
  times, plateau statistics and the settings;
* ``approach.png``: distance vs time with the phases shaded and D1, D2 marked.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import numpy as np

from agents.control.approach_guidance import ApproachConfig, Phase
from agents.control.approach_study import ApproachScenario, run_approach
from baselines.common.args import non_negative_float, positive_float, positive_int
from cobot_envs import atomic


def plateau_stats(result: dict[str, Any]) -> dict[str, float | None]:
    """Mean distance over the last second of MATCH and over GRASP (before the attach)."""
    t = np.asarray(result["t"])
    d = np.asarray(result["distance"])
    ph = np.asarray(result["phase"])
    out: dict[str, float | None] = {}
    start = result["phase_start"]
    if "APPROACH" in start:
        k = (ph == Phase.MATCH) & (t >= start["APPROACH"] - 1.0)
        out["plateau_d1"] = float(d[k].mean()) if k.any() else None
    if "GRASP" in start:
        k = ph == Phase.GRASP
        out["plateau_d2"] = float(d[k].mean()) if k.any() else None
    return out


def _plot(result: dict[str, Any], cfg: ApproachConfig, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.asarray(result["t"])
    d = np.asarray(result["distance"])
    start = result["phase_start"]
    fig, ax = plt.subplots(figsize=(7.0, 3.6))
    colors = {"MATCH": "#dbe9f6", "APPROACH": "#fde8cf", "GRASP": "#dcf0d5", "DONE": "#eeeeee"}
    labels = {"MATCH": "1: match at D1", "APPROACH": "2: approach", "GRASP": "3: grasp",
              "DONE": "grasped"}
    names = [p.name for p in Phase if p.name in start]
    for i, name in enumerate(names):
        t0 = start[name]
        t1 = start[names[i + 1]] if i + 1 < len(names) else float(t[-1])
        ax.axvspan(t0, t1, color=colors[name], label=labels[name], lw=0)
    ax.plot(t, d, color="k", lw=1.6, label="distance gripper - object")
    ax.axhline(cfg.d1, color="tab:blue", ls="--", lw=0.8)
    ax.axhline(cfg.d2, color="tab:green", ls="--", lw=0.8)
    ax.text(t[-1], cfg.d1, " D1", va="center", fontsize=8)
    ax.text(t[-1], cfg.d2, " D2", va="center", fontsize=8)
    if result["grasp_time"] is not None:
        ax.axvline(result["grasp_time"], color="tab:red", lw=1.0, label="attach")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("distance (m)")
    ax.set_ylim(0.0, max(1.05 * float(d.max()), cfg.d1 * 1.2))
    ax.set_xlim(0.0, float(t[-1]))
    ax.set_title("Space CoBot object grasping (paper Fig. 6), object drifting "
                 f"{np.linalg.norm(result['settings']['object_velocity']):.2f} m/s")
    ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    atomic.save_figure(fig, path, dpi=120)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    """Run the Fig. 6 scenario and write ``approach.json`` and ``approach.png`` to ``--out``."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    direction = np.asarray(args.direction, dtype=float)
    norm = float(np.linalg.norm(direction))
    if not math.isfinite(norm) or norm == 0.0:
        raise ValueError(f"--direction must be a non-zero vector, got {args.direction}")
    velocity = tuple((args.speed * direction / norm).tolist())
    scenario = ApproachScenario(object_position=tuple(args.object_position),
                                object_velocity=velocity, control_hz=args.control_hz,
                                physics_hz=args.physics_hz)
    cfg = ApproachConfig(d1=args.d1, d2=args.d2)
    res = run_approach(scenario, config=cfg).to_json()
    res["settings"] = {"d1": cfg.d1, "d2": cfg.d2, "approach_speed": cfg.approach_speed,
                       "object_velocity": list(velocity),
                       "object_position": list(scenario.object_position),
                       "robot_position": list(scenario.robot_position),
                       "control_hz": scenario.control_hz, "physics_hz": scenario.physics_hz,
                       "object": scenario.spec.name, "object_mass": scenario.spec.mass,
                       "distance": "gripper point (body -Y rim) to the object's grasp point"}
    res.update(plateau_stats(res))
    atomic.write_json(out / "approach.json", res, indent=1)
    if not args.no_png:
        _plot(res, cfg, out / "approach.png")
    grasp = res["grasp_time"]
    print(f"grasp at {grasp:.2f} s" if grasp is not None else "no grasp", "| plateaus:",
          {k: round(v, 4) for k, v in plateau_stats(res).items() if v is not None},
          f"| wrote {out / 'approach.json'}")
    return 0 if res["success"] else 1


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``cobot approach``."""
    p = sub.add_parser("approach", help="three-phase approach and grasp (paper Fig. 6)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--speed", type=non_negative_float, default=0.03, help="object drift speed (m/s)")
    p.add_argument("--direction", type=float, nargs=3, default=(0.0, 1.0, 0.0),
                   metavar=("X", "Y", "Z"), help="object drift direction")
    p.add_argument("--object-position", type=float, nargs=3, default=(1.0, 0.0, 0.0),
                   metavar=("X", "Y", "Z"), help="object start (robot starts at the origin)")
    p.add_argument("--d1", type=positive_float, default=0.4, help="matching distance D1 (m)")
    p.add_argument("--d2", type=positive_float, default=0.1, help="grasp distance D2 (m)")
    p.add_argument("--control-hz", type=positive_int, default=60)
    p.add_argument("--physics-hz", type=positive_int, default=240)
    p.add_argument("--no-png", action="store_true", help="skip the plot")
    p.set_defaults(func=run)
