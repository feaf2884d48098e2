"""Unload with the vision pipeline: the scripted mission on each robot's marker tracks.

    python -m agents.perception.unload_study --episodes 5 --seed 0 --json
    python -m agents.perception.unload_study --episodes 5 --detector abstract

Each episode is the default ``unload`` mission (4 robots, 3 loads, pipelined) flown by
:class:`agents.policies.unload.UnloadPolicy` (wrench mode), with ``load_detector=markers``:
the approach and grasp goals each robot sees are on its own marker track of its load
(:func:`cobot_envs.tasks.mission.seen_goals`), the plan's slot pose its prior until it
sees the load; the loads sit up to ``--pick-error`` (m) off their rack slots, so the prior
alone is off by that much. ``--detector abstract``: the same scenes with the goals on the
true poses. The figure is the share of loads stowed.
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

from agents.policies.unload import UnloadPolicy
from cobot_envs import registry


def episode(detector: str, seed: int, pick_error: float, n_loads: int = 3) -> dict[str, Any]:
    """One seeded unload mission; loads stowed, outcome, camera frames and marker fixes."""
    kw: dict[str, Any] = {"n_loads": n_loads, "pick_error": pick_error, "action_mode": "wrench"}
    if detector != "abstract":
        kw["load_detector"] = detector
    env = registry.parallel_env("unload", **kw)
    obs, _ = env.reset(seed=seed)
    policy = UnloadPolicy(env)
    t0, info = time.perf_counter(), {}
    while env.agents:
        obs, _, _, _, infos = env.step({a: policy.act(o, a) for a, o in obs.items()})
        info = infos["robot_0"]
    det = env.task.load_detector
    out = {"detector": detector, "seed": seed, "pick_error": pick_error,
           "loads": n_loads, "stowed": int(info["loads_stowed"]), "success": bool(info["success"]),
           "failure": info["failure"] or info["truncation_reason"], "time": info["time"],
           "wall_s": time.perf_counter() - t0, "camera_frames": getattr(det, "frames", 0),
           "marker_measurements": getattr(det, "measurements", 0)}
    env.close()
    return out


def summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Loads stowed over loads, missions completed, failures."""
    loads = sum(r["loads"] for r in rows)
    stowed = sum(r["stowed"] for r in rows)
    return {"episodes": len(rows), "loads": loads, "stowed": stowed,
            "load_success_rate": stowed / loads if loads else None,
            "missions_completed": sum(r["success"] for r in rows),
            "failures": sorted({r["failure"] for r in rows if r["failure"]}),
            "mission_time_median_s": sorted(r["time"] for r in rows)[len(rows) // 2],
            "wall_s_per_episode": sum(r["wall_s"] for r in rows) / len(rows)}


def main(argv: list[str] | None = None) -> int:
    """The command line (see the module doc)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--episodes", type=int, default=5)
    p.add_argument("--seed", type=int, default=0, help="first episode seed")
    p.add_argument("--detector", default="markers")
    p.add_argument("--pick-error", type=float, default=0.03, help="loads off their slots (m)")
    p.add_argument("--rows", help="append each episode's row to this JSON-lines file as it ends")
    p.add_argument("--json", action="store_true", help="print the rows too")
    a = p.parse_args(argv)
    if a.episodes < 1:
        p.error("--episodes must be >= 1")
    rows = []
    for k in range(a.episodes):
        rows.append(episode(a.detector, a.seed + k, a.pick_error))
        if a.rows:
            with open(a.rows, "a") as f:
                f.write(json.dumps(rows[-1]) + "\n")
    out = {"config": vars(a), **summary(rows)}
    if a.json:
        out["rows"] = rows
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
