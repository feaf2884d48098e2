"""Images from the perception pipeline: a frame and a robot-camera GIF with detections drawn.

Run: ``python -m agents.perception.media --frame docs/vision_frame.png
--gif docs/vision_approach.gif``. The GIF needs imageio (the ``dev`` extra).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import cv2
import numpy as np

from agents.perception.markers import MarkerPerception, draw_detections
from agents.perception.study import FOV, TARGET, build_scene
from agents.perception.tracker import LoadTracker
from cobot_envs.robots.cobot import CobotModel
from cobot_envs.world.camera import CameraMount, Intrinsics, RobotCamera, look_at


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

    The robot is moved along a straight scripted path (set each frame), not flown:
    the visual-servo loop is not part of this module. Returns a summary.
    """
    try:
        import imageio.v2 as imageio  # noqa: PLC0415 - optional (dev extra), only for the GIF
    except ImportError as exc:
        raise ImportError("save_gif needs imageio (pip install 'cobot-envs[dev]')") from exc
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


def main(argv: Sequence[str] | None = None) -> None:
    """CLI: ``python -m agents.perception.media [--frame PNG] [--gif GIF] [--seed S]``."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frame", metavar="PNG", help="frame of the decoy scene with detections")
    parser.add_argument("--gif", metavar="GIF", help="robot-camera approach with detections")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if not (args.frame or args.gif):
        parser.error("give --frame and/or --gif")
    if args.frame:
        print(f"wrote {args.frame}: markers {save_frame(args.frame, args.seed)}")
    if args.gif:
        print(f"wrote {args.gif}: {save_gif(args.gif, args.seed)}")


if __name__ == "__main__":
    main()
