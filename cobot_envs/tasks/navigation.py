"""Navigation: N robots fly from random starts to assigned goal poses in the pickup area."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cobot_envs.tasks import layout, routes, sampling
from cobot_envs.tasks.base import Frame, Outcome, Task, TaskConfig
from cobot_envs.tasks.layout import ObsLayout, course_block, tail_blocks
from cobot_envs.tasks.navigation_kernels import (
    NavigationObsAt,
    NavigationWeights,
    navigation_observation,
    navigation_scores,
)
from cobot_envs.tasks.packs import pack, pack_fields
from cobot_envs.validation import check_positive, check_range
from cobot_envs.world.sim import ZeroGWorld
from cobot_envs.world.station import Station

REGIONS = ("logistics", "station", "both")


@dataclass(frozen=True)
class NavigationConfig(TaskConfig):
    """Navigation settings (plus every :class:`TaskConfig` field).

    Attributes:
        region: Where starts and goals are drawn: ``logistics`` (the pickup area,
            both), ``station`` (the station module, both) or ``both`` (starts in the
            station module, goals in the pickup area: every robot crosses the hatch).
        spacing: Minimum distance between any two starts and any two goals (m).
        margin: Extra gap between a robot's bounding sphere and the walls at
            spawn and goal (m).
        max_attitude_angle: Start and goal attitudes are random rotations up to
            this angle (rad).
        goal_tolerance: Position tolerance at the goal (m).
        attitude_tolerance: Attitude tolerance at the goal (rad).
        speed_tolerance: Speed below which a robot counts as stopped (m/s).
        terminate_on_collision: End the episode (failure) at the first collision.
        finish_at_goal: Per-robot termination: a robot that reaches its goal (within the
            three tolerances) is done: it terminates on that step, leaves ``agents`` and
            is held at its goal pose by its own station-keeping tracker (still an obstacle
            to the others); the team succeeds when every robot has finished (default off:
            the robots finish together, when all are at their goals at once).
        success_bonus: Team reward when every robot is at its goal.
        goal_bonus: Per-robot reward for each step that robot is at its own goal
            (within the three tolerances): a per-robot success signal for RL
            (default 0: off); with ``finish_at_goal`` it is paid once, on arrival.
        collision_penalty: Penalty per collision onset of a robot.
        attitude_weight: Reward per radian of attitude-error progress (position
            progress earns 1 per metre).
        separation_weight: Weight of the separation hinge
            ``(1 - d / safe_separation)^2`` per robot and step.
        wall_weight: Weight of the wall hinge ``(1 - gap / (2 wall_clearance))^2`` per
            robot and step (``gap``: bounding sphere to the nearest wall).
        approach_weight: Weight of the approach shaping, ``approach_weight (h_prev - h)`` per
            robot and step with ``h = (1 - d / approach_distance)^2`` of the distance ``d`` to
            its nearest robot: a step towards it is charged, a step away pays the same back,
            holding a distance costs nothing (potential-based shaping, Ng, Harada and Russell
            1999: it changes when the consequence of an approach is felt, not which policy
            is best; default 0: off).
        approach_distance: Where the approach shaping starts (m, centre to centre).
        course_features: Add the block ``neighbor_course`` to the observation: per
            neighbour, closing speed and time and distance of the closest approach at
            constant velocities (:func:`~cobot_envs.tasks.layout.course_into`), a collision
            course made explicit for learned policies (default off: the observation as
            before).
        course_horizon: The latest closest approach those features look for (s).
    """

    n_robots: int = 4
    max_seconds: float = 40.0
    region: str = "logistics"
    spacing: float = 0.75
    margin: float = 0.15
    max_attitude_angle: float = math.pi / 2
    goal_tolerance: float = 0.1
    attitude_tolerance: float = math.radians(10.0)
    speed_tolerance: float = 0.05
    terminate_on_collision: bool = False
    finish_at_goal: bool = False
    success_bonus: float = 10.0
    goal_bonus: float = 0.0
    collision_penalty: float = 5.0
    attitude_weight: float = 0.2
    separation_weight: float = 0.1
    wall_weight: float = 0.1
    approach_weight: float = 0.0
    approach_distance: float = 1.0
    course_features: bool = False
    course_horizon: float = 4.0

    def check(self) -> None:
        """Region, tolerances and whether the region holds ``n_robots``."""
        if self.region not in REGIONS:
            raise ValueError(f"NavigationConfig.region must be one of {REGIONS}, "
                             f"got {self.region!r}")
        for f in ("goal_tolerance", "attitude_tolerance", "speed_tolerance"):
            check_positive(f"NavigationConfig.{f}", getattr(self, f))
        check_range("NavigationConfig.spacing", self.spacing, self.safe_separation, 5.0)
        check_range("NavigationConfig.margin", self.margin, 0.0, 0.5)
        check_range("NavigationConfig.separation_weight", self.separation_weight, 0.0, 1e3)
        check_range("NavigationConfig.wall_weight", self.wall_weight, 0.0, 1e3)
        check_range("NavigationConfig.approach_weight", self.approach_weight, 0.0, 1e3)
        check_range("NavigationConfig.approach_distance", self.approach_distance, 0.0, 5.0)
        check_range("NavigationConfig.course_horizon", self.course_horizon, 0.0, 60.0)
        if not isinstance(self.course_features, bool):
            raise ValueError("NavigationConfig.course_features must be a bool, got "
                             f"{self.course_features!r}")
        check_range("NavigationConfig.goal_bonus", self.goal_bonus, 0.0, 1e3)
        check_range("NavigationConfig.max_attitude_angle", self.max_attitude_angle, 0.0, math.pi)
        station = Station()
        for kind in ("start", "goal"):
            lo, hi = spawn_box(station, self.region, kind, 0.225 + self.margin)
            cap = sampling.grid_capacity(lo, hi, self.spacing)
            if self.n_robots > cap:
                raise ValueError(f"NavigationConfig.n_robots={self.n_robots} is more than the "
                                 f"{self.region!r} region holds at spacing {self.spacing} m "
                                 f"({cap})")

    def weights(self, radius: float) -> np.ndarray:
        """The constants of the compiled score (robots of bounding ``radius``), the pack
        of a :class:`NavigationWeights`: each field this config's field of the same name."""
        return pack_fields(NavigationWeights, self, radius=radius)


def spawn_box(station: Station, region: str, kind: str, inset: float
              ) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned box of the free space where starts / goals are drawn."""
    c = station.config
    half_bulkhead = c.wall_thickness / 2
    module = region if region != "both" else ("station" if kind == "start" else "logistics")
    if module == "logistics":
        x0, x1 = c.hatch_x + half_bulkhead, c.length
    else:
        x0, x1 = 0.0, c.hatch_x - half_bulkhead
    lo = np.array([x0 + inset, -c.half_width + inset, -c.half_width + inset])
    hi = np.array([x1 - inset, c.half_width - inset, c.half_width - inset])
    if module == "station":  # keep starts out of the hatch approach corridor
        hi[0] = min(hi[0], c.hatch_x - 1.2)
    return lo, hi


class NavigationTask(Task):
    """Fleet navigation to assigned goal poses with safe separation and wall clearance.

    N robots (default 4, up to 16) start at rest at random, well separated
    poses and must reach their own goal pose (position and attitude) in the
    pickup area (the logistics module) and stop there, keeping a safe
    separation (default 0.6 m centre to centre) from each other and a
    clearance to the walls. Collisions are counted (contact onsets).

    ## Rewards
    Per robot: ``progress`` of the goal distance (1 per metre) and of the
    attitude error (``attitude_weight``, 0.2 per radian), minus ``energy_weight`` per joule,
    minus ``collision_penalty`` per collision onset, minus a separation
    hinge ``separation_weight (1 - d / safe_separation)^2`` (``d``: distance to the
    nearest robot) and a wall hinge ``wall_weight (1 - gap / (2 wall_clearance))^2``; with
    ``approach_weight > 0`` (default 0), plus the approach shaping ``approach_weight (h_prev -
    h)``, ``h = (1 - d / approach_distance)^2`` (a step towards the nearest robot costs, a step
    away pays back); plus
    ``success_bonus`` to everyone when all robots are at their goals; with
    ``goal_bonus > 0`` (default 0), plus ``goal_bonus`` to each robot for every step
    it is at its own goal (the per-robot success signal used for MAPPO training; with
    ``finish_at_goal``, once: on the step it arrives and finishes).
    ``info['cost']`` counts collisions, separation and clearance violations.

    ## Starting State
    Robots at rest at random positions ``spacing`` apart in the start region,
    random attitudes within ``max_attitude_angle``; goals likewise.

    ## Episode End
    Terminated when every robot is within ``goal_tolerance``,
    ``attitude_tolerance`` and ``speed_tolerance`` of its goal (success) or,
    with ``terminate_on_collision``, at the first collision (failure). With
    ``finish_at_goal`` each robot terminates alone when it first meets the three
    tolerances and is then held there (per-robot termination; a vector env sees agents
    finish at different times); success when the last one has.
    Truncated at ``max_seconds`` or by the numerical guard.

    ## Arguments
    :class:`NavigationConfig` fields, e.g. ``n_robots=4, region='both',
    action_mode='setpoint', position_noise=0.005``.
    """

    name = "navigation"
    config_class = NavigationConfig
    info_metrics = ("distance_to_goal", "max_distance_to_goal", "attitude_error", "at_goal",
                    "time_to_goal")
    config: NavigationConfig

    def observation_layout(self) -> ObsLayout:
        """Own state, goal, route, neighbours, time (and, opted in, the collision course)."""
        course = [course_block(self.k)] if self.config.course_features and self.k > 0 else []
        return ObsLayout(list(layout.OWN_STATE_BLOCKS) + [
            ("goal_position", 3, "goal minus own position, world frame (m)"),
            ("goal_attitude", 3, "rotation vector from own to goal attitude, body frame (rad)"),
            ("waypoint", 3, "next route waypoint minus own position, world frame (m)"),
            ("goal_speed", 2, "own speed (m/s) and distance to goal (m)"),
        ] + tail_blocks(self.k) + course)

    def reset(self, world: ZeroGWorld, rng: np.random.Generator) -> None:
        """Random separated starts and goals, random attitudes, robots at rest."""
        c = self.config
        inset = self.model.radius + c.margin
        lo, hi = spawn_box(self.station, c.region, "start", inset)
        starts = sampling.sample_separated(rng, self.n, lo, hi, c.spacing)
        lo, hi = spawn_box(self.station, c.region, "goal", inset)
        self.goal_position = sampling.sample_separated(rng, self.n, lo, hi, c.spacing)
        self.goal_quaternion = np.array([sampling.random_quaternion(rng, c.max_attitude_angle)
                                         for _ in range(self.n)])
        for p in starts:
            q = sampling.random_quaternion(rng, c.max_attitude_angle)
            self.robot_ids.append(world.add_robot(self.model, p, q))
        self._weights = c.weights(self.model.radius)
        self._route = pack(routes.route_params(self.station))
        # last step's goal distance, attitude error and approach hinge (NaN: no step yet)
        self._prev = np.full((self.n, 3), np.nan)
        self.success_time = -1.0
        #: Robots done for good (``finish_at_goal``).
        self.finished = np.zeros(self.n, bool)

    def park_pose(self, i: int, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        """A finished robot is held at its assigned goal pose (it is within the tolerances)."""
        return self.goal_position[i].copy(), self.goal_quaternion[i].copy()

    def observe(self, frame: Frame) -> np.ndarray:
        """See the class docstring's Observation Space (one compiled pass:
        :func:`~cobot_envs.tasks.navigation_kernels.navigation_observation`)."""
        m = frame.measured
        wall_vec, wall_dist = m.walls(self.walls)
        rel, dist = m.pairs()
        out = np.zeros((self.n, self.layout.size))
        navigation_observation(
            m.position, m.quaternion, m.rotation, m.velocity, m.angular_velocity, wall_vec,
            wall_dist, rel, dist, self.goal_position, self.goal_quaternion, self._route, self.k,
            self.time_left(frame), self.config.course_horizon,
            self.layout.offsets(NavigationObsAt), out)
        return out

    def score_step(self, world: ZeroGWorld, frame: Frame) -> Outcome:
        """Progress rewards, safety penalties, team success (the Rewards section; one
        compiled pass: :func:`~cobot_envs.tasks.navigation_kernels.navigation_scores`)."""
        c = self.config
        r = frame.robots
        costs = self.safety_costs(frame)
        scores = np.empty((self.n, 4))
        success, sum_d, max_d, sum_a, count = navigation_scores(
            r.position, r.quaternion, r.velocity, r.walls(self.walls)[1], r.distances(),
            self.goal_position, self.goal_quaternion, self._prev, frame.energy,
            costs["cost_collision"], self._weights, scores)
        rewards = scores[:, 0]
        finished = None
        if c.finish_at_goal:
            self.finished |= scores[:, 3] > 0.5
            success = bool(self.finished.all())
            finished = self.finished.copy()
        if c.goal_bonus > 0:  # per-robot arrival signal (off by default: rewards unchanged)
            rewards = rewards + c.goal_bonus * scores[:, 3]
        if success:
            rewards = rewards + c.success_bonus
            self.success_time = frame.time
        failure = None
        if c.terminate_on_collision and self.safety.robot_collisions > 0:
            failure = "collision"
        metrics = {"distance_to_goal": sum_d / self.n, "max_distance_to_goal": max_d,
                   "attitude_error": sum_a / self.n, "at_goal": count / self.n,
                   "time_to_goal": float(self.success_time)}
        return Outcome(rewards, costs, success, failure, metrics, finished)
