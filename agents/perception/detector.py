"""The marker pipeline as a task load detector: ``load_detector="markers"``.

:class:`MarkerLoadDetector` implements :class:`cobot_envs.tasks.detectors.LoadDetector`:
each robot carries a :class:`~cobot_envs.world.camera.RobotCamera` (gripper side, own
resolution and rate); each frame is searched for ArUco markers, their PnP poses fused into
load poses (:class:`~agents.perception.markers.MarkerPerception`), the target load (the
task's load 0, ``load_0`` in the manifest; markers of other loads are not its own) is
identified and fed to a per-robot :class:`~agents.perception.tracker.LoadTracker`. The
tracker's estimate (tracking or coasting) fills the same observation rows as the abstract
detector, relative to the robot's *measured* state: the camera pose used to place a
detection in the world is the robot's own estimate, as on a real robot.

By default every robot looks for load 0. A task with several loads (``unload``) names each
robot's target with :meth:`MarkerLoadDetector.set_targets` (a load index, or -1: that
robot's camera is off and its tracker idle); a robot whose target changes starts a new
track.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.perception.markers import LoadObservation, MarkerPerception
from agents.perception.tracker import LoadTracker, TrackerConfig
from cobot_envs.robots.cobot import CobotModel
from cobot_envs.robots.state import BodyState
from cobot_envs.tasks.base import Frame
from cobot_envs.tasks.detectors import estimate_rows
from cobot_envs.validation import check_range
from cobot_envs.world.camera import CameraFrame, CameraMount, Intrinsics, RobotCamera
from cobot_envs.world.markers_visual import MarkerVisuals, load_identity
from cobot_envs.world.sim import ZeroGWorld

#: Tracker statuses whose estimate is handed to the policy.
VALID = ("tracking", "coasting")


class MarkerLoadDetector:
    """Camera + ArUco + PnP + identification + Kalman tracker, per robot.

    Args:
        config: The task config (unused beyond the protocol; the camera is set here).
        width, height: Detector camera resolution (pixels). 160x120 with a 60 deg fov sees a
            ``ctb_0.5`` face marker (about 0.2 m) 19 px wide at 1.5 m, the approach's
            farthest start; 64x48 would see 8 px, below ArUco's reliable size.
        fov: Vertical field of view (degrees).
        rate_hz: Camera rate (Hz); between frames the trackers predict.
        tracker: Tracker noise model and gating.
        keep_frames: Keep the last camera frame of each robot (:attr:`last_frames`, for plots).
        mount_back: The camera sits this far behind the gripper point, along the gripper
            axis (m; 0: at the gripper point, the envs' camera). A camera behind the
            gripper keeps the grasp face in view in the last centimetres of a grasp.
        near: A second camera per robot, ``(mount_back, fov)``, drawn only in the frames
            where the first one does not find the target (None: no second camera). A
            camera at the gripper point sees a far marker large but loses it close up; one
            behind the gripper holds it close up: together they hold the marker from the
            approach's start down to contact at the cost of one camera frame most of the time.
    """

    needs_markers = True

    def __init__(self, config: Any = None, width: int = 160, height: int = 120, fov: float = 60.0,
                 rate_hz: float = 10.0, tracker: TrackerConfig | None = None,
                 keep_frames: bool = False, mount_back: float = 0.0,
                 near: tuple[float, float] | None = None) -> None:
        check_range("MarkerLoadDetector.rate_hz", rate_hz, 0.1, 1000.0)
        check_range("MarkerLoadDetector.mount_back", mount_back, 0.0, 1.0)
        self.mount_back = float(mount_back)
        self.intrinsics = Intrinsics(width, height, fov, 0.05, 8.0)
        self.near: tuple[float, Intrinsics] | None = None
        if near is not None:
            if len(near) != 2:
                raise ValueError(f"MarkerLoadDetector.near must be (mount_back, fov), got {near!r}")
            check_range("MarkerLoadDetector.near mount_back", near[0], 0.0, 1.0)
            self.near = (float(near[0]), Intrinsics(width, height, float(near[1]), 0.05, 8.0))
        self.rate_hz = float(rate_hz)
        self.tracker_config = tracker or TrackerConfig()
        self.keep_frames = keep_frames
        self._clear()

    def _clear(self) -> None:
        self.world: ZeroGWorld | None = None
        self.model: CobotModel | None = None
        self.markers: MarkerVisuals | None = None
        self.perception: MarkerPerception | None = None
        self.near_perception: MarkerPerception | None = None
        self.cameras: list[RobotCamera] = []
        self.near_cameras: list[RobotCamera] = []
        self.trackers: list[LoadTracker] = []
        self.last_frames: list[CameraFrame | None] = []
        self.last_observations: list[LoadObservation | None] = []
        self.targets: list[int] = []
        self.frames = 0
        self.near_frames = 0
        self.measurements = 0
        self._next = 0.0

    def reset(self, world: ZeroGWorld, robot_ids: list[int], load_ids: list[int],
              model: CobotModel, rng: np.random.Generator) -> None:
        """New trackers for the episode's robots (cameras come with the markers)."""
        self._clear()
        self.world, self.model = world, model
        self._robot_ids = list(robot_ids)
        self.trackers = [LoadTracker(self.tracker_config) for _ in robot_ids]
        self.last_frames = [None] * len(robot_ids)
        self.last_observations = [None] * len(robot_ids)
        self.targets = [0] * len(robot_ids)

    def set_targets(self, targets: list[int]) -> None:
        """The load index each robot looks for (-1: none, its camera stays off); a robot
        whose target changes forgets its track.

        Raises:
            ValueError: Not one integer >= -1 per robot.
        """
        if len(targets) != len(self.trackers) or any(int(t) < -1 for t in targets):
            raise ValueError(f"MarkerLoadDetector.set_targets needs one load index >= -1 per "
                             f"robot ({len(self.trackers)}), got {list(targets)}")
        for i, t in enumerate(targets):
            if int(t) != self.targets[i]:
                self.targets[i] = int(t)
                self.trackers[i].reset()
                self.last_observations[i] = None

    def attach_markers(self, markers: MarkerVisuals | None) -> None:
        """The episode's marker quads: its manifest is what the perception knows."""
        if markers is None:
            raise ValueError("load_detector='markers' needs the loads' markers (the env draws "
                             "them at reset); got None")
        assert self.world is not None and self.model is not None, "reset() first"
        self.markers = markers
        self.perception = MarkerPerception(markers.manifest, self.intrinsics)
        self.cameras = self._cameras(self.mount_back, self.intrinsics)
        if self.near is not None:
            self.near_perception = MarkerPerception(markers.manifest, self.near[1])
            self.near_cameras = self._cameras(*self.near)

    def _cameras(self, back: float, intrinsics: Intrinsics) -> list[RobotCamera]:
        """One camera per robot, ``back`` metres behind the gripper point."""
        assert self.world is not None and self.model is not None and self.markers is not None
        axis = np.asarray(self.model.gripper_axis, dtype=float)
        mount = CameraMount.gripper(np.asarray(self.model.gripper_point) - back * axis, axis)
        return [RobotCamera(self.world, wid, intrinsics, mount, self.rate_hz,
                            self.markers.uid_to_world) for wid in self._robot_ids]

    def _look(self, frame: Frame, i: int, cam: RobotCamera, perception: MarkerPerception
              ) -> tuple[LoadObservation | None, CameraFrame]:
        """Robot ``i``'s camera ``cam``: one frame, its target's observation (or None)."""
        shot = cam.capture()
        m = frame.measured
        # the camera's pose as the robot believes it: its measured pose times the mount
        r_bc = frame.robots.rotation[i].T @ shot.rotation
        p_bc = frame.robots.rotation[i].T @ (shot.position - frame.robots.position[i])
        p_wc, r_wc = m.position[i] + m.rotation[i] @ p_bc, m.rotation[i] @ r_bc
        seen = perception.load_poses(perception.detect(shot.rgb), p_wc, r_wc, frame.time)
        return perception.identify(seen, load_identity(self.targets[i])), shot

    def _measure(self, frame: Frame) -> None:
        """One camera frame per robot: detect, identify the target, update its tracker."""
        assert self.markers is not None and self.perception is not None
        self.markers.sync()
        for i, (cam, tracker) in enumerate(zip(self.cameras, self.trackers, strict=True)):
            if self.targets[i] < 0:
                continue
            obs, shot = self._look(frame, i, cam, self.perception)
            self.frames += 1
            if obs is None and self.near_perception is not None:
                obs, shot = self._look(frame, i, self.near_cameras[i], self.near_perception)
                self.near_frames += 1
            self.last_observations[i] = obs
            if self.keep_frames:
                self.last_frames[i] = shot
            if obs is None:
                tracker.step(frame.time, None)
            else:
                self.measurements += 1
                tracker.step(frame.time, (obs.position, obs.quaternion, obs.covariance))

    def estimates(self, frame: Frame) -> list[BodyState | None]:
        """Each robot's tracked state of its target load at ``frame`` (None: no valid track
        or no target)."""
        if self.perception is None:
            raise RuntimeError("MarkerLoadDetector has no markers: attach_markers() first")
        if frame.time >= self._next - 1e-9:
            self._measure(frame)
            self._next = frame.time + 1.0 / self.rate_hz
        else:
            for tracker in self.trackers:
                tracker.predict(frame.time)
        out: list[BodyState | None] = []
        for tracker, target in zip(self.trackers, self.targets, strict=True):
            if target >= 0 and tracker.status in VALID:
                out.append(BodyState(tracker.position.copy(), tracker.quaternion.copy(),
                                     tracker.velocity.copy(), tracker.angular_velocity_body.copy()))
            else:
                out.append(None)
        return out

    def rows(self, frame: Frame, points_box: np.ndarray, normals_box: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
        """See :meth:`cobot_envs.tasks.detectors.LoadDetector.rows`."""
        assert self.model is not None
        return estimate_rows(frame, self.model, self.estimates(frame), points_box, normals_box)

    @property
    def statuses(self) -> list[str]:
        """Each robot's tracker status."""
        return [t.status for t in self.trackers]

    def __getstate__(self) -> dict[str, Any]:
        """Pickle the settings only (cameras and markers hold the running world)."""
        return {"intrinsics": self.intrinsics, "rate_hz": self.rate_hz,
                "tracker_config": self.tracker_config, "keep_frames": self.keep_frames,
                "mount_back": self.mount_back, "near": self.near}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._clear()
