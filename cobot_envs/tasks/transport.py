"""Transport: 1-4 robots attached to a load of unknown mass properties bring it to a target pose."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cobot_envs import geometry
from cobot_envs.loads import CTB_PRESETS, random_ctb
from cobot_envs.tasks.base import Frame, Outcome, Task, TaskConfig
from cobot_envs.tasks.cargo.load_kernels import load_errors
from cobot_envs.tasks.cargo.scenes import carrier_layout, carrier_rows, spawn_carried, yaw_quaternion
from cobot_envs.tasks.layout import ObsLayout
from cobot_envs.tasks.packs import pack
from cobot_envs.tasks.phases import HOLD_SECONDS, HoldTimer, Tolerance, terminal_reward, within
from cobot_envs.tasks.routes import load_route
from cobot_envs.validation import check_positive, check_range
from cobot_envs.world.sim import ZeroGWorld

ROUTES = ("auto", "hatch", "module")
_NO_CLEARANCE = np.zeros(0)  # carrier_observation without the clearance block


@dataclass(frozen=True)
class TransportConfig(TaskConfig):
    """Transport settings (plus every :class:`TaskConfig` field).

    Attributes:
        load_kind: CTB preset; mass, CoM offset and inertia are randomised around
            it (``random_ctb``) and not observed.
        route: ``hatch``: from the logistics module through the hatch to the station
            module; ``module``: within the station module; ``auto``: ``hatch`` when
            the formation fits the hatch (1-2 robots), else ``module``.
        goal_tolerance, attitude_tolerance: Target pose tolerances (m, rad).
        speed_tolerance, rate_tolerance: The load must be nearly at rest (m/s, rad/s).
        max_goal_yaw: Target attitude: a random rotation about Z up to this (rad).
        hold_seconds: The target conditions must hold this long (s).
        success_bonus, failure_penalty: Terminal rewards.
        attitude_weight: Reward per radian of load attitude-error progress (route progress
            earns 1 per metre).
    """

    n_robots: int = 2
    max_robots = 4
    max_seconds: float = 120.0
    load_kind: str = "ctb_1.0"
    route: str = "auto"
    goal_tolerance: float = 0.1
    attitude_tolerance: float = math.radians(10.0)
    speed_tolerance: float = 0.05
    rate_tolerance: float = 0.05
    max_goal_yaw: float = math.radians(10.0)
    hold_seconds: float = HOLD_SECONDS
    success_bonus: float = 10.0
    failure_penalty: float = 5.0
    attitude_weight: float = 0.5

    def check(self) -> None:
        """Load kind, route and tolerances."""
        if self.load_kind not in CTB_PRESETS:
            raise ValueError(f"TransportConfig.load_kind must be one of {sorted(CTB_PRESETS)}, "
                             f"got {self.load_kind!r}")
        if self.route not in ROUTES:
            raise ValueError(f"TransportConfig.route must be one of {ROUTES}, got {self.route!r}")
        if self.route == "hatch" and self.n_robots > 2:
            raise ValueError(f"TransportConfig.n_robots={self.n_robots}: a formation of more than "
                             "2 robots does not fit the hatch (route='hatch' allows 1-2)")
        for f in ("goal_tolerance", "attitude_tolerance", "speed_tolerance", "rate_tolerance"):
            check_positive(f"TransportConfig.{f}", getattr(self, f))
        check_range("TransportConfig.max_goal_yaw", self.max_goal_yaw, 0.0, math.pi)
        check_range("TransportConfig.hold_seconds", self.hold_seconds, 0.0, 60.0)
        check_range("TransportConfig.attitude_weight", self.attitude_weight, 0.0, 1e3)

    def at_target(self) -> Tolerance:
        """The load's target check: distance, attitude error, speed, rate."""
        return Tolerance(self.goal_tolerance, self.attitude_tolerance, self.speed_tolerance,
                         self.rate_tolerance)

    @property
    def uses_hatch(self) -> bool:
        """Whether the route crosses the hatch."""
        return self.route == "hatch" or (self.route == "auto" and self.n_robots <= 2)


class TransportTask(Task):
    """Carry a load of unknown mass, inertia and CoM offset to a target pose.

    1-4 robots are rigidly attached to a randomised CTB (robots on its fore
    and aft faces, then top and bottom) and must bring its box centre to a
    target pose, through the hatch from the logistics module into the
    station module when the route asks, without touching any wall. The
    load's mass properties are never observed; its geometry is.

    ## Action Space
    The scripted policies use ``wrench`` (each robot its share of one load wrench). Each robot's
    tracker in ``setpoint`` / ``velocity`` mode knows only its own mass, so it moves the heavier
    assembly with softer gains. The learned policies act in ``velocity`` mode at 10 Hz
    (``control_hz=10, tracker_hz=10``); their training and results are in docs/rl_results.md.

    ## Rewards
    Progress of the route distance (load to waypoint plus waypoint to target,
    1 per metre) and of the attitude error (``attitude_weight``, 0.5 per radian),
    minus energy;
    ``success_bonus`` / ``-failure_penalty`` at the end.

    ## Starting State
    Load at rest at a random pose near the start (logistics module for the
    hatch route), robots attached.

    ## Episode End
    Success: the load within ``goal_tolerance`` / ``attitude_tolerance`` and
    nearly at rest for ``hold_seconds``. Failure: any robot-wall or load-wall
    contact. Truncated at ``max_seconds``.

    ## Arguments
    :class:`TransportConfig` fields, e.g. ``n_robots=2, load_kind='ctb_2.0'``.
    """

    name = "transport"
    config_class = TransportConfig
    info_metrics = ("load_distance_to_goal", "load_attitude_error", "load_speed", "route_distance",
                    "load_mass")
    config: TransportConfig

    def n_loads(self) -> int:
        """One load."""
        return 1

    def observation_layout(self) -> ObsLayout:
        """Own state, carried load, target, route, neighbours, time."""
        return carrier_layout(self.k, "target",
                              "next route waypoint minus load position, world frame (m)",
                              clearance=False)

    def reset(self, world: ZeroGWorld, rng: np.random.Generator) -> None:
        """A random CTB with the formation attached; a target across the hatch or module."""
        c = self.config
        spec = random_ctb(rng, c.load_kind)
        jitter = np.array([0.0, *rng.uniform(-0.1, 0.1, 2)])
        if c.uses_hatch:
            start = np.array([rng.uniform(9.8, 10.4), 0.0, 0.0]) + jitter
        else:
            start = np.array([rng.uniform(1.6, 2.4), 0.0, 0.0]) + jitter
        q0 = yaw_quaternion(rng.uniform(-0.08, 0.08))
        self.target_position = np.array([rng.uniform(4.5, 6.0), *rng.uniform(-0.15, 0.15, 2)])
        self.target_quaternion = yaw_quaternion(rng.uniform(-c.max_goal_yaw, c.max_goal_yaw))
        self._target_rotation = geometry.quat_to_matrices(self.target_quaternion[None])[0]
        self.scene = spawn_carried(self, world, spec, start, q0)
        self.rng = rng
        self.hold = HoldTimer(c.hold_seconds)
        self._prev: tuple[float, float] | None = None
        self._route = pack(load_route(self.station))
        self._at_target = c.at_target()

    def observe(self, frame: Frame) -> np.ndarray:
        """See the class docstring's Observation Space
        (:func:`~cobot_envs.tasks.cargo.scenes.carrier_rows`)."""
        return carrier_rows(self, frame, self.scene, self.rng, self.target_position,
                            self._target_rotation, True, self._route, _NO_CLEARANCE)

    def score_step(self, world: ZeroGWorld, frame: Frame) -> Outcome:
        """Route progress, wall contacts, target reached."""
        c = self.config
        costs = self.safety_costs(frame)
        load = frame.loads[0]
        dist, angle, speed, rate, route = load_errors(
            load.position, load.quaternion, load.linear_velocity, load.angular_velocity,
            self.target_position, self.target_quaternion, True, self._route)
        if self._prev is None:
            self._prev = (route, angle)
        success = self.hold.update(within(dist, angle, speed, rate, self._at_target), frame.time)
        walls = self.safety.collisions.get("robot-wall", 0) + self.safety.collisions.get(
            "load-wall", 0)
        failure = "wall contact" if walls else None
        team = (self._prev[0] - route) + c.attitude_weight * (self._prev[1] - angle)
        rewards = terminal_reward(team - c.energy_weight * frame.energy, success, failure,
                                  c.success_bonus, c.failure_penalty)
        self._prev = (route, angle)
        metrics = {"load_distance_to_goal": dist, "load_attitude_error": angle,
                   "load_speed": speed, "route_distance": route,
                   "load_mass": float(self.scene.spec.mass)}
        return Outcome(rewards, costs, success, failure, metrics)
