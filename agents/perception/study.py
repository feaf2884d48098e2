"""Marker perception study: pose accuracy, detection and identification rates, cost per frame.

A world built directly (station, a target CTB and decoy CTBs with markers, a
free camera pose), not a task. Each trial puts the camera at a given range
from the centre of the target's ``-x`` face marker, at a given viewing angle
from that face's normal (random azimuth), aims it at the marker (a few cm of
random aim error) and compares the perceived box pose with the truth.

Tables (``--json`` prints them as one JSON object):

Columns: ``marker_*`` are the errors of the facing marker's own PnP pose
(position of its centre, attitude); ``pos_*`` / ``att_*`` those of the target
box pose (marker poses moved to the box centre through the manifest, so an
attitude error also moves the centre by the lever arm, half the box depth).

* ``range``: errors vs range (0.3-3 m) at near-frontal view (0-10 deg), for
  each resolution;
* ``angle``: errors vs viewing angle at 1 m;
* ``pose_noise``: errors in the world frame at 1 m when the camera pose the
  robot believes is noisy (:data:`POSE_NOISE`);
* ``decoys``: target plus decoys in view (1-2.5 m): detection, identification
  and false-identification rates;
* ``cost``: render and detect milliseconds per frame for each resolution;
* ``tracking``: :func:`tracking_run`, the tracker on rendered frames of a
  drifting, tumbling load with dropped frames, a blackout and an outlier.

Run: ``python -m agents.perception.study [--trials N] [--json]``
(images: :mod:`agents.perception.media`).
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from agents.perception.markers import MarkerPerception
from agents.perception.tracker import LoadTracker
from cobot_envs.loads import LoadSpec
from cobot_envs.markers import LoadManifest
from cobot_envs.world.camera import Intrinsics, look_at
from cobot_envs.world.markers_visual import MarkerVisuals
from cobot_envs.world.sim import WorldConfig, ZeroGWorld

#: Target box centre in the station module (m).
TARGET = np.array([5.0, 0.0, 0.0])
RANGES = (0.3, 0.5, 1.0, 1.5, 2.0, 3.0)
ANGLES = (0.0, 15.0, 30.0, 45.0, 60.0, 75.0)
RESOLUTIONS = ((320, 240), (640, 480))
#: Camera pose noise (position std m, attitude std rad): none, a good localiser, the
#: paper's measurement noise (0.05 m, 0.03 rad: docs/architecture.md#physical-defaults-and-their-sources).
POSE_NOISE = ((0.0, 0.0), (0.01, 0.01), (0.05, 0.03))
FOV = 60.0


@dataclass
class Scene:
    """A station with a target CTB and decoys, their markers drawn."""

    world: ZeroGWorld
    manifest: LoadManifest
    visuals: MarkerVisuals
    ids: dict[str, int]
    spec: LoadSpec


def build_scene(n_decoys: int = 0, seed: int = 0) -> Scene:
    """The target ``ctb_1.0`` at :data:`TARGET` (attitude identity) and ``n_decoys`` CTBs
    around it (0.5-0.7 m away, off the -x side so they do not hide it)."""
    rng = np.random.default_rng(seed)
    world = ZeroGWorld(WorldConfig())
    spec = LoadSpec.ctb("ctb_1.0")
    ids = {"target": world.add_load(spec, TARGET)}
    sizes = [("target", spec.size)]
    for k in range(n_decoys):
        decoy = LoadSpec.ctb(("ctb_0.5", "ctb_1.0")[k % 2])
        ang = 2 * np.pi * k / max(n_decoys, 1) + rng.uniform(-0.3, 0.3)
        offset = np.array([rng.uniform(0.1, 0.5), 0.6 * np.cos(ang), 0.6 * np.sin(ang)])
        quat = Rotation.from_rotvec(rng.uniform(-0.4, 0.4, 3)).as_quat()
        ids[f"decoy{k}"] = world.add_load(decoy, TARGET + offset, quat)
        sizes.append((f"decoy{k}", decoy.size))
    manifest = LoadManifest(sizes)
    return Scene(world, manifest, MarkerVisuals(world, manifest, ids), ids, spec)


def camera_for(scene: Scene, distance: float, angle_deg: float,
               rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Camera pose ``distance`` from the target's -x marker, ``angle_deg`` off its normal."""
    entry = next(e for e in scene.manifest.markers_of("target") if e.face == "-x")
    state = scene.world.load_state(scene.ids["target"])
    centre = state.position + state.rotation @ entry.position
    normal = state.rotation @ entry.rotation[:, 2]
    psi = rng.uniform(0, 2 * np.pi)
    axis = np.array([0.0, np.cos(psi), np.sin(psi)])
    direction = Rotation.from_rotvec(np.radians(angle_deg) * axis).apply(normal)
    aim = centre + rng.uniform(-0.02, 0.02, 3)
    return look_at(centre + distance * direction, aim)


def _att_err_deg(r_obs: np.ndarray, r_true: np.ndarray) -> float:
    return float(np.degrees(Rotation.from_matrix(r_obs @ r_true.T).magnitude()))


def trial(scene: Scene, perception: MarkerPerception, intr: Intrinsics, distance: float,
          angle_deg: float, rng: np.random.Generator,
          pose_noise: tuple[float, float] = (0.0, 0.0)) -> dict[str, float | bool | int]:
    """One frame: render, detect, compare with the truth.

    Marker errors are those of the target's facing (-x) marker's PnP pose; load
    errors those of the target box pose fused from all its detected markers, both
    in the world frame through the camera pose the robot believes: the true one
    plus ``pose_noise`` (position std m, attitude std rad). A detection is a false
    identification when its image centre is not on the true image of the marker
    its id names (farther than half its side, at least 3 px).
    """
    position, rotation = camera_for(scene, distance, angle_deg, rng)
    t0 = time.perf_counter()
    frame = scene.visuals.capture(position, rotation, intr)
    t1 = time.perf_counter()
    detections = perception.detect(frame.rgb)
    believed_p = position + rng.normal(0.0, pose_noise[0], 3)
    believed_r = Rotation.from_rotvec(rng.normal(0.0, pose_noise[1], 3)).as_matrix() @ rotation
    obs = perception.load_poses(detections, believed_p, believed_r, frame.time)
    t2 = time.perf_counter()
    out: dict[str, float | bool | int] = {"render_ms": 1e3 * (t1 - t0), "detect_ms": 1e3 * (t2 - t1),
                                          "detected": "target" in obs, "false_ids": 0}
    right = False
    for det in detections:
        entry = scene.manifest.entry(det.marker_id)
        truth = scene.world.load_state(scene.ids[entry.load])
        centre = truth.position + truth.rotation @ entry.position
        side = float(np.linalg.norm(det.corners[1] - det.corners[0]))
        seen_at = intr.project(frame.to_camera(centre))[0]
        if np.linalg.norm(det.corners.mean(axis=0) - seen_at) > max(3.0, side / 2):
            out["false_ids"] = int(out["false_ids"]) + 1
            continue
        if entry.load == "target":
            right = True
            if entry.face == "-x":
                measured = believed_p + believed_r @ det.translation
                out["marker_pos_err"] = float(np.linalg.norm(measured - centre))
                out["marker_att_err"] = _att_err_deg(believed_r @ det.rotation,
                                                     truth.rotation @ entry.rotation)
    if "target" in obs:
        truth = scene.world.load_state(scene.ids["target"])
        out["pos_err"] = float(np.linalg.norm(obs["target"].position - truth.position))
        out["att_err"] = _att_err_deg(obs["target"].rotation, truth.rotation)
    out["identified"] = right
    return out


def summarise(rows: Sequence[dict[str, float | bool | int]]) -> dict[str, float | int | None]:
    """Rates, error statistics (median and 95th percentile; mm, deg) and median cost."""

    def stat(key: str, scale: float, q: float) -> float | None:
        a = np.array([r[key] for r in rows if key in r]) * scale
        return None if a.size == 0 else round(float(np.percentile(a, q)), 2)

    n = len(rows)
    out: dict[str, float | int | None] = {
        "frames": n, "detection_rate": round(sum(bool(r["detected"]) for r in rows) / n, 3),
        "identification_rate": round(sum(bool(r["identified"]) for r in rows) / n, 3),
        "false_ids": int(sum(int(r["false_ids"]) for r in rows))}
    for key, scale, unit in (("marker_pos_err", 1e3, "mm"), ("marker_att_err", 1.0, "deg"),
                             ("pos_err", 1e3, "mm"), ("att_err", 1.0, "deg")):
        name = key.replace("pos_err", "pos").replace("att_err", "att")
        out[f"{name}_{unit}_median"] = stat(key, scale, 50)
        out[f"{name}_{unit}_p95"] = stat(key, scale, 95)
    out["render_ms_median"] = round(float(np.median([r["render_ms"] for r in rows])), 1)
    out["detect_ms_median"] = round(float(np.median([r["detect_ms"] for r in rows])), 2)
    return out


def tracking_run(seed: int = 0, frames: int = 60, rate_hz: float = 10.0,
                 resolution: tuple[int, int] = (640, 480), drop: float = 0.2,
                 gap: tuple[int, int] = (30, 40), outlier_frame: int = 20,
                 trace: bool = False) -> dict[str, object]:
    """A drifting, tumbling target among two decoys seen by a fixed camera at ``rate_hz``:
    marker perception feeding :class:`~agents.perception.tracker.LoadTracker`.

    A fraction ``drop`` of the frames is dropped at random and every frame in
    ``gap`` (a one-second blackout); at ``outlier_frame`` the measurement is
    displaced by 0.3 m (a misread marker). Errors are against the true state;
    ``trace`` adds the per-frame rows under ``"trace"``.
    """
    rng = np.random.default_rng(seed)
    scene = build_scene(2, seed)
    world, target = scene.world, scene.ids["target"]
    world.set_body_state(target, TARGET, (0, 0, 0, 1), (-0.03, 0.01, -0.005), (0.05, 0.1, 0.15))
    intr = Intrinsics(*resolution, FOV)
    perception = MarkerPerception(scene.manifest, intr)
    position, rotation = look_at(TARGET - np.array([1.5, 0.0, 0.0]), TARGET)
    tracker = LoadTracker()  # measurement noise: each observation's own covariance
    substeps = int(round(world.config.physics_hz / rate_hz))
    rows = []
    for k in range(frames):
        if k:
            world.step(substeps)
        t = world.time
        meas = None
        dropped = gap[0] <= k < gap[1] or (k != outlier_frame and rng.random() < drop)
        if not dropped:
            obs = perception.observe(scene.visuals.capture(position, rotation, intr)).get("target")
            if obs is not None:
                meas = (obs.position + (0.3 if k == outlier_frame else 0.0), obs.quaternion,
                        obs.covariance)
        accepted = tracker.update(t, *meas) if meas is not None else None
        if meas is None:
            tracker.predict(t)
        truth = world.load_state(target)
        rows.append({"k": k, "status": tracker.status, "measured": meas is not None,
                     "accepted": accepted,
                     "pos_err": float(np.linalg.norm(tracker.position - truth.position)),
                     "vel_err": float(np.linalg.norm(tracker.velocity - truth.linear_velocity)),
                     "att_err": float(np.degrees((Rotation.from_quat(tracker.quaternion)
                                                  * Rotation.from_quat(truth.quaternion).inv()).magnitude())),
                     "rate_err": float(np.linalg.norm(tracker.angular_velocity
                                                      - truth.angular_velocity_world))})
    world.close()
    settled = [r for r in rows if r["k"] >= 10 and r["status"] != "none"]
    coast = [r for r in rows if gap[0] <= r["k"] < gap[1]]

    def med(key: str, sel: list[dict[str, object]], scale: float = 1.0) -> float:
        return round(float(np.median([float(r[key]) for r in sel])) * scale, 2)

    return {"resolution": f"{resolution[0]}x{resolution[1]}", "frames": frames, "rate_hz": rate_hz,
            "measured_frames": sum(bool(r["measured"]) for r in rows),
            "outlier_rejected": rows[outlier_frame]["accepted"] is False,
            "final_status": rows[-1]["status"],
            "pos_err_mm_median": med("pos_err", settled, 1e3),
            "pos_err_mm_max_in_gap": round(max(float(r["pos_err"]) for r in coast) * 1e3, 1),
            "vel_err_mm_s_median": med("vel_err", settled, 1e3),
            "att_err_deg_median": med("att_err", settled),
            "rate_err_deg_s_median": med("rate_err", settled, float(np.degrees(1.0))),
            "statuses": sorted({str(r["status"]) for r in rows}), **({"trace": rows} if trace else {})}


def run_study(trials: int = 8, seed: int = 0, resolutions: Sequence[tuple[int, int]] = RESOLUTIONS,
              ranges: Sequence[float] = RANGES, angles: Sequence[float] = ANGLES,
              n_decoys: int = 3, tracking: bool = True) -> dict[str, list[dict[str, object]]]:
    """All the tables (see the module docstring); ``trials`` frames per cell."""
    rng = np.random.default_rng(seed)
    tables: dict[str, list[dict[str, object]]] = {"range": [], "angle": [], "pose_noise": [],
                                                  "decoys": [], "cost": [],
                                                  "tracking": [tracking_run(seed)] if tracking else []}
    scene = build_scene(0, seed)
    for w, h in resolutions:
        intr = Intrinsics(w, h, FOV)
        perception = MarkerPerception(scene.manifest, intr)
        for d in ranges:
            rows = [trial(scene, perception, intr, d, rng.uniform(0, 10), rng) for _ in range(trials)]
            tables["range"].append({"resolution": f"{w}x{h}", "range_m": d, **summarise(rows)})
    w, h = resolutions[-1]
    intr = Intrinsics(w, h, FOV)
    perception = MarkerPerception(scene.manifest, intr)
    for a in angles:
        rows = [trial(scene, perception, intr, 1.0, a, rng) for _ in range(trials)]
        tables["angle"].append({"resolution": f"{w}x{h}", "angle_deg": a, **summarise(rows)})
    for noise in POSE_NOISE:
        rows = [trial(scene, perception, intr, 1.0, rng.uniform(0, 30), rng, noise) for _ in range(trials)]
        tables["pose_noise"].append({"resolution": f"{w}x{h}", "camera_pos_std_m": noise[0],
                                     "camera_att_std_rad": noise[1], **summarise(rows)})
    scene.world.close()
    decoy_scene = build_scene(n_decoys, seed + 1)
    perception = MarkerPerception(decoy_scene.manifest, intr)
    rows = [trial(decoy_scene, perception, intr, rng.uniform(1.0, 2.5), rng.uniform(0, 30), rng)
            for _ in range(3 * trials)]
    tables["decoys"].append({"resolution": f"{w}x{h}", "decoys": n_decoys, **summarise(rows)})
    for w, h in ((64, 48), *resolutions):
        intr = Intrinsics(w, h, FOV)
        perception = MarkerPerception(decoy_scene.manifest, intr)
        rows = [trial(decoy_scene, perception, intr, 1.5, 10.0, rng) for _ in range(trials)]
        tables["cost"].append({"resolution": f"{w}x{h}", "bodies": len(decoy_scene.ids),
                               "render_ms_median": summarise(rows)["render_ms_median"],
                               "detect_ms_median": summarise(rows)["detect_ms_median"]})
    decoy_scene.world.close()
    return tables


def format_tables(tables: dict[str, list[dict[str, object]]]) -> str:
    """Markdown tables of :func:`run_study`'s result."""
    out = []
    for name, rows in tables.items():
        if not rows:
            continue
        keys = list(rows[0])
        out.append(f"### {name}\n\n| " + " | ".join(keys) + " |\n|" + "---|" * len(keys))
        out += ["| " + " | ".join("-" if r[k] is None else str(r[k]) for k in keys) + " |" for r in rows]
        out.append("")
    return "\n".join(out)


def main(argv: Sequence[str] | None = None) -> None:
    """CLI: ``python -m agents.perception.study [--trials N] [--seed S] [--json]``."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--trials", type=int, default=8, help="frames per table cell")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true", help="print the tables as JSON")
    args = parser.parse_args(argv)
    if args.trials < 1:
        raise ValueError(f"--trials must be >= 1, got {args.trials}")
    tables = run_study(args.trials, args.seed)
    print(json.dumps(tables, indent=1) if args.json else format_tables(tables))


if __name__ == "__main__":
    main()
