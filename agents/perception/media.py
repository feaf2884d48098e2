"""Images from the perception pipeline: a frame and a robot-camera GIF with detections drawn.

Run: ``python -m agents.perception.media --frame docs/vision_frame.png
--gif docs/vision_approach.gif --servo-gif docs/vision_servo.gif``. The GIFs need imageio
(the ``dev`` extra).
"""

from __future__ import annotations

import argparse
import functools
from collections.abc import Sequence
from typing import Any

import cv2
import numpy as np

from agents.control.approach_guidance import Phase
from agents.perception import servo_study
from agents.perception.markers import MarkerPerception, draw_detections
from agents.perception.study import FOV, TARGET, build_scene
from agents.perception.tracker import LoadTracker
from cobot_envs.robots.cobot import CobotModel
from cobot_envs.tasks.detectors import DETECTORS, register_detector
from cobot_envs.world.camera import CameraMount, Intrinsics, RobotCamera, look_at


def _imageio() -> Any:
    try:
        import imageio.v2 as imageio  # noqa: PLC0415 - optional (dev extra), only for the GIFs
    except ImportError as exc:
        raise ImportError("the GIFs need imageio (pip install 'cobot-envs[dev]')") from exc
    return imageio


def save_frame(path: str, seed: int = 0, resolution: tuple[int, int] = (640, 480)) -> list[int]:
    """Render the decoy scene from 1.6 m, draw the detected markers and their axes, write a PNG.

    Returns the detected marker ids.
    """
    scene = build_scene(3, seed)
    intr = Intrinsics(*resolution, FOV)
    perception = MarkerPerception(scene.manifest, intr)
    position, rotation = look_at(TARGET + np.array([-1.6, -0.35, -0.25]), TARGET + np.array([0.2, 0.1, 0.1]))
    frame = scene.visuals.capture(position, rotation, intr)
    detections = perception.detect(frame.rgb)
    img = draw_detections(frame.rgb, detections, intr)
    for name, obs in perception.load_poses(detections, position, rotation).items():
        uv = intr.project(frame.to_camera(obs.position))[0]
        cv2.putText(img, name, (int(uv[0]) - 30, int(uv[1])), cv2.FONT_HERSHEY_SIMPLEX, 0.6,
                    (255, 40, 40), 2)
    cv2.imwrite(path, cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    scene.world.close()
    return [d.marker_id for d in detections]


def save_gif(path: str, seed: int = 0, frames: int = 30, resolution: tuple[int, int] = (320, 240)) -> dict:
    """A GIF from a robot's gripper camera closing from 2.2 m to 1.0 m on the drifting,
    tumbling target among three decoys, with the detections, the target's track status
    and its position error drawn.

    The robot is moved along a straight scripted path (set each frame), not flown (the
    closed loop: :func:`save_servo_gif`). Returns a summary.
    """
    imageio = _imageio()
    scene = build_scene(3, seed)
    world, target = scene.world, scene.ids["target"]
    world.set_body_state(target, TARGET, (0, 0, 0, 1), (-0.03, 0.01, -0.005), (0.05, 0.1, 0.15))
    model = CobotModel()
    yaw90 = (0.0, 0.0, float(np.sin(np.pi / 4)), float(np.cos(np.pi / 4)))  # body -Y along +x
    robot = world.add_robot(model, TARGET - np.array([2.2, 0.0, 0.0]), yaw90)
    intr = Intrinsics(*resolution, FOV)
    camera = RobotCamera(world, robot, intr, CameraMount.gripper(model.gripper_point, model.gripper_axis),
                         rate_hz=10.0, uid_to_world=scene.visuals.uid_to_world)
    perception, tracker = MarkerPerception(scene.manifest, intr), LoadTracker()
    images, errors = [], []
    for k in range(frames):
        if k:
            world.step(24)
        truth = world.load_state(target)
        distance = 2.2 - 1.2 * k / max(frames - 1, 1)
        world.set_body_state(robot, truth.position - np.array([distance, 0.0, 0.0]), yaw90)
        frame = scene.visuals.capture_robot(camera)
        detections = perception.detect(frame.rgb)
        obs = perception.load_poses(detections, frame.position, frame.rotation, frame.time).get("target")
        if obs is None:
            tracker.predict(frame.time)
        else:
            tracker.update(frame.time, obs.position, obs.quaternion, obs.covariance)
        img = draw_detections(frame.rgb, detections, intr, 0.05)
        err = float(np.linalg.norm(tracker.position - truth.position)) if tracker.time is not None else None
        errors.append(err)
        text = f"target: {tracker.status}" + ("" if err is None else f", error {1e3 * err:.0f} mm")
        cv2.putText(img, text, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 0), 1)
        images.append(img)
    world.close()
    imageio.mimsave(path, images, duration=0.1, loop=0)
    done = [e for e in errors if e is not None]
    return {"frames": frames, "final_status": tracker.status,
            "pos_err_mm": [None if e is None else round(1e3 * e) for e in errors],
            "pos_err_mm_median": round(1e3 * float(np.median(done)), 1) if done else None}


def save_servo_gif(path: str, seed: int = 0, every: int = 2, scale: int = 2, tumble: float = 2.0,
                   decoys: int = 2, max_seconds: float | None = None) -> dict[str, Any]:
    """A GIF from the closed loop: scenario ``seed`` of the servo study
    (:mod:`agents.perception.servo_study`, approach then grasp) flown by
    :class:`~agents.perception.servo.ServoApproachPolicy` on the marker tracker. Each GIF
    frame is the detector's own camera image (every ``every``-th camera frame, upscaled
    ``scale`` times): the camera at the gripper point, or the one behind it where that one
    missed the target, with the target's detected markers drawn (decoy markers are not the
    target's: not outlined), the guidance phase, the track status, the true gripper to
    grasp point distance and the tracked load centre's error; ``max_seconds``: a shorter
    time limit per episode than the tasks'. Returns a summary.
    """
    imageio = _imageio()
    for name in ("markers_servo", "markers_close"):  # the study's detectors, keeping their frames
        register_detector(f"{name}_frames", functools.partial(DETECTORS[name], keep_frames=True))
    images: list[np.ndarray] = []
    seen: dict[str, Any] = {"shots": 0, "near": 0, "errors": [], "task": ""}
    perceptions: dict[float, MarkerPerception] = {}

    def on_step(env: Any, policy: Any, info: dict[str, Any]) -> None:
        det, task, world = env.task.load_detector, env.task, env.world
        shots = det.frames + det.near_frames
        if shots == seen["shots"]:
            return
        seen["shots"] = shots
        if det.frames % every or det.last_frames[0] is None:
            return
        shot = det.last_frames[0]
        fov = shot.intrinsics.fov
        if fov not in perceptions:
            perceptions[fov] = MarkerPerception(det.markers.manifest, shot.intrinsics)
        img = draw_detections(shot.rgb, perceptions[fov].detect(shot.rgb), shot.intrinsics, 0.05)
        img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
        load = world.load_state(task.load_ids[0])
        robot = world.robot_state(task.robot_ids[0])
        grip = robot.position + robot.rotation @ np.asarray(task.model.gripper_point)
        distance = float(np.linalg.norm(load.position + load.rotation @ task.scene.points_box[0] - grip))
        status = policy.memory.get("robot_0", {}).get("status")
        tracker = det.trackers[0]
        err = (float(np.linalg.norm(tracker.position - load.position))
               if tracker.status in ("tracking", "coasting") else None)
        near = det.near is not None and abs(fov - det.intrinsics.fov) > 1e-9
        back = det.near[0] if near else det.mount_back
        seen["near"] += near
        seen["errors"].append(err)
        lines = [f"{seen['task']} {info['time']:4.1f} s  "
                 f"{Phase(status.phase).name if status is not None else 'WAIT'}  track {tracker.status}",
                 f"camera {f'{back:.1f} m behind gripper' if back > 0 else 'at gripper point'}, "
                 f"{fov:.0f} deg",
                 f"to grasp point {distance:.2f} m" + ("" if err is None else f", error {1e3 * err:.0f} mm")]
        for k, text in enumerate(lines):
            cv2.putText(img, text, (5, 14 + 14 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (255, 255, 0), 1)
        images.append(img)

    out: dict[str, Any] = {"seed": seed}
    for task in ("approach", "grasp"):
        seen["task"] = task
        run = servo_study.episode(task, "markers", seed, tumble, decoys, on_step=on_step,
                                  max_seconds=max_seconds,
                                  load_detector=f"{servo_study.DETECTOR_OF[('markers', task)]}_frames")
        out[task] = {"success": run["success"], "failure": run["failure"], "time": round(run["time"], 2)}
        seen["shots"] = 0
    imageio.mimsave(path, images, duration=0.1, loop=0)
    done = [e for e in seen["errors"] if e is not None]
    out.update(frames=len(images), near_camera_frames=seen["near"],
               pos_err_mm_median=round(1e3 * float(np.median(done)), 1) if done else None)
    return out


def main(argv: Sequence[str] | None = None) -> None:
    """CLI: ``python -m agents.perception.media [--frame PNG] [--gif GIF] [--seed S]``."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frame", metavar="PNG", help="frame of the decoy scene with detections")
    parser.add_argument("--gif", metavar="GIF", help="robot-camera approach with detections")
    parser.add_argument("--servo-gif", metavar="GIF",
                        help="robot camera of a closed-loop visual-servo approach and grasp")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if not (args.frame or args.gif or args.servo_gif):
        parser.error("give --frame, --gif and/or --servo-gif")
    if args.frame:
        print(f"wrote {args.frame}: markers {save_frame(args.frame, args.seed)}")
    if args.gif:
        print(f"wrote {args.gif}: {save_gif(args.gif, args.seed)}")
    if args.servo_gif:
        print(f"wrote {args.servo_gif}: {save_servo_gif(args.servo_gif, args.seed)}")


if __name__ == "__main__":
    main()
