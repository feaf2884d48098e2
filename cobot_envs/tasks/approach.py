"""Approach: robots track a drifting, slowly tumbling load and close in to D2 (section 5)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from cobot_envs.loads import random_ctb
from cobot_envs.robots.state import BodyState
from cobot_envs.tasks import cargo, terms
from cobot_envs.tasks.base import Frame, Outcome, Task, TaskConfig
from cobot_envs.tasks.cargo_kernels import approach_scores, detector_observation
from cobot_envs.tasks.terms import ObsLayout
from cobot_envs.validation import check_positive, check_range
from cobot_envs.world.sim import ZeroGWorld


@dataclass(frozen=True)
class ApproachConfig(TaskConfig):
    """Approach settings (plus every :class:`TaskConfig` field).

    Attributes:
        load: The floating load (CTB kind, drift speed, tumble rate); a dict of
            :class:`cargo.FloatingLoad` fields is accepted by ``parallel_env``.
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
        precision_weight: Weight of a potential-based term sharp near the D2 point,
            ``w (exp(-e / precision_scale) - exp(-e_prev / precision_scale))`` (it
            adds up to about ``w`` over an approach, most of it in the last
            ``precision_scale`` metres); 0 = off.
        precision_scale: Length scale of that term (m).
        view_reward: Reward per step with the load in view (a survival bonus: set it
            to 0 when it competes with finishing the approach).
    """

    max_robots = 2
    max_seconds: float = 60.0
    load: cargo.FloatingLoad = field(default_factory=cargo.FloatingLoad)
    detector: cargo.DetectorConfig = field(default_factory=cargo.DetectorConfig)
    start_distance_min: float = 0.9
    start_distance_max: float = 1.5
    start_lateral: float = 0.2
    start_angle: float = math.radians(15.0)
    d2: float = 0.1
    success_tolerance: float = 0.03
    success_speed: float = 0.03
    success_angle: float = math.radians(10.0)
    hold_seconds: float = 0.5
    lost_seconds: float = 5.0
    success_bonus: float = 10.0
    failure_penalty: float = 5.0
    precision_weight: float = 0.0
    precision_scale: float = 0.05
    view_reward: float = 0.01

    def check(self) -> None:
        """Ranges of the approach fields."""
        check_types(self)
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


def check_types(config: TaskConfig) -> None:
    """The nested ``load`` / ``detector`` fields have the right types."""
    name = type(config).__name__
    for f, cls in (("load", cargo.FloatingLoad), ("detector", cargo.DetectorConfig)):
        if not isinstance(getattr(config, f), cls):
            raise ValueError(f"{name}.{f} must be a {cls.__name__} (or a dict of its fields), "
                             f"got {getattr(config, f)!r}")


def spawn_load_with_robots(task: Task, world: ZeroGWorld, rng: np.random.Generator,
                           load: cargo.FloatingLoad, distance: tuple[float, float], lateral: float,
                           angle: float) -> None:
    """Shared reset of approach and grasp: a drifting, tumbling CTB in the station module,
    robot ``i`` in front of face ``+x`` / ``-x`` at the given gripper-to-grasp distance."""
    task.spec = random_ctb(rng, load.kind)  # type: ignore[attr-defined]
    q_load = terms.random_quaternion(rng, math.radians(15.0))
    pos = np.array([rng.uniform(3.5, 4.5), rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1)])
    drift = terms.unit(rng.normal(size=3) * np.array([1.0, 0.3, 0.3])) * load.drift_speed
    tumble = terms.unit(rng.normal(size=3)) * rng.uniform(0.0, load.tumble_rate)
    task.load_ids.append(world.add_load(task.spec, pos, q_load, drift, tumble))
    faces = ["+x", "-x"][: task.n]
    pts = [cargo.grasp_point(task.spec, f) for f in faces]
    task.points_box = np.array([p for p, _ in pts])  # type: ignore[attr-defined]
    task.normals_box = np.array([n for _, n in pts])  # type: ignore[attr-defined]
    rot_l = terms.quat_to_matrices(q_load[None])[0]
    for p_box, n_box in pts:
        n = rot_l @ n_box
        side = terms.unit(terms.cross(n, rng.normal(size=3)))
        grip = pos + rot_l @ p_box + n * rng.uniform(*distance) + side * rng.uniform(0, lateral)
        rot = cargo.facing_rotation(n)
        q = terms.quat_mul(cargo.matrix_quaternion(rot), terms.random_quaternion(rng, angle))[0]
        centre = grip - terms.quat_to_matrices(q[None])[0] @ task.model.gripper_point
        task.robot_ids.append(world.add_robot(task.model, centre, q, drift))


def detector_layout(k: int, standoff: str, attached: bool) -> ObsLayout:
    """The observation blocks of robots seeing a load through the detector (approach,
    grasp): own state, the detector's, the time unseen, the ``standoff`` target (what it
    is), the attached flag when asked, ``k`` neighbours and the time left."""
    return ObsLayout(list(terms.OWN_STATE_BLOCKS) + list(cargo.LOAD_BLOCKS) + [
        ("unseen_time", 1, "seconds since the load was last seen (capped at 10)"),
        ("standoff", 1, standoff),
    ] + ([("attached", 1, "1 once this robot's gripper holds the load")] if attached else [])
        + [("neighbors", 7 * k, "k nearest robots: rel. position, rel. velocity, valid"),
           ("time_left", 1, "fraction of the episode time left")])


def detector_rows(task: Task, frame: Frame, det: np.ndarray, unseen: np.ndarray,
                  standoff: float, attached: np.ndarray) -> np.ndarray:
    """The approach / grasp observation of ``task`` from its detector rows ``det``
    (:func:`~cobot_envs.tasks.cargo_kernels.detector_observation`; ``attached`` empty
    for the approach layout)."""
    m = frame.measured
    c = task.config
    wall_vec, wall_dist = m.walls(task.walls)
    dist = m.distances()
    out = np.zeros((task.n, task.layout.size))
    detector_observation(m.position, m.velocity, m.rotation, m.angular_velocity, wall_vec,
                         wall_dist, m.cache["rel"], dist, det, unseen, float(standoff),
                         attached, min(c.k_neighbors, task.n - 1),
                         max(0.0, 1.0 - frame.time / c.max_seconds), out)
    return out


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

    ## Action Space
    ``Box(-1, 1, (6,), float32)`` per robot (``rotor`` / ``wrench`` / ``setpoint`` / ``velocity``).

    ## Observation Space
    Own state (``position, velocity, attitude, angular_velocity, wall``), the
    detector blocks ``detected, load_position, load_attitude, load_velocity,
    load_angular_velocity, grasp_point, grasp_normal`` (body frame, see
    :data:`cobot_envs.tasks.cargo.LOAD_BLOCKS`), ``unseen_time`` (s since the
    load was last seen, capped at 10), ``standoff`` (the target D2),
    ``neighbors`` and ``time_left``.

    ## Rewards
    Progress of the distance to the D2 point (1 per metre) and of the
    gripper-axis angle (0.2 per radian), ``view_reward`` (0.01) per step with
    the load in view, minus energy and collision penalties; ``success_bonus`` at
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
    config: ApproachConfig

    def n_loads(self) -> int:
        """One load."""
        return 1

    def observation_layout(self) -> ObsLayout:
        """Own state, detector, neighbours, time."""
        return detector_layout(min(self.config.k_neighbors, self.n - 1),
                               "target gripper-to-grasp-point distance D2 (m)", attached=False)

    def reset(self, world: ZeroGWorld, rng: np.random.Generator) -> None:
        """A drifting, tumbling load; robots in front of their faces."""
        c = self.config
        spawn_load_with_robots(self, world, rng, c.load, (c.start_distance_min,
                                                          c.start_distance_max),
                               c.start_lateral, c.start_angle)
        self.rng = rng
        self.detector = c.detector
        self.last_seen = np.zeros(self.n)
        self.hold_since = -1.0
        self._prev: tuple[np.ndarray, np.ndarray] | None = None
        self._score_params = np.array([c.success_tolerance, c.success_speed, c.success_angle,
                                       c.view_reward, c.energy_weight, c.precision_weight,
                                       c.precision_scale], dtype=float)

    def _seen(self, r: terms.RobotArrays, load: BodyState) -> np.ndarray:
        """Which robots see the load (cached per frame: evaluate and observe ask)."""
        return r.cached("load_seen",  # type: ignore[no-any-return]
                        lambda: cargo.visible(r, self.model, load.position, self.detector))

    def observe(self, frame: Frame) -> np.ndarray:
        """See the class docstring's Observation Space (one compiled pass:
        :func:`~cobot_envs.tasks.cargo_kernels.detector_observation`)."""
        m, load = frame.measured, frame.loads[0]
        seen = self._seen(m, load)
        self.last_seen[seen] = frame.time
        det = cargo.load_observation(m, self.model, load, self.points_box, self.normals_box, seen,
                                     self.detector, self.rng)
        return detector_rows(self, frame, det, np.minimum(frame.time - self.last_seen, 10.0),
                             self.config.d2, _NO_FLAGS)

    def evaluate(self, world: ZeroGWorld, frame: Frame) -> Outcome:
        """Approach progress, visibility, contacts, success / failure."""
        c = self.config
        costs = self.safety_costs(frame)
        load = frame.loads[0]
        err, _, speed, angle = cargo.grasp_errors(frame.robots, self.model, load, self.points_box,
                                                  self.normals_box, c.d2)
        seen = self._seen(frame.robots, load)
        if self._prev is None:
            self._prev = (err, angle)
        rewards = np.empty(self.n)  # shaped, before the terminal bonus (the Rewards section)
        ok, err_max, speed_max, angle_max, in_view = approach_scores(
            err, speed, angle, seen, self._prev[0], self._prev[1], frame.energy,
            costs["cost_collision"], self._score_params, rewards)
        if not ok:
            self.hold_since = -1.0
        elif self.hold_since < 0:
            self.hold_since = frame.time
        success = ok and frame.time - self.hold_since >= c.hold_seconds - 1e-9
        failure = None
        if self.safety.collisions.get("robot-load", 0):
            failure = "robot-load contact"
        elif self.safety.collisions.get("robot-wall", 0):
            failure = "robot-wall collision"
        elif np.any(frame.time - self.last_seen > c.lost_seconds):
            failure = "load lost"
        rewards = rewards + (c.success_bonus if success else 0.0) \
            - (c.failure_penalty if failure else 0.0)
        self._prev = (err, angle)
        metrics = {"standoff_error": err_max, "relative_speed": speed_max,
                   "gripper_angle": angle_max, "in_view": in_view}
        return Outcome(rewards, costs, success, failure, metrics)
