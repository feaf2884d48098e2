"""What an env's ``rgb_array`` frame shows: the task seen from outside the station.

:class:`SceneView` turns a task and its :class:`Frame` into a scene
(:func:`task_spec`, once per episode) and a state (:func:`task_state`, per frame) of
:mod:`cobot_envs.world.snapshot`, and draws them with the overview renderer
(:mod:`cobot_envs.world.overview`; its camera sees the module from starboard and
above with the near walls cut away, in a pybullet client of its own, so drawing never
changes a rollout). What a frame holds:

* every robot in its label colour with a tag (its index and, in ``unload``, its phase)
  and a trail of its positions at the frames drawn over the last :data:`TRAIL_SECONDS`
  (at least :data:`TRAIL_FRAMES` frames);
* the loads with their fiducial markers, every rack slot (faint squares), the hatch
  opening (orange), the cut walls' edges;
* robot goals (``task.goal_position``, navigation) as rings in the robot's colour; load
  targets (``task.target_position``: transport, placement; every job's ``slot``:
  unload) as gold squares; in approach and grasp the load itself, boxed in gold;
* a caption bar: the task, its phase (:func:`task_status`) and the simulated time;
* with a robot camera on (``config.camera``), a column on the right with the
  cameras of the first :data:`CAMERA_PANELS` robots, each load they see boxed from
  the camera's segmentation mask.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np

from cobot_envs.tasks.base import Frame, Task, TaskConfig
from cobot_envs.tasks.mission import PHASES
from cobot_envs.tasks.phases import HoldTimer
from cobot_envs.world import snapshot as sn

#: Seconds of simulated time a robot's trail covers, and the fewest frames it spans (in a
#: time lapse, frames are further apart than that).
TRAIL_SECONDS = 4.0
TRAIL_FRAMES = 6
#: Robots whose camera image is shown beside the overview.
CAMERA_PANELS = 2
#: The phase of a single-phase task (its name in :data:`cobot_envs.tasks.mission.PHASES`).
TASK_PHASE: dict[str, str] = {"navigation": "navigate", "approach": "approach",
                              "grasp": "grasp", "transport": "carry", "placement": "place"}


def scene_markers(task: Task, frame: Frame) -> list[sn.Marker]:
    """The goals and targets of ``task`` at ``frame`` (see the module doc)."""
    markers: list[sn.Marker] = []
    goals = getattr(task, "goal_position", None)
    if goals is not None:
        for i, p in enumerate(np.asarray(goals, dtype=float).reshape(-1, 3)):
            markers.append(sn.Marker(tuple(p), sn.palette(i), "ring"))
    targets: list[Any] = []
    if getattr(task, "target_position", None) is not None:
        targets.append(task.target_position)  # type: ignore[attr-defined]
    targets += [job.slot for job in getattr(task, "jobs", ())]
    if not targets and goals is None:  # approach, grasp: the load is the target
        targets = [s.position for s in frame.loads]
    markers += [sn.Marker(tuple(float(x) for x in np.asarray(p, dtype=float)), sn.TARGET_COLOUR,
                          "square", 0.25) for p in targets]
    return markers


def task_status(task: Task, frame: Frame) -> tuple[str, tuple[str, ...]]:
    """The caption (task, phase, progress) and each robot's label at ``frame``: in
    ``unload`` each robot's phase and the loads stowed; in a single-phase task its phase
    (:data:`TASK_PHASE`), the robots attached (grasp) and the terminal check's hold."""
    jobs = getattr(task, "jobs", None)
    if jobs:
        holder = list(getattr(task, "holder", [-1] * task.n))
        labels = tuple(f"{i} {PHASES[jobs[k].stage] if k >= 0 else 'parked'}"
                       for i, k in enumerate(holder))
        return (f"{task.name} | loads stowed {sum(bool(j.done) for j in jobs)}/{len(jobs)}",
                labels)
    parts = [task.name, f"phase: {TASK_PHASE.get(task.name, task.name)}"]
    attached = getattr(task, "attached", None)
    if attached is not None:
        parts.append(f"attached {int(np.sum(attached))}/{task.n}")
    hold = getattr(task, "hold", None)
    if isinstance(hold, HoldTimer) and hold.since >= 0:
        parts.append(f"holding {frame.time - hold.since:.1f}/{hold.seconds:.1f} s")
    return " | ".join(parts), tuple(str(i) for i in range(task.n))


def camera_spec(task: Task, config: TaskConfig, cameras: Any) -> sn.CameraSpec | None:
    """The robots' camera of an env (None without one)."""
    if cameras is None:
        return None
    from cobot_envs.world.camera import CameraMount, optical_frame

    mount = CameraMount.gripper(task.model.gripper_point, task.model.gripper_axis)
    r_bc = optical_frame(np.asarray(mount.axis), np.asarray(mount.up))
    k = cameras.intrinsics
    return sn.CameraSpec(k.width, k.height, float(k.fov), float(k.near), float(k.far),
                         mount.position, sn.quaternion_of(r_bc), tuple(cameras.kinds))


def task_spec(task: Task, world: Any, config: TaskConfig, cameras: Any = None) -> sn.SceneSpec:
    """The scene of the task's current episode (:func:`cobot_envs.world.snapshot.scene_spec`)."""
    return sn.scene_spec(task.name, world, list(task.robot_ids), list(task.load_ids),
                         np.asarray(task.model.gripper_point), camera_spec(task, config, cameras))


def detections(segmentation: np.ndarray, load_ids: list[int]) -> tuple[sn.Detection, ...]:
    """Boxes (pixel corners) of the loads seen in a camera's segmentation mask."""
    out = []
    for k, wid in enumerate(load_ids):
        rows, cols = np.nonzero(np.asarray(segmentation) == wid)
        if len(rows):
            out.append(sn.Detection((float(cols.min()), float(rows.min()), float(cols.max() + 1),
                                     float(rows.max() + 1)), f"load {k}"))
    return tuple(out)


def camera_panel(i: int, rgb: np.ndarray, seen: tuple[sn.Detection, ...]) -> sn.Panel:
    """The panel of robot ``i``'s camera image and its detections."""
    return sn.Panel(f"robot {i} camera", rgb, seen)


def camera_panels(task: Task, cameras: Any) -> tuple[sn.Panel, ...]:
    """The first :data:`CAMERA_PANELS` robots' last camera frames with their detections."""
    frames = getattr(cameras, "frames", None) or []
    return tuple(camera_panel(i, f.rgb, detections(f.segmentation, task.load_ids))
                 for i, f in enumerate(frames[:CAMERA_PANELS]))


def task_state(task: Task, frame: Frame, cameras: Any = None) -> sn.SceneState:
    """The :class:`~cobot_envs.world.snapshot.SceneState` of ``frame``: true poses of the
    robots then the loads, goals and targets, caption, labels and camera panels."""
    r = frame.robots
    pos = np.concatenate([np.asarray(r.position, float)]
                         + [np.asarray(s.position, float)[None] for s in frame.loads])
    quat = np.concatenate([np.asarray(r.quaternion, float)]
                          + [np.asarray(s.quaternion, float)[None] for s in frame.loads])
    caption, labels = task_status(task, frame)
    return sn.SceneState(float(frame.time), pos, quat, tuple(scene_markers(task, frame)), caption,
                         labels, camera_panels(task, cameras))


class SceneView:
    """Overview frames of one episode after another: the scene, the framing and the trails
    (see the module doc). ``invalidate()`` starts a new episode."""

    def __init__(self) -> None:
        from cobot_envs.world.overview import OverviewRenderer

        self.renderer = OverviewRenderer()
        self.spec: sn.SceneSpec | None = None
        self._focus: tuple[float, float] | None = None
        self._trail: deque[tuple[float, np.ndarray]] = deque()

    def invalidate(self) -> None:
        """Forget the episode (its scene, framing and trails)."""
        self.spec, self._focus = None, None
        self._trail.clear()

    def draw(self, spec: sn.SceneSpec, state: sn.SceneState, width: int, height: int) -> np.ndarray:
        """The frame of ``state``: the camera frames the bodies and markers of the first
        state drawn, widened to keep every body in view; each robot's trail holds its
        positions at the frames drawn over the last :data:`TRAIL_SECONDS`, and at least the
        last :data:`TRAIL_FRAMES` frames."""
        from cobot_envs.world.overview import focus_range

        now = focus_range(spec, state)
        if self._focus is None:
            self._focus = now
        x_range = (min(self._focus[0], now[0]), max(self._focus[1], now[1]))
        n = spec.n_robots
        self._trail.append((state.time, np.asarray(state.positions, float)[:n].copy()))
        while len(self._trail) > TRAIL_FRAMES and self._trail[0][0] < state.time - TRAIL_SECONDS - 1e-9:
            self._trail.popleft()
        points = np.stack([p for _, p in self._trail])  # (frames, n, 3)
        trails = [points[:, i] for i in range(n)]
        return self.renderer.render(spec, state, width, height, x_range, trails)

    def frame(self, task: Task, frame: Frame | None, world: Any, config: TaskConfig,
              cameras: Any = None) -> np.ndarray:
        """The env's ``rgb_array`` frame ((H, W, 3) uint8, ``config.render_width`` x
        ``render_height``) of the task at ``frame``."""
        if self.spec is None:
            self.spec = task_spec(task, world, config, cameras)
        if frame is None:  # nothing read yet: the empty station
            state = sn.SceneState(float(world.time), np.zeros((len(self.spec.bodies), 3)),
                                  np.tile([0.0, 0.0, 0.0, 1.0], (len(self.spec.bodies), 1)))
        else:
            state = task_state(task, frame, cameras)
        return self.draw(self.spec, state, config.render_width, config.render_height)

    def close(self) -> None:
        """Release the renderer's pybullet client."""
        self.renderer.close()
        self.invalidate()
