"""Grasp: from D2, attach to the load's grasp point within tolerances, without pushing it away."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from cobot_envs.tasks.base import Frame, Outcome, Task, TaskConfig
from cobot_envs.tasks.cargo import load_geometry, scenes
from cobot_envs.tasks.cargo.scenes import (
    check_floating_types,
    detector_layout,
    detector_rows,
    spawn_floating,
)
from cobot_envs.tasks.cargo.score_kernels import GraspWeights, grasp_scores
from cobot_envs.tasks.detectors import AbstractDetector, LoadDetector, make_detector
from cobot_envs.tasks.layout import ObsLayout
from cobot_envs.tasks.packs import pack_fields
from cobot_envs.tasks.phases import ATTACH_SLACK, GRASP_READY, Tolerance, terminal_reward, within
from cobot_envs.validation import check_positive, check_range
from cobot_envs.world.sim import ZeroGWorld


@dataclass(frozen=True)
class GraspConfig(TaskConfig):
    """Grasp settings (plus every :class:`TaskConfig` field).

    Attributes:
        load: The floating load (as in ``approach``); dict accepted.
        detector: Camera detector (as in ``approach``); dict accepted.
        d2: Start standoff D2 between gripper point and grasp point (m).
        start_error: Largest start offset from the D2 point (m).
        start_angle: Largest attitude error from facing the face at start (rad).
        attach_distance: The gripper closes when its point is this close to the grasp point (m).
        attach_speed: ... and the relative speed of the two points is below this (m/s).
        attach_angle: ... and the gripper axis is within this of the inward normal (rad).
        max_contact_impulse: A robot-load contact impulse above this before the
            grasp pushes the load away: failure (N s).
        reach: Failure when the gripper point gets farther than this from the grasp point (m).
        success_bonus, failure_penalty: Terminal rewards.
        attach_bonus: Reward when a robot attaches.
        impulse_weight: Penalty per N s of robot-load contact impulse.
    """

    max_robots = 2
    uses_load_detector = True
    max_seconds: float = 20.0
    load: scenes.FloatingLoad = field(default_factory=scenes.FloatingLoad)
    detector: load_geometry.DetectorConfig = field(default_factory=load_geometry.DetectorConfig)
    d2: float = 0.1
    start_error: float = 0.01
    start_angle: float = math.radians(3.0)
    attach_distance: float = GRASP_READY.distance
    attach_speed: float = GRASP_READY.speed
    attach_angle: float = GRASP_READY.angle
    max_contact_impulse: float = 0.3
    reach: float = 0.3
    success_bonus: float = 10.0
    failure_penalty: float = 5.0
    attach_bonus: float = 1.0
    impulse_weight: float = 10.0

    def check(self) -> None:
        """Positive tolerances, nested types."""
        check_floating_types(self)
        for f in ("attach_bonus", "impulse_weight"):
            check_range(f"GraspConfig.{f}", getattr(self, f), 0.0, 1e3)
        for f in ("d2", "start_error", "attach_distance", "attach_speed", "attach_angle",
                  "max_contact_impulse", "reach"):
            check_positive(f"GraspConfig.{f}", getattr(self, f))
        check_range("GraspConfig.start_angle", self.start_angle, 0.0, math.pi / 4)
        if self.start_error >= self.d2:
            raise ValueError(f"GraspConfig.start_error={self.start_error} must be below "
                             f"d2={self.d2}")

    def grasp_ready(self) -> Tolerance:
        """When the gripper closes: gripper-to-grasp distance, axis angle, relative speed."""
        return Tolerance(self.attach_distance, self.attach_angle, self.attach_speed)

    def weights(self) -> np.ndarray:
        """The reach and reward weights of the compiled score (a :class:`GraspWeights`
        pack, each field this config's field of the same name)."""
        return pack_fields(GraspWeights, self)


class GraspTask(Task):
    """Close the last D2 (0.1 m) and attach to a drifting, tumbling load.

    Same scene and observations as ``approach`` (the robots start at D2 in
    front of their grasp faces, with small errors), plus an ``attached``
    flag. The gripper closes by itself when the gripper point is within
    ``attach_distance`` of the grasp point, the relative speed below
    ``attach_speed`` and the gripper axis within ``attach_angle`` of the
    face's inward normal. Touching the load first is allowed, but a contact
    impulse above ``max_contact_impulse`` pushes the load away: failure.

    ## Rewards
    Progress of the gripper-to-grasp-point distance (1 per metre), ``attach_bonus``
    (1) when a robot attaches, minus energy and contact-impulse penalties
    (``impulse_weight``, 10 per N s);
    ``success_bonus`` / ``-failure_penalty`` at the end.

    ## Starting State
    Robots within ``start_error`` of their D2 points, within ``start_angle``
    of facing the face, moving with the load.

    ## Episode End
    Success when every robot is attached. Failure: a contact impulse above
    ``max_contact_impulse`` before the grasp, a robot-wall collision, or a
    gripper farther than ``reach`` from its grasp point. Truncated at
    ``max_seconds``.

    ## Arguments
    :class:`GraspConfig` fields.
    """

    name = "grasp"
    config_class = GraspConfig
    info_metrics = ("grasp_distance", "relative_speed", "gripper_angle", "attached",
                    "contact_impulse_before_grasp")
    config: GraspConfig

    def __init__(self, config: GraspConfig | None = None) -> None:
        super().__init__(config)
        #: Where the load observation comes from (``config.load_detector``).
        self.load_detector: LoadDetector = make_detector(self.config.load_detector, self.config)

    def n_loads(self) -> int:
        """One load."""
        return 1

    def observation_layout(self) -> ObsLayout:
        """Approach blocks plus the attachment flag."""
        return detector_layout(self.k, "target gripper-to-grasp-point distance (0: contact)",
                               attached=True)

    def reset(self, world: ZeroGWorld, rng: np.random.Generator) -> None:
        """Robots at D2 in front of their faces."""
        c = self.config
        self.scene = spawn_floating(self, world, rng, c.load,
                                    (c.d2 - c.start_error, c.d2 + c.start_error), c.start_error,
                                    c.start_angle)
        self.rng = rng
        self.detector = c.detector
        self.load_detector.reset(world, self.robot_ids, self.load_ids, self.model, rng)
        self.attached = np.zeros(self.n, dtype=bool)
        self.impulse_before = np.zeros(self.n)
        self._prev: np.ndarray | None = None
        self._ready = c.grasp_ready()
        self._weights = c.weights()

    def observe(self, frame: Frame) -> np.ndarray:
        """See the class docstring's Observation Space (one compiled pass:
        :func:`~cobot_envs.tasks.cargo.observation_kernels.detector_observation`)."""
        m, load = frame.measured, frame.loads[0]
        sc = self.scene
        if isinstance(self.load_detector, AbstractDetector):
            seen = self.load_detector.visible(m, load) | self.attached
            _, det = self.load_detector.rows(frame, sc.points_box, sc.normals_box, seen)
        else:
            seen, det = self.load_detector.rows(frame, sc.points_box, sc.normals_box)
            seen = seen | self.attached
        return detector_rows(self, frame, det, np.where(seen, 0.0, 10.0), 0.0, self.attached)

    def score_step(self, world: ZeroGWorld, frame: Frame) -> Outcome:
        """Attach when within tolerances; detect pushes."""
        c = self.config
        costs = self.safety_costs(frame)
        load = frame.loads[0]
        sc = self.scene
        _, dist, speed, angle = load_geometry.grasp_errors(frame.robots, self.model, load,
                                                   sc.points_box, sc.normals_box, 0.0)
        step_impulse = np.zeros(self.n)
        if frame.contacts:
            index = {wid: i for i, wid in enumerate(frame.robot_ids)}
            for ct in frame.contacts:
                if ct.kind == "robot-load" and ct.a in index:
                    step_impulse[index[ct.a]] += ct.impulse
            self.impulse_before += np.where(self.attached, 0.0, step_impulse)
        newly = np.zeros(self.n)
        for i in range(self.n):
            if not self.attached[i] and within(dist[i], angle[i], speed[i], 0.0, self._ready):
                world.attach(frame.robot_ids[i], self.load_ids[0],
                             robot_point=self.model.gripper_point,
                             load_point=sc.points_box[i],
                             max_gap=c.attach_distance + ATTACH_SLACK)
                self.attached[i] = True
                newly[i] = 1.0
        if self._prev is None:
            self._prev = dist
        rewards = np.empty(self.n)  # shaped, before the terminal bonus (the Rewards section)
        far, dist_max, speed_max, angle_max, share, pushed = grasp_scores(
            dist, speed, angle, self.attached, newly, step_impulse, self.impulse_before,
            self._prev, frame.energy, self._weights, rewards)
        success = bool(self.attached.all())
        failure = None
        if pushed > c.max_contact_impulse:
            failure = "pushed the load away"
        elif self.safety.collisions.get("robot-wall", 0):
            failure = "robot-wall collision"
        elif far:
            failure = "load out of reach"
        rewards = terminal_reward(rewards, success, failure, c.success_bonus, c.failure_penalty)
        self._prev = dist
        metrics = {"grasp_distance": dist_max, "relative_speed": speed_max,
                   "gripper_angle": angle_max, "attached": share,
                   "contact_impulse_before_grasp": pushed}
        return Outcome(rewards, costs, success, failure, metrics)
