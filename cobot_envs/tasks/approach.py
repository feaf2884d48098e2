"""Approach: robots track a drifting, slowly tumbling load and close in to D2 (section 5)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from cobot_envs.robots.state import BodyState
from cobot_envs.tasks import frame_geometry
from cobot_envs.tasks.base import Frame, Outcome, Task, TaskConfig
from cobot_envs.tasks.cargo import load_geometry, scenes
from cobot_envs.tasks.cargo.scenes import (
    check_floating_types,
    detector_layout,
    detector_rows,
    spawn_floating,
)
from cobot_envs.tasks.cargo.score_kernels import ApproachWeights, approach_scores
from cobot_envs.tasks.detectors import AbstractDetector, LoadDetector, make_detector
from cobot_envs.tasks.layout import ObsLayout
from cobot_envs.tasks.packs import pack_fields
from cobot_envs.tasks.phases import HOLD_SECONDS, REACHED, HoldTimer, terminal_reward
from cobot_envs.validation import check_positive, check_range
from cobot_envs.world.sim import ZeroGWorld


@dataclass(frozen=True)
class ApproachConfig(TaskConfig):
    """Approach settings (plus every :class:`TaskConfig` field).

    Attributes:
        load: The floating load (CTB kind, drift speed, tumble rate); a dict of
            :class:`scenes.FloatingLoad` fields is accepted by ``parallel_env``.
        detector: Camera detector (range, field of view, noise); dict accepted.
        start_distance_min, start_distance_max: Gripper-to-grasp-point distance at start (m).
        start_lateral: Largest lateral offset of the start from the face normal (m).
        start_angle: Largest attitude error from facing the load at start (rad).
        d2: Target standoff D2 between gripper point and grasp point (m).
        success_tolerance: Gripper point within this of the D2 point (m).
        success_speed: Relative speed of gripper and grasp points below this (m/s).
        success_angle: Gripper axis within this of the face's inward normal (rad).
        hold_seconds: The success conditions must hold this long (s).
        lost_seconds: Failure when the load is unseen this long (s).
        success_bonus, failure_penalty: Terminal rewards.
        angle_weight: Reward per radian of gripper-axis angle progress (distance progress
            earns 1 per metre).
        collision_penalty: Penalty per collision onset of a robot.
        precision_weight: Weight of a potential-based term sharp near the D2 point,
            ``w (exp(-e / precision_scale) - exp(-e_prev / precision_scale))`` (it
            adds up to about ``w`` over an approach, most of it in the last
            ``precision_scale`` metres); 0 = off.
        precision_scale: Length scale of that term (m).
        view_reward: Reward per step with the load in view (a survival bonus: set it
            to 0 when it competes with finishing the approach).
    """

    max_robots = 2
    uses_load_detector = True
    max_seconds: float = 60.0
    load: scenes.FloatingLoad = field(default_factory=scenes.FloatingLoad)
    detector: load_geometry.DetectorConfig = field(default_factory=load_geometry.DetectorConfig)
    start_distance_min: float = 0.9
    start_distance_max: float = 1.5
    start_lateral: float = 0.2
    start_angle: float = math.radians(15.0)
    d2: float = 0.1
    success_tolerance: float = REACHED.distance
    success_speed: float = REACHED.speed
    success_angle: float = math.radians(10.0)
    hold_seconds: float = HOLD_SECONDS
    lost_seconds: float = 5.0
    success_bonus: float = 10.0
    failure_penalty: float = 5.0
    angle_weight: float = 0.2
    collision_penalty: float = 1.0
    precision_weight: float = 0.0
    precision_scale: float = 0.05
    view_reward: float = 0.01

    def check(self) -> None:
        """Ranges of the approach fields."""
        check_floating_types(self)
        for f in ("angle_weight", "collision_penalty"):
            check_range(f"ApproachConfig.{f}", getattr(self, f), 0.0, 1e3)
        check_range("ApproachConfig.precision_weight", self.precision_weight, 0.0, 1e3)
        check_positive("ApproachConfig.precision_scale", self.precision_scale)
        check_range("ApproachConfig.view_reward", self.view_reward, 0.0, 10.0)
        check_range("ApproachConfig.start_distance_min", self.start_distance_min, 0.0, 3.0)
        check_range("ApproachConfig.start_distance_max", self.start_distance_max,
                    self.start_distance_min, 3.0)
        check_range("ApproachConfig.start_lateral", self.start_lateral, 0.0, 0.5)
        check_range("ApproachConfig.start_angle", self.start_angle, 0.0, math.pi / 2)
        for f in ("d2", "success_tolerance", "success_speed", "success_angle", "lost_seconds"):
            check_positive(f"ApproachConfig.{f}", getattr(self, f))
        check_range("ApproachConfig.hold_seconds", self.hold_seconds, 0.0, 60.0)

    def weights(self) -> np.ndarray:
        """The success tolerance (D2 distance, gripper angle, relative speed) and the
        reward weights of the compiled score (the pack of an :class:`ApproachWeights`, each
        field this config's field of the same name)."""
        return pack_fields(ApproachWeights, self)




_NO_FLAGS = np.zeros(0, dtype=np.bool_)  # detector_observation without the attached block


class ApproachTask(Task):
    """Track a free-floating, drifting, slowly tumbling load and approach it to D2.

    A CTB drifts at ``drift_speed`` (the paper's 0.03 m/s) and tumbles at up
    to ``tumble_rate`` in the station module. Robot ``i`` must bring its
    gripper point to D2 (0.1 m) in front of its grasp point (centre of face
    ``+x`` / ``-x`` of the box), facing the face, matching the load's motion,
    while keeping the load in its camera's field of view (the
    visual-servoing constraint). The load is observed through a detector
    with noise, range and field of view; outside it the load blocks read 0.

    ## Rewards
    Progress of the distance to the D2 point (1 per metre) and of the
    gripper-axis angle (``angle_weight``, 0.2 per radian), ``view_reward`` (0.01)
    per step with the load in view, minus energy and ``collision_penalty`` (1 per
    collision onset); ``success_bonus`` at
    success, ``-failure_penalty`` at failure; optionally a potential term
    sharp near D2 (``precision_weight``, ``precision_scale``).

    ## Starting State
    Load at a random pose near the module centre with random mass and CoM;
    robots 0.9-1.5 m from their grasp points, roughly facing them, moving
    with the load.

    ## Episode End
    Success: every robot within ``success_tolerance`` / ``success_speed`` /
    ``success_angle`` of its D2 point with the load in view for
    ``hold_seconds``. Failure: any robot-load contact, a robot-wall
    collision, or the load unseen for ``lost_seconds``. Truncated at
    ``max_seconds``.

    ## Arguments
    :class:`ApproachConfig` fields.
    """

    name = "approach"
    config_class = ApproachConfig
    info_metrics = ("standoff_error", "relative_speed", "gripper_angle", "in_view")
    config: ApproachConfig

    def __init__(self, config: ApproachConfig | None = None) -> None:
        super().__init__(config)
        #: Where the load observation comes from (``config.load_detector``).
        self.load_detector: LoadDetector = make_detector(self.config.load_detector, self.config)

    def n_loads(self) -> int:
        """One load."""
        return 1

    def observation_layout(self) -> ObsLayout:
        """Own state, detector, neighbours, time."""
        return detector_layout(self.k, "target gripper-to-grasp-point distance D2 (m)",
                               attached=False)

    def reset(self, world: ZeroGWorld, rng: np.random.Generator) -> None:
        """A drifting, tumbling load; robots in front of their faces."""
        c = self.config
        self.scene = spawn_floating(self, world, rng, c.load,
                                    (c.start_distance_min, c.start_distance_max),
                                    c.start_lateral, c.start_angle)
        self.rng = rng
        self.detector = c.detector
        self.load_detector.reset(world, self.robot_ids, self.load_ids, self.model, rng)
        self.last_seen = np.zeros(self.n)
        self.hold = HoldTimer(c.hold_seconds)
        self._prev: tuple[np.ndarray, np.ndarray] | None = None
        self._weights = c.weights()
        self._seen_memo = frame_geometry.FrameMemo()

    def _seen(self, r: frame_geometry.RobotArrays, load: BodyState) -> np.ndarray:
        """Which robots see the load (once per frame: score_step and observe ask)."""
        return self._seen_memo.get(  # type: ignore[no-any-return]
            r, lambda: load_geometry.visible(r, self.model, load.position, self.detector))

    def observe(self, frame: Frame) -> np.ndarray:
        """See the class docstring's Observation Space (one compiled pass:
        :func:`~cobot_envs.tasks.cargo.observation_kernels.detector_observation`)."""
        m, load = frame.measured, frame.loads[0]
        sc = self.scene
        if isinstance(self.load_detector, AbstractDetector):
            seen, det = self.load_detector.rows(frame, sc.points_box, sc.normals_box,
                                                self._seen(m, load))
        else:
            seen, det = self.load_detector.rows(frame, sc.points_box, sc.normals_box)
        self.last_seen[seen] = frame.time
        return detector_rows(self, frame, det, np.minimum(frame.time - self.last_seen, 10.0),
                             self.config.d2, _NO_FLAGS)

    def score_step(self, world: ZeroGWorld, frame: Frame) -> Outcome:
        """Approach progress, visibility, contacts, success / failure."""
        c = self.config
        costs = self.safety_costs(frame)
        load = frame.loads[0]
        err, _, speed, angle = load_geometry.grasp_errors(frame.robots, self.model, load,
                                                  self.scene.points_box, self.scene.normals_box,
                                                  c.d2)
        seen = self._seen(frame.robots, load)
        if self._prev is None:
            self._prev = (err, angle)
        rewards = np.empty(self.n)  # shaped, before the terminal bonus (the Rewards section)
        ok, err_max, speed_max, angle_max, in_view = approach_scores(
            err, speed, angle, seen, self._prev[0], self._prev[1], frame.energy,
            costs["cost_collision"], self._weights, rewards)
        success = self.hold.update(ok, frame.time)
        failure = None
        if self.safety.collisions.get("robot-load", 0):
            failure = "robot-load contact"
        elif self.safety.collisions.get("robot-wall", 0):
            failure = "robot-wall collision"
        elif np.any(frame.time - self.last_seen > c.lost_seconds):
            failure = "load lost"
        rewards = terminal_reward(rewards, success, failure, c.success_bonus, c.failure_penalty)
        self._prev = (err, angle)
        metrics = {"standoff_error": err_max, "relative_speed": speed_max,
                   "gripper_angle": angle_max, "in_view": in_view}
        return Outcome(rewards, costs, success, failure, metrics)
