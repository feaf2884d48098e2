"""Transport: 1-4 robots attached to a load of unknown mass properties bring it to a target pose."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cobot_envs.loads import CTB_PRESETS, random_ctb
from cobot_envs.tasks import cargo, terms
from cobot_envs.tasks.base import Frame, Outcome, Task, TaskConfig
from cobot_envs.tasks.cargo_kernels import carrier_observation, load_errors
from cobot_envs.tasks.terms import ObsLayout
from cobot_envs.validation import check_positive, check_range
from cobot_envs.world.sim import ZeroGWorld

ROUTES = ("auto", "hatch", "module")

#: Formation half length along the module axis used for the hatch corridor (m).
CLEAR_LENGTH = 0.85
#: A carried load's route: margin from the bulkhead and lateral tolerance
#: (:func:`cobot_envs.tasks.terms.route_waypoint`).
LOAD_ROUTE_MARGIN, LOAD_ROUTE_LATERAL_TOL = 1.3, 0.06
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
    hold_seconds: float = 0.5
    success_bonus: float = 10.0
    failure_penalty: float = 5.0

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

    @property
    def uses_hatch(self) -> bool:
        """Whether the route crosses the hatch."""
        return self.route == "hatch" or (self.route == "auto" and self.n_robots <= 2)


def yaw_quaternion(yaw: float) -> np.ndarray:
    """Rotation about world Z."""
    return np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])


def carrier_layout(k: int, target: str, waypoint: str, clearance: bool) -> ObsLayout:
    """The observation blocks of robots carrying one load (transport, placement): own
    state, the carried load, the target's position and attitude (``target``: what it
    is), the next ``waypoint``, then the clearance to the load when asked, ``k``
    neighbours and the time left."""
    return ObsLayout(list(terms.OWN_STATE_BLOCKS) + list(cargo.CARRY_BLOCKS) + [
        ("target_position", 3, f"{target} minus load position, world frame (m)"),
        ("target_attitude", 3, f"rotation vector from load to {target} attitude, box frame"),
        ("waypoint", 3, waypoint),
    ] + ([("load_clearance", 1, "own bounding sphere to the load box surface (m)")]
         if clearance else []) + [
        ("neighbors", 7 * k, "k nearest robots: rel. position, rel. velocity, valid"),
        ("time_left", 1, "fraction of the episode time left")])


def spawn_carried(task: Task, world: ZeroGWorld, position: np.ndarray,
                  quaternion: np.ndarray) -> None:
    """``task.spec`` at the given pose with the task's robots attached in formation
    (:func:`cobot_envs.tasks.cargo.attach_formation`); their pairs exempt from the
    separation check."""
    spec = task.spec  # type: ignore[attr-defined]
    task.load_ids.append(world.add_load(spec, position, quaternion))
    ids, task.attachments, task.points_box = cargo.attach_formation(  # type: ignore[attr-defined]
        world, task.model, task.load_ids[0], spec, position, quaternion,
        cargo.FORMATION_FACES[: task.n])
    task.robot_ids.extend(ids)
    task.safety.exempt_group(range(task.n))
    task.attached = np.ones(task.n, dtype=bool)  # type: ignore[attr-defined]


def carrier_rows(task: Task, frame: Frame, route: np.ndarray, clearance: np.ndarray
                 ) -> np.ndarray:
    """The observation of :func:`carrier_layout` (one compiled pass:
    :func:`~cobot_envs.tasks.cargo_kernels.carrier_observation`); ``route`` its route
    parameters, ``clearance`` each robot's (empty: no clearance block)."""
    m = frame.measured
    c = task.config
    noise = (c.position_noise, c.attitude_noise, c.velocity_noise, c.rate_noise)
    carry = cargo.carried_observation(m, frame.loads[0], task.spec,  # type: ignore[attr-defined]
                                      task.attached, noise, task.rng)  # type: ignore[attr-defined]
    wall_vec, wall_dist = m.walls(task.walls)
    dist = m.distances()
    out = np.zeros((task.n, task.layout.size))
    carrier_observation(m.position, m.velocity, m.rotation, m.angular_velocity, wall_vec,
                        wall_dist, m.cache["rel"], dist, carry,
                        task.target_position, task._target_rotation,  # type: ignore  # noqa: SLF001
                        route, clearance, min(c.k_neighbors, task.n - 1),
                        max(0.0, 1.0 - frame.time / c.max_seconds), out)
    return out


class TransportTask(Task):
    """Carry a load of unknown mass, inertia and CoM offset to a target pose.

    1-4 robots are rigidly attached to a randomised CTB (robots on its fore
    and aft faces, then top and bottom) and must bring its box centre to a
    target pose, through the hatch from the logistics module into the
    station module when the route asks, without touching any wall. The
    load's mass properties are never observed; its geometry is.

    ## Action Space
    ``Box(-1, 1, (6,), float32)`` per robot (``rotor`` / ``wrench`` / ``setpoint`` / ``velocity``;
    a setpoint moves the whole rigid assembly, so ``wrench`` is the natural mode).

    ## Observation Space
    Own state blocks; the carried-load blocks ``load_position, load_velocity,
    load_attitude, load_angular_velocity, load_size, grasp_offset, attached,
    attached_count`` (:data:`cobot_envs.tasks.cargo.CARRY_BLOCKS`);
    ``target_position`` (target minus load position, world),
    ``target_attitude`` (rotation vector load -> target, box frame),
    ``waypoint`` (next route point for the load centre minus its position),
    ``neighbors`` and ``time_left``.

    ## Rewards
    Progress of the route distance (load to waypoint plus waypoint to target,
    1 per metre) and of the attitude error (0.5 per radian), minus energy;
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
    config: TransportConfig

    def n_loads(self) -> int:
        """One load."""
        return 1

    def observation_layout(self) -> ObsLayout:
        """Own state, carried load, target, route, neighbours, time."""
        return carrier_layout(min(self.config.k_neighbors, self.n - 1), "target",
                              "next route waypoint minus load position, world frame (m)",
                              clearance=False)

    def reset(self, world: ZeroGWorld, rng: np.random.Generator) -> None:
        """A random CTB with the formation attached; a target across the hatch or module."""
        c = self.config
        self.spec = random_ctb(rng, c.load_kind)
        jitter = np.array([0.0, *rng.uniform(-0.1, 0.1, 2)])
        if c.uses_hatch:
            start = np.array([rng.uniform(9.8, 10.4), 0.0, 0.0]) + jitter
        else:
            start = np.array([rng.uniform(1.6, 2.4), 0.0, 0.0]) + jitter
        q0 = yaw_quaternion(rng.uniform(-0.08, 0.08))
        self.target_position = np.array([rng.uniform(4.5, 6.0), *rng.uniform(-0.15, 0.15, 2)])
        self.target_quaternion = yaw_quaternion(rng.uniform(-c.max_goal_yaw, c.max_goal_yaw))
        self._target_rotation = terms.quat_to_matrices(self.target_quaternion[None])[0]
        spawn_carried(self, world, start, q0)
        self.rng = rng
        self.hold_since = -1.0
        self._prev: tuple[float, float] | None = None
        h = self.station.config
        self._route_params = np.array([1.0, h.hatch_x, h.hatch_width, h.hatch_height,
                                       LOAD_ROUTE_MARGIN, CLEAR_LENGTH, LOAD_ROUTE_LATERAL_TOL])

    def observe(self, frame: Frame) -> np.ndarray:
        """See the class docstring's Observation Space (:func:`carrier_rows`)."""
        return carrier_rows(self, frame, self._route_params, _NO_CLEARANCE)

    def evaluate(self, world: ZeroGWorld, frame: Frame) -> Outcome:
        """Route progress, wall contacts, target reached."""
        c = self.config
        costs = self.safety_costs(frame)
        load = frame.loads[0]
        errors = np.empty(5)  # distance, attitude error, speed, rate, route length
        load_errors(load.position, load.quaternion, load.linear_velocity, load.angular_velocity,
                    self.target_position, self.target_quaternion, self._route_params, errors)
        dist, angle, speed, rate, route = errors.tolist()
        if self._prev is None:
            self._prev = (route, angle)
        ok = dist < c.goal_tolerance and angle < c.attitude_tolerance and \
            speed < c.speed_tolerance and rate < c.rate_tolerance
        if not ok:
            self.hold_since = -1.0
        elif self.hold_since < 0:
            self.hold_since = frame.time
        success = ok and frame.time - self.hold_since >= c.hold_seconds - 1e-9
        walls = self.safety.collisions.get("robot-wall", 0) + self.safety.collisions.get(
            "load-wall", 0)
        failure = "wall contact" if walls else None
        team = (self._prev[0] - route) + 0.5 * (self._prev[1] - angle)
        rewards = team - c.energy_weight * frame.energy \
            + (c.success_bonus if success else 0.0) - (c.failure_penalty if failure else 0.0)
        self._prev = (route, angle)
        metrics = {"load_distance_to_goal": dist, "load_attitude_error": angle,
                   "load_speed": speed, "route_distance": route,
                   "load_mass": float(self.spec.mass)}
        return Outcome(rewards, costs, success, failure, metrics)
