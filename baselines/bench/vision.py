"""``cobot bench vision``: what cameras and the marker pipeline cost.

Two tables:

* **per frame** (ms): rendering one robot-camera frame (``RobotCamera.capture`` with the
  loads' markers synced, tiny renderer, the approach scene: station, robot, load) and
  detecting in it (ArUco + PnP + fusion: ``MarkerPerception.observe``), per resolution;
  median over ``frames`` frames along a scripted approach, best beside;
* **env-steps/s** of the approach env (one robot, the scripted expert; only ``env.step``
  is timed) with cameras off, camera observations on (64x48 RGB every step, all three
  images at 20 Hz) and ``load_detector="markers"`` (160x120 at 10 Hz): steps/s of each
  whole episode, the median over ``episodes`` episodes (sustained) with the best beside.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from agents.perception.markers import MarkerPerception
from agents.policies.approach import ApproachPolicy
from cobot_envs import registry
from cobot_envs.world.camera import CameraMount, Intrinsics, RobotCamera
from cobot_envs.world.markers_visual import scene_markers

#: The env configurations timed (name, config over one-robot approach).
ENV_CONFIGS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("cameras off", {}),
    ("rgb 64x48 every step", {"camera": "rgb"}),
    ("all 64x48 at 20 Hz", {"camera": "all", "camera_hz": 20}),
    ("markers detector 160x120 at 10 Hz", {"load_detector": "markers"}),
    ("markers detector + rgb 64x48 at 20 Hz",
     {"load_detector": "markers", "camera": "rgb", "camera_hz": 20}),
)
RESOLUTIONS: tuple[tuple[int, int], ...] = ((64, 48), (160, 120), (320, 240))


def bench_frames(frames: int = 30, seed: int = 0) -> list[dict[str, Any]]:
    """Render and detect milliseconds per frame at each of :data:`RESOLUTIONS`."""
    env = registry.parallel_env("approach", n_robots=1)
    obs, _ = env.reset(seed=seed)
    world, task = env.world, env.task
    markers = scene_markers(world, task.load_ids)
    policy = ApproachPolicy(env)
    mount = CameraMount.gripper(task.model.gripper_point, task.model.gripper_axis)
    cams = [(w, h, RobotCamera(world, task.robot_ids[0], Intrinsics(w, h, 60.0), mount))
            for w, h in RESOLUTIONS]
    perception = {(w, h): MarkerPerception(markers.manifest, cam.intrinsics) for w, h, cam in cams}
    render: dict[tuple[int, int], list[float]] = {(w, h): [] for w, h, _ in cams}
    detect: dict[tuple[int, int], list[float]] = {(w, h): [] for w, h, _ in cams}
    found: dict[tuple[int, int], int] = {(w, h): 0 for w, h, _ in cams}
    for _ in range(frames):
        for _ in range(6):  # 10 Hz along the approach
            obs, *_ = env.step({a: policy.act(o, a) for a, o in obs.items()})
        for w, h, cam in cams:
            t0 = time.perf_counter()
            markers.sync()
            shot = cam.capture()
            t1 = time.perf_counter()
            seen = perception[(w, h)].observe(shot)
            t2 = time.perf_counter()
            render[(w, h)].append(1e3 * (t1 - t0))
            detect[(w, h)].append(1e3 * (t2 - t1))
            found[(w, h)] += "load_0" in seen
    env.close()
    return [{"resolution": f"{w}x{h}", "render_ms_median": float(np.median(render[(w, h)])),
             "render_ms_best": float(np.min(render[(w, h)])),
             "detect_ms_median": float(np.median(detect[(w, h)])),
             "detect_ms_best": float(np.min(detect[(w, h)])),
             "target_found": found[(w, h)] / frames} for w, h, _ in cams]


def bench_env(config: dict[str, Any], episodes: int = 3, seconds: float = 10.0,
              seed: int = 0) -> dict[str, float]:
    """Env-steps/s of whole scripted approach episodes (``seconds`` long at most)."""
    env = registry.parallel_env("approach", n_robots=1, max_seconds=seconds, **config)
    rates = []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        policy = ApproachPolicy(env)
        spent, steps = 0.0, 0
        while env.agents:
            vec = {a: (o["vector"] if isinstance(o, dict) else o) for a, o in obs.items()}
            act = {a: policy.act(o, a) for a, o in vec.items()}
            t0 = time.perf_counter()
            obs, *_ = env.step(act)
            spent += time.perf_counter() - t0
            steps += 1
        rates.append(steps / spent)
    env.close()
    return {"steps_per_s_median": float(np.median(rates)), "steps_per_s_best": float(np.max(rates)),
            "episodes": episodes}


def bench_vision(episodes: int = 3, seconds: float = 10.0, frames: int = 30) -> dict[str, Any]:
    """Both tables (see the module doc)."""
    bench_env({}, 1, 1.0)  # warm up (compiled kernels, first pybullet client)
    envs = []
    base = None
    for name, config in ENV_CONFIGS:
        row = {"env": name, **bench_env(config, episodes, seconds)}
        base = base or row["steps_per_s_median"]
        row["vs_cameras_off"] = row["steps_per_s_median"] / base
        envs.append(row)
    return {"frames": bench_frames(frames), "envs": envs}


def format_vision(result: dict[str, Any]) -> str:
    """The two tables as text."""
    lines = ["resolution | render ms (median, best) | detect ms (median, best) | target found"]
    for r in result["frames"]:
        lines.append(f"{r['resolution']:>10} | {r['render_ms_median']:7.2f} {r['render_ms_best']:7.2f} | "
                     f"{r['detect_ms_median']:7.2f} {r['detect_ms_best']:7.2f} | {r['target_found']:.2f}")
    lines.append("env | steps/s median | best | vs cameras off")
    for r in result["envs"]:
        lines.append(f"{r['env']:>40} | {r['steps_per_s_median']:8.1f} | {r['steps_per_s_best']:8.1f} | "
                     f"{r['vs_cameras_off']:.2f}")
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover
    import json

    print(json.dumps(bench_vision(), indent=2))
