"""Closed loop: the three-phase approach and grasp driven by the marker tracker, against the
abstract detector, over seeded scenarios with drifting, tumbling loads and decoys.

    python -m agents.perception.servo_study --scenarios 20 --json
    python -m agents.perception.servo_study --scenarios 1 --plot docs/fig6_vision.png
    python -m agents.perception.servo_study --scenarios 50 --seed 50 --rows part2.jsonl
    python -m agents.perception.servo_study --merge part1.jsonl part2.jsonl

Each scenario (seed ``s``) is two episodes, one robot:

1. ``approach`` (start 0.9-1.5 m from the grasp face, the load drifting at 0.03 m/s and
   tumbling at up to ``--tumble`` deg/s, two decoy CTBs with their own markers placed
   beside and behind it (:func:`decoy_positions`), drifting with it) flown by
   :class:`~agents.perception.servo.ServoApproachPolicy` (the camera kept on the load);
2. ``grasp`` from D2 (same seed) by :func:`agents.policies.approach.grasp_policy`.

Success = both succeed. The detector is either ``abstract`` (range, field of view, noise
on the true pose) or ``markers`` (:class:`~agents.perception.detector.MarkerLoadDetector`:
160x120; for the approach 50 deg at the gripper point, which sees the far marker large
but loses it closer than about 0.2 m, plus a second camera 0.2 m
behind the gripper point (75 deg), drawn only in the frames where the first misses the
target, which holds the marker at D2; the approach's track coasts up to 4 s (the default
2 s) and models a smaller angular acceleration (0.002 rad/s^2/sqrt(Hz)): a steadier face
normal, a quicker MATCH; for the grasp 75 deg, 0.2 m behind the gripper point, where the
marker stays whole in view down to contact; why these cameras, with the measurements:
docs/vision.md#load-detector-load_detectormarkers). The decoys are physical
bodies: touching one is a robot-load contact, a failure.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from agents.perception.detector import MarkerLoadDetector
from agents.perception.servo import ServoApproachPolicy
from agents.perception.tracker import TrackerConfig
from agents.policies.approach import grasp_policy
from cobot_envs import atomic, registry
from cobot_envs.loads import LoadSpec
from cobot_envs.markers import LoadManifest
from cobot_envs.tasks.detectors import register_detector
from cobot_envs.world.markers_visual import MarkerVisuals

#: The approach's cameras (at the gripper point, and 0.2 m behind it where that one misses the
#: target; the track coasts 4 s) and the grasp's (0.2 m behind the gripper point), see the module doc.
register_detector("markers_servo", functools.partial(
    MarkerLoadDetector, fov=50.0, near=(0.2, 75.0),
    tracker=TrackerConfig(max_coast=4.0, angular_accel_noise=0.002)))
register_detector("markers_close", functools.partial(MarkerLoadDetector, fov=75.0, mount_back=0.2))
DETECTOR_OF = {("abstract", "approach"): "abstract", ("abstract", "grasp"): "abstract",
               ("markers", "approach"): "markers_servo", ("markers", "grasp"): "markers_close"}


#: Decoy placement: clearance kept from the walls, the target, the other decoys and the robot's
#: path (m, between bounding spheres), and the drift horizon over which the wall clearance holds (s).
DECOY_CLEARANCE, DECOY_HORIZON, DECOY_TRIES = 0.05, 30.0, 200


def _sphere(size: Any) -> float:
    """Bounding-sphere radius of a box (m): what a tumbling box can sweep."""
    return 0.5 * float(np.linalg.norm(np.asarray(size, dtype=float)))


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Distance from ``p`` to the segment ``a``-``b``."""
    ab = b - a
    t = float(np.clip((p - a) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * ab)))


def decoy_positions(env: Any, rng: np.random.Generator, kinds: list[str]) -> list[np.ndarray]:
    """Positions of decoy CTBs (``kinds``) beside and behind the target, in the robot's view,
    inside the station's free space: each decoy's bounding sphere stays
    :data:`DECOY_CLEARANCE` clear of the module walls at the start and after drifting with
    the load for :data:`DECOY_HORIZON` s (or the episode, if shorter), clear of the target,
    of the decoys placed before it, of the robot and of the robot's straight path to the
    target. Rejection sampling (:data:`DECOY_TRIES` draws per decoy); where no draw passes,
    the draw with the largest clearance is kept."""
    world, task = env.world, env.task
    load = world.load_state(task.load_ids[0])
    robot = world.robot_state(task.robot_ids[0])
    c = task.station.config
    lo = np.array([0.0, -c.half_width, -c.half_width])
    hi = np.array([c.hatch_x, c.half_width, c.half_width])
    horizon = min(DECOY_HORIZON, float(task.config.max_seconds))
    drift = np.asarray(load.linear_velocity, dtype=float) * horizon
    side, up = robot.rotation[:, 0], robot.rotation[:, 2]  # the image's horizontal, vertical
    back = load.position - robot.position
    back /= np.linalg.norm(back)
    grip = robot.position + robot.rotation @ np.asarray(task.model.gripper_point)
    r_target, r_robot = _sphere(task.scene.spec.size), float(task.model.radius)
    placed: list[tuple[np.ndarray, float]] = []
    for k, kind in enumerate(kinds):
        r = _sphere(LoadSpec.ctb(kind).size)
        best, best_gap = None, -np.inf
        for t in range(DECOY_TRIES):  # its own side first, then the other
            sign = (1.0 if k % 2 == 0 else -1.0) * (1.0 if t < DECOY_TRIES // 2 else -1.0)
            pos = (load.position + sign * rng.uniform(0.3, 0.8) * side
                   + rng.uniform(-0.3, 0.3) * up + rng.uniform(0.2, 0.8) * back)
            gaps = [float(np.min(np.concatenate([p - lo, hi - p]))) - r for p in (pos, pos + drift)]
            gaps += [float(np.linalg.norm(pos - load.position)) - r - r_target,
                     float(np.linalg.norm(pos - robot.position)) - r - r_robot,
                     _segment_distance(pos, grip, load.position) - r - r_robot]
            gaps += [float(np.linalg.norm(pos - q)) - r - rq for q, rq in placed]
            gap = min(gaps)
            if gap > best_gap:
                best, best_gap = pos, gap
            if gap >= DECOY_CLEARANCE:
                break
        assert best is not None
        placed.append((best, r))
    return [p for p, _ in placed]


def add_decoys(env: Any, rng: np.random.Generator, n: int = 2) -> MarkerVisuals | None:
    """``n`` CTBs beside and behind the target (:func:`decoy_positions`), with its attitude,
    drifting with it; markers (ids after the target's) when the env draws markers."""
    world, task = env.world, env.task
    load = world.load_state(task.load_ids[0])
    kinds = [("ctb_0.5", "ctb_1.0")[k % 2] for k in range(n)]
    ids, sizes = {}, []
    for k, (kind, pos) in enumerate(zip(kinds, decoy_positions(env, rng, kinds), strict=True)):
        spec = LoadSpec.ctb(kind)
        ids[f"decoy_{k}"] = world.add_load(spec, pos, load.quaternion, load.linear_velocity)
        sizes.append((f"decoy_{k}", spec.size))
    if not (env.task.needs_markers() or env.config.camera != "none"):
        return None
    return MarkerVisuals(world, LoadManifest(sizes, first_id=6 * len(task.load_ids)), ids)


def episode(task: str, detector: str, seed: int, tumble: float, decoys: int,
            record: bool = False, max_seconds: float | None = None,
            on_step: Callable[[Any, ServoApproachPolicy, dict[str, Any]], None] | None = None,
            load_detector: str | None = None) -> dict[str, Any]:
    """One seeded episode; ``record``: the per-step trace (Fig. 6 data); ``max_seconds``:
    another time limit than the task's; ``on_step(env, policy, info)``: called after every
    step (e.g. to draw frames); ``load_detector``: a registered detector other than
    :data:`DETECTOR_OF`'s (the same camera keeping its frames, say)."""
    limit = {} if max_seconds is None else {"max_seconds": max_seconds}
    name = load_detector or DETECTOR_OF[(detector, task)]
    env = registry.parallel_env(task, n_robots=1, load_detector=name,
                                load={"drift_speed": 0.03, "tumble_rate": math.radians(tumble)},
                                **limit)
    obs, _ = env.reset(seed=seed)
    decoy_markers = add_decoys(env, np.random.default_rng([seed, 7]), decoys)
    policy = (ServoApproachPolicy(env) if task == "approach"
              else grasp_policy(env, ServoApproachPolicy))
    sl = env.observation_slices
    trace, info, steps, t0 = [], {}, 0, time.perf_counter()
    while env.agents:
        if decoy_markers is not None:
            decoy_markers.sync()
        act = {a: policy.act(o, a) for a, o in obs.items()}
        obs, _, _, _, infos = env.step(act)
        info, steps = infos["robot_0"], steps + 1
        if on_step is not None:
            on_step(env, policy, info)
        if record:
            f = env.task
            world = env.world
            load = world.load_state(f.load_ids[0])
            r = world.robot_state(f.robot_ids[0])
            grip = r.position + r.rotation @ np.asarray(f.model.gripper_point)
            point = load.position + load.rotation @ f.scene.points_box[0]
            o = obs["robot_0"]
            status = policy.memory.get("robot_0", {}).get("status")
            det = f.load_detector
            trace.append({"t": info["time"], "distance": float(np.linalg.norm(point - grip)),
                          "observed": float(np.linalg.norm(o[sl["grasp_point"]]))
                          if o[sl["detected"]][0] > 0 else None,
                          "phase": int(status.phase) if status is not None else 0,
                          "fix": (det.last_observations[0] is not None
                                  if hasattr(det, "last_observations") else True)})
    det = env.task.load_detector
    out = {"task": task, "detector": detector, "seed": seed, "success": bool(info["success"]),
           "failure": info["failure"] or info["truncation_reason"], "time": info["time"],
           "steps": steps, "wall_s": time.perf_counter() - t0,
           "camera_frames": getattr(det, "frames", 0),
           "near_camera_frames": getattr(det, "near_frames", 0),
           "marker_measurements": getattr(det, "measurements", 0)}
    if task == "grasp":
        out["contact_impulse_before_grasp"] = float(info["contact_impulse_before_grasp"])
    if record:
        out["trace"] = trace
    env.close()
    return out


def scenario(detector: str, seed: int, tumble: float, decoys: int) -> dict[str, Any]:
    """Approach then grasp; success when both succeed."""
    app = episode("approach", detector, seed, tumble, decoys)
    grasp = episode("grasp", detector, seed, tumble, decoys)
    return {"seed": seed, "detector": detector, "success": app["success"] and grasp["success"],
            "approach": app, "grasp": grasp}


def summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Success rates, failures, contact impulse before grasp, time and cost."""
    n = len(rows)
    impulses = [r["grasp"]["contact_impulse_before_grasp"] for r in rows]
    fails: dict[str, int] = {}
    for r in rows:
        for part in ("approach", "grasp"):
            if not r[part]["success"]:
                key = f"{part}: {r[part]['failure']}"
                fails[key] = fails.get(key, 0) + 1
    frames = sum(r[p]["camera_frames"] for r in rows for p in ("approach", "grasp"))
    meas = sum(r[p]["marker_measurements"] for r in rows for p in ("approach", "grasp"))
    near = sum(r[p].get("near_camera_frames", 0) for r in rows for p in ("approach", "grasp"))
    return {"scenarios": n, "success_rate": sum(r["success"] for r in rows) / n,
            "approach_success": sum(r["approach"]["success"] for r in rows) / n,
            "grasp_success": sum(r["grasp"]["success"] for r in rows) / n,
            "failures": fails,
            "impulse_before_grasp_max": max(impulses), "impulse_before_grasp_median":
                float(np.median(impulses)),
            "approach_time_median_s": float(np.median([r["approach"]["time"] for r in rows])),
            "frames_with_target_marker": meas / frames if frames else None,
            "near_camera_frames_per_frame": near / frames if frames else None,
            "wall_s_per_scenario": float(np.mean([r["approach"]["wall_s"] + r["grasp"]["wall_s"]
                                                  for r in rows]))}


def plot(result: dict[str, Any], path: str) -> None:
    """Fig. 6 from the vision run: true and observed gripper-to-grasp-point distance over
    time, phases shaded, marker-track status along the bottom."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tr = result["trace"]
    t = np.array([s["t"] for s in tr])
    fig, ax = plt.subplots(figsize=(7.5, 4.0))
    colours = {1: "#dbe9f6", 2: "#fbe3c8", 3: "#d9f0d3", 4: "#eeeeee"}
    names = {1: "match (D1)", 2: "approach", 3: "hold D2", 4: "done"}
    phase = np.array([s["phase"] for s in tr])
    for p, col in colours.items():
        on = phase == p
        if on.any():
            ax.fill_between(t, 0, 1, where=on, color=col, transform=ax.get_xaxis_transform(),
                            label=names[p], step="mid")
    ax.plot(t, [s["distance"] for s in tr], "k-", lw=1.5, label="true distance")
    obs_t = [s["t"] for s in tr if s["observed"] is not None]
    ax.plot(obs_t, [s["observed"] for s in tr if s["observed"] is not None], ".", ms=2,
            color="tab:red", label="marker tracker estimate")
    lost = [s["t"] for s in tr if not s["fix"]]
    ax.plot(lost, np.full(len(lost), 0.01), "|", color="tab:gray",
            label="last camera frame: no target marker")
    if "grasp_start" in result:
        ax.axvline(result["grasp_start"], color="k", lw=0.8)
        ax.text(result["grasp_start"], 1.0, " grasp episode", fontsize=7, va="top")
    for d in (0.4, 0.1):
        ax.axhline(d, color="gray", lw=0.6, ls="--")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("gripper to grasp point (m)")
    ax.set_title(f"Visual-servo approach on ArUco markers (seed {result['seed']}, "
                 f"{'success' if result['success'] else result['failure']})")
    ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    atomic.save_figure(fig, path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """The command line (see the module doc)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--scenarios", type=int, default=10)
    p.add_argument("--seed", type=int, default=0, help="first scenario seed")
    p.add_argument("--tumble", type=float, default=2.0, help="largest tumble rate (deg/s)")
    p.add_argument("--decoys", type=int, default=2)
    p.add_argument("--detectors", default="abstract,markers")
    p.add_argument("--plot", help="write the Fig. 6-style plot of the first markers approach")
    p.add_argument("--json", action="store_true", help="print everything (per-scenario rows too)")
    p.add_argument("--rows", help="append each scenario's row to this JSON-lines file as it ends")
    p.add_argument("--merge", nargs="+", metavar="FILE",
                   help="no runs: the summary of the rows in these --rows files")
    a = p.parse_args(argv)
    if a.scenarios < 1:
        p.error("--scenarios must be >= 1")
    out: dict[str, Any] = {"config": vars(a).copy()}
    merged: dict[str, list[dict[str, Any]]] = {}
    for path in a.merge or ():
        with open(path) as f:
            for line in f:
                row = json.loads(line)
                merged.setdefault(row["detector"], []).append(row)
    if a.merge:
        a.detectors = ",".join(merged)
    for det in a.detectors.split(","):
        if a.merge:
            rows = sorted(merged[det], key=lambda r: r["seed"])
        else:
            rows = []
            for k in range(a.scenarios):
                rows.append(scenario(det, a.seed + k, a.tumble, a.decoys))
                if a.rows:
                    with open(a.rows, "a") as f:
                        f.write(json.dumps(rows[-1], default=str) + "\n")
        out[det] = summary(rows)
        out[det]["failed_seeds"] = [r["seed"] for r in rows if not r["success"]]
        out[det]["rows"] = rows
    if a.plot:
        run = episode("approach", "markers", a.seed, a.tumble, a.decoys, record=True)
        grasp = episode("grasp", "markers", a.seed, a.tumble, a.decoys, record=True)
        run["grasp_start"] = run["time"]  # the grasp episode drawn after the approach
        run["trace"] += [{**s, "t": s["t"] + run["time"]} for s in grasp["trace"]]
        run["success"] = run["success"] and grasp["success"]
        run["failure"] = run["failure"] or grasp["failure"]
        plot(run, a.plot)
        out["plot"] = {"path": a.plot, "success": run["success"], "approach_s": run["grasp_start"],
                       "grasp_s": grasp["time"]}
    if a.json:
        print(json.dumps(out, indent=1, default=str))
    else:
        for det in a.detectors.split(","):
            s = out[det]
            print(f"{det:9s} success {s['success_rate']:.0%} (approach {s['approach_success']:.0%}, "
                  f"grasp {s['grasp_success']:.0%}) over {s['scenarios']}; impulse before grasp "
                  f"max {s['impulse_before_grasp_max']:.3f} N s; failures {s['failures']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
