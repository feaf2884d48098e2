"""The environments' camera observations: one :class:`RobotCamera` per robot, at a decimated rate.

``config.camera`` picks the images (``rgb``, ``depth``, ``segmentation`` or ``all``),
``config.camera_hz`` their rate (a frame every ``control_hz / camera_hz`` control
steps; in between the last image is repeated) and ``config.camera_markers`` whether
the loads carry their fiducial markers (:func:`cobot_envs.world.markers_visual.scene_markers`,
drawn by the env at reset). Cameras see; they never touch the dynamics: the marker
quads have no collision shape and no mass, and nothing is drawn when the camera is off.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from cobot_envs.tasks.base import Task, TaskConfig
from cobot_envs.world.camera import CameraFrame, CameraMount, Intrinsics, RobotCamera
from cobot_envs.world.markers_visual import MarkerVisuals, scene_markers
from cobot_envs.world.sim import ZeroGWorld

#: Depth saturates here (m).
FAR = 5.0
#: Image keys of each ``camera`` setting (``all``: every image under its own key).
IMAGE_KEYS: dict[str, tuple[str, ...]] = {"rgb": ("camera",), "depth": ("camera",),
                                          "segmentation": ("camera",),
                                          "all": ("rgb", "depth", "segmentation")}


def image_space(kind: str, width: int, height: int) -> spaces.Box:
    """The space of one image: ``rgb`` (H, W, 3) uint8, ``depth`` (H, W, 1) float32 metres,
    ``segmentation`` (H, W, 1) int32 world body id (-1: background, walls)."""
    if kind == "rgb":
        return spaces.Box(0, 255, (height, width, 3), np.uint8)
    if kind == "depth":
        return spaces.Box(0.0, np.inf, (height, width, 1), np.float32)
    return spaces.Box(-1, np.iinfo(np.int32).max, (height, width, 1), np.int32)


def frame_image(kind: str, frame: CameraFrame) -> np.ndarray:
    """One image of a camera frame in the observation's layout."""
    if kind == "rgb":
        return frame.rgb
    if kind == "depth":
        return frame.depth[:, :, None]
    return frame.segmentation[:, :, None]


class EnvCameras:
    """The per-robot cameras of an environment (``config.camera != "none"``).

    Args:
        config: The task config (camera size, field of view, rate, images).
    """

    def __init__(self, config: TaskConfig) -> None:
        self.mode = config.camera
        self.kinds = ("rgb", "depth", "segmentation") if self.mode == "all" else (self.mode,)
        self.keys = IMAGE_KEYS[self.mode]
        self.intrinsics = Intrinsics(config.camera_width, config.camera_height, config.camera_fov,
                                     0.05, FAR)
        self.every = config.control_hz // config.camera_hz if config.camera_hz else 1
        self.spaces = {key: image_space(kind, config.camera_width, config.camera_height)
                       for key, kind in zip(self.keys, self.kinds, strict=True)}
        self._cameras: list[RobotCamera] = []
        self._markers: MarkerVisuals | None = None
        self._last: list[dict[str, np.ndarray]] = []
        #: Each robot's last captured frame (RGB, depth, segmentation, pose), for renders
        #: and recordings.
        self.frames: list[CameraFrame] = []

    def space(self, vector: spaces.Space) -> spaces.Dict:
        """``Dict(vector, <image keys>)``."""
        return spaces.Dict({"vector": vector, **self.spaces})

    def reset(self, world: ZeroGWorld, robot_ids: list[int], mount: CameraMount,
              markers: MarkerVisuals | None) -> None:
        """New cameras on the episode's robots (``markers``: the loads' marker quads, or None)."""
        extra = markers.uid_to_world if markers is not None else {}
        self._cameras = [RobotCamera(world, wid, self.intrinsics, mount, 1.0, extra)
                         for wid in robot_ids]
        self._markers = markers
        self._last = []
        self.frames = []

    def images(self, step: int, alive: bool) -> list[dict[str, np.ndarray]]:
        """Every robot's images at control step ``step`` (rendered when due, else the last
        ones again; blank after a blow-up, ``alive`` False)."""
        if not alive:
            return [{k: np.zeros(s.shape, s.dtype) for k, s in self.spaces.items()}
                    for _ in self._cameras]
        if step % self.every == 0 or not self._last:
            if self._markers is not None:
                self._markers.sync()
            self._last = []
            self.frames = []
            for cam in self._cameras:
                frame = cam.capture()
                self.frames.append(frame)
                self._last.append({k: frame_image(kind, frame)
                                   for k, kind in zip(self.keys, self.kinds, strict=True)})
        return [{k: v.copy() for k, v in imgs.items()} for imgs in self._last]

    def __getstate__(self) -> dict[str, Any]:
        """Pickle the settings only (the cameras hold the running world)."""
        state = dict(self.__dict__)
        state.update(_cameras=[], _markers=None, _last=[], frames=[])
        return state


def start_sensors(config: TaskConfig, task: Task, world: ZeroGWorld,
                  cameras: EnvCameras | None) -> None:
    """At reset, after the task spawned its scene: the loads' markers (when a camera draws
    them or the task's load detector reads them), handed to the task, and the cameras.

    Raises:
        ImportError: Markers are needed and OpenCV (the ``vision`` extra) is missing.
    """
    markers = None
    wanted = (config.camera != "none" and config.camera_markers) or task.needs_markers()
    if task.load_ids and wanted:
        try:
            markers = scene_markers(world, task.load_ids)
        except ImportError as exc:
            raise ImportError(f"{exc} (the loads' markers; without OpenCV set "
                              "camera_markers=False)") from exc
    task.attach_markers(markers)
    if cameras is not None:
        mount = CameraMount.gripper(task.model.gripper_point, task.model.gripper_axis)
        cameras.reset(world, task.robot_ids, mount, markers)
