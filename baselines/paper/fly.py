"""``cobot fly``: one CoBot flies a tour of poses through the station with PD + SO(3).

The README's quick look at the simulator and the tracker. Writes ``trajectory.png``
(top and side views inside the module, with the reference) and
``summary.json`` (per-waypoint arrival errors, RMS tracking error, peak
rotor command, saturation fraction, wall time).
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation
from tqdm import tqdm

from baselines.common.args import positive_int, seed_int
from cobot_envs import atomic

#: The default tour: the aft end, through the hatch into the logistics module and back,
#: turning on the way (positions m, attitudes as Z-Y-X Euler angles in degrees).
DEFAULT_TOUR: tuple[tuple[tuple[float, float, float], tuple[float, float, float]], ...] = (
    ((1.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    ((3.5, 0.5, -0.4), (90.0, 0.0, 0.0)),
    ((6.5, -0.5, 0.4), (180.0, 20.0, 0.0)),
    ((7.3, 0.0, 0.0), (180.0, 0.0, 0.0)),   # lined up with the hatch (0.8 m x 1.1 m)
    ((8.9, 0.0, 0.0), (180.0, 0.0, 0.0)),   # through it, into the logistics module
    ((10.5, 0.5, 0.3), (-90.0, 0.0, 90.0)),
    ((8.9, 0.0, 0.0), (0.0, 0.0, 0.0)),
    ((7.3, 0.0, 0.0), (0.0, 0.0, 0.0)),
    ((5.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
)


def fly_tour(tour: Any = DEFAULT_TOUR, physics_hz: int = 240, control_hz: int = 60,
             dwell: float = 2.0, seed: int = 0, progress: bool = True) -> dict[str, Any]:
    """Fly ``tour`` in the pybullet station and return the time series and metrics."""
    from agents.control.reference import WaypointPath
    from cobot_envs.robots.cobot import CobotModel
    from cobot_envs.robots.tracker import PoseTracker, pose_errors
    from cobot_envs.world.sim import WorldConfig, ZeroGWorld

    if physics_hz % control_hz:
        raise ValueError(f"physics_hz={physics_hz} must be a multiple of control_hz={control_hz}")
    substeps = physics_hz // control_hz
    model = CobotModel()
    poses = [(np.array(p, float), Rotation.from_euler("ZYX", e, degrees=True).as_quat())
             for p, e in tour]
    path = WaypointPath(poses, model=model, dwell=dwell)
    tracker = PoseTracker(model)
    t_end = path.end_time + dwell
    n = int(math.ceil(t_end * control_hz))
    log: dict[str, list[Any]] = {k: [] for k in ("t", "pos", "ref", "err_pos", "err_att", "umax")}
    wall = time.perf_counter()
    wall_hits = 0
    with ZeroGWorld(WorldConfig(physics_hz=physics_hz, seed=seed)) as world:
        rid = world.add_robot(model, poses[0][0], poses[0][1])
        for k in tqdm(range(n), desc="fly", disable=not progress, unit="step"):
            t = k / control_hz
            st = world.robot_state(rid)
            ref = path.sample(t)
            out = tracker.step(st, ref)
            world.set_rotor_commands(rid, out.u)
            world.step(substeps)
            e_p, e_a = pose_errors(st, ref)
            log["t"].append(t)
            log["pos"].append(st.position.tolist())
            log["ref"].append(list(ref.position))
            log["err_pos"].append(e_p)
            log["err_att"].append(math.degrees(e_a))
            log["umax"].append(float(np.max(np.abs(out.u))))
            wall_hits += sum(1 for c in world.contacts() if c.kind == "robot-wall")
        arrivals = []
        for seg in path.segments:
            i = min(int(round((seg.end_time + dwell * 0.95) * control_hz)), n - 1)
            arrivals.append({"t": log["t"][i], "pos_err_m": log["err_pos"][i],
                             "att_err_deg": log["err_att"][i]})
    err = np.asarray(log["err_pos"])
    summary = {
        "duration_s": t_end, "control_hz": control_hz, "physics_hz": physics_hz,
        "waypoints": len(poses), "rms_position_error_m": float(np.sqrt(np.mean(err**2))),
        "max_position_error_m": float(err.max()),
        "rms_attitude_error_deg": float(np.sqrt(np.mean(np.square(log["err_att"])))),
        "arrivals": arrivals, "peak_rotor_command": float(max(log["umax"])),
        "saturation_fraction": tracker.saturation_fraction,
        "wall_contact_steps": wall_hits,
        "wall_time_s": time.perf_counter() - wall,
    }
    return {"summary": summary, "log": log}


def plot_tour(result: dict[str, Any], path: Path) -> None:
    """Top (x-y) and side (x-z) views of the flown and reference paths in the module."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pos, ref = np.asarray(result["log"]["pos"]), np.asarray(result["log"]["ref"])
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), constrained_layout=True)
    for ax, (i, j, name) in zip(axes[:2], ((0, 1, "y"), (0, 2, "z"))):
        ax.add_patch(plt.Rectangle((0, -1), 12, 2, fill=False, lw=1.5, color="0.4"))
        ax.plot([8, 8], [-1, -0.4 if name == "y" else -0.55], color="0.4", lw=3)
        ax.plot([8, 8], [0.4 if name == "y" else 0.55, 1], color="0.4", lw=3)
        ax.plot(ref[:, i], ref[:, j], "--", color="tab:orange", label="reference")
        ax.plot(pos[:, i], pos[:, j], color="tab:blue", label="flown")
        ax.set_xlabel("x [m] (hatch at 8 m)")
        ax.set_ylabel(f"{name} [m]")
        ax.set_aspect("equal")
    axes[0].legend(loc="upper left")
    axes[0].set_title("Space CoBot tour through the station (PD + SO(3), pybullet)")
    t = result["log"]["t"]
    axes[2].semilogy(t, np.maximum(result["log"]["err_pos"], 1e-6), label="position error [m]")
    axes[2].semilogy(t, np.maximum(np.radians(result["log"]["err_att"]), 1e-6),
                     label="attitude error [rad]")
    axes[2].set_xlabel("t [s]")
    axes[2].legend()
    atomic.save_figure(fig, path, dpi=110)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    """Fly the default tour and write the plot and summary into ``args.out``."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    result = fly_tour(physics_hz=args.physics_hz, control_hz=args.control_hz, seed=args.seed)
    plot_tour(result, out / "trajectory.png")
    atomic.write_json(out / "summary.json", result["summary"], indent=2)
    s = result["summary"]
    print(f"flew {s['waypoints']} waypoints in {s['duration_s']:.1f} s simulated "
          f"({s['wall_time_s']:.1f} s wall): RMS position error {s['rms_position_error_m']*100:.2f} cm, "
          f"RMS attitude error {s['rms_attitude_error_deg']:.2f} deg, peak |u| "
          f"{s['peak_rotor_command']:.2f}, saturated {100*s['saturation_fraction']:.1f} % of steps")
    print(f"  control steps in contact with a wall: {s['wall_contact_steps']}")
    for i, a in enumerate(s["arrivals"], 2):
        print(f"  waypoint {i}: {a['pos_err_m']*1000:.1f} mm, {a['att_err_deg']:.2f} deg at t={a['t']:.1f} s")
    print(f"wrote {out / 'trajectory.png'} and {out / 'summary.json'}")
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``cobot fly``."""
    p = sub.add_parser("fly", help="fly one CoBot through a tour of poses in the station")
    p.add_argument("--out", default="out/fly", help="output directory")
    p.add_argument("--physics-hz", type=positive_int, default=240)
    p.add_argument("--control-hz", type=positive_int, default=60)
    p.add_argument("--seed", type=seed_int, default=0)
    p.set_defaults(func=run)
