"""Placement: put the carried load into a rack slot gently, release it and back off clear."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cobot_envs import geometry
from cobot_envs.loads import CTB_PRESETS, random_ctb
from cobot_envs.robots.state import BodyState
from cobot_envs.tasks import frame_geometry
from cobot_envs.tasks.base import Frame, Outcome, Task, TaskConfig
from cobot_envs.tasks.cargo.load_kernels import load_errors
from cobot_envs.tasks.cargo.scenes import (
    box_distance,
    carrier_layout,
    carrier_rows,
    spawn_carried,
    yaw_quaternion,
)
from cobot_envs.tasks.layout import ObsLayout
from cobot_envs.tasks.phases import (
    HOLD_SECONDS,
    PLACED,
    HoldTimer,
    Tolerance,
    all_clear,
    terminal_reward,
    within,
)
from cobot_envs.tasks.routes import RouteParams
from cobot_envs.validation import check_positive, check_range
from cobot_envs.world.sim import ZeroGWorld


@dataclass(frozen=True)
class PlacementConfig(TaskConfig):
    """Placement settings (plus every :class:`TaskConfig` field).

    Attributes:
        load_kind: CTB preset (mass properties randomised, unobserved).
        start_distance_min, start_distance_max: Start offset of the load from its
            slot, towards the module axis (m).
        slot_tolerance, slot_angle: Pose tolerance that releases the load (m, rad).
        release_speed, release_rate: The load must be this still to release (m/s, rad/s).
        hold_seconds: The release conditions must hold this long (s).
        stow_tolerance: After release the load must stay this close to the slot (m).
        clear_distance: Robots end with their bounding sphere this far from the box (m).
        max_impulse: Largest impulse of one load-wall or robot-load contact (N s).
        success_bonus, failure_penalty: Terminal rewards.
        attitude_weight: Reward per radian of slot attitude-error progress (distance
            progress earns 1 per metre).
        release_bonus: Reward to every robot at the release.
        impulse_weight: Penalty per N s of load-wall and robot-load contact impulse.
    """

    n_robots: int = 2
    max_robots = 2
    max_seconds: float = 60.0
    load_kind: str = "ctb_1.0"
    start_distance_min: float = 0.3
    start_distance_max: float = 0.6
    slot_tolerance: float = PLACED.distance
    slot_angle: float = PLACED.angle
    release_speed: float = PLACED.speed
    release_rate: float = PLACED.rate
    hold_seconds: float = HOLD_SECONDS
    stow_tolerance: float = 0.06
    clear_distance: float = 0.2
    max_impulse: float = 1.0
    success_bonus: float = 10.0
    failure_penalty: float = 5.0
    attitude_weight: float = 0.5
    release_bonus: float = 2.0
    impulse_weight: float = 10.0

    def check(self) -> None:
        """Ranges of the placement fields."""
        if self.load_kind not in CTB_PRESETS:
            raise ValueError(f"PlacementConfig.load_kind must be one of {sorted(CTB_PRESETS)}, "
                             f"got {self.load_kind!r}")
        check_range("PlacementConfig.start_distance_min", self.start_distance_min, 0.0, 0.6)
        check_range("PlacementConfig.start_distance_max", self.start_distance_max,
                    self.start_distance_min, 0.6)
        for f in ("slot_tolerance", "slot_angle", "release_speed", "release_rate",
                  "stow_tolerance", "clear_distance", "max_impulse"):
            check_positive(f"PlacementConfig.{f}", getattr(self, f))
        check_range("PlacementConfig.hold_seconds", self.hold_seconds, 0.0, 60.0)
        for f in ("attitude_weight", "release_bonus", "impulse_weight"):
            check_range(f"PlacementConfig.{f}", getattr(self, f), 0.0, 1e3)

    def placed(self) -> Tolerance:
        """The release check: slot distance, attitude error, load speed and rate."""
        return Tolerance(self.slot_tolerance, self.slot_angle, self.release_speed,
                         self.release_rate)


_NO_ROUTE = np.zeros(len(RouteParams._fields))  # the straight way to the slot: no route


class PlacementTask(Task):
    """Stow a carried load in a rack slot, release it and leave it undisturbed.

    1-2 robots hold a randomised CTB (fore and aft faces) a little off a
    storage slot of the station module's side racks. They must bring it to
    the slot pose gently; when the load is within ``slot_tolerance`` /
    ``slot_angle`` and nearly still for ``hold_seconds``, the grippers open
    (the release is automatic) and the robots must back off until every
    robot's bounding sphere is ``clear_distance`` from the box, without
    touching it, while the load stays within ``stow_tolerance`` of the slot.

    ## Rewards
    Before the release: progress of the slot distance (1 per metre) and
    attitude (``attitude_weight``, 0.5 per radian), ``release_bonus`` (2) at the
    release; after it: progress of the robots' clearance (1 per metre, until
    ``clear_distance``); minus energy, minus ``impulse_weight`` (10) per N s of
    contact impulse; terminal bonus / penalty.

    ## Starting State
    Load at rest 0.3-0.6 m off a random station slot towards the axis, small
    attitude error, robots attached.

    ## Episode End
    Success: released, robots clear, load still in the slot. Failure: a
    contact above ``max_impulse``, any robot-wall contact, any robot-load
    contact after the release, or the load leaving ``stow_tolerance``
    after it. Truncated at ``max_seconds``.

    ## Arguments
    :class:`PlacementConfig` fields.
    """

    name = "placement"
    config_class = PlacementConfig
    info_metrics = ("slot_distance", "slot_angle", "released", "release_time", "min_clearance",
                    "load_speed")
    config: PlacementConfig

    def n_loads(self) -> int:
        """One load."""
        return 1

    def observation_layout(self) -> ObsLayout:
        """Transport blocks plus the clearance to the load."""
        return carrier_layout(self.k, "slot",
                              "the slot minus load position (no hatch on this route)",
                              clearance=True)

    def reset(self, world: ZeroGWorld, rng: np.random.Generator) -> None:
        """A carried CTB just off a random station slot."""
        c = self.config
        spec = random_ctb(rng, c.load_kind)
        slots = self.station.slots_in("station")
        slot = slots[int(rng.integers(len(slots)))]
        self.slot = slot
        self.target_position = np.asarray(slot.position, dtype=float)
        self.target_quaternion = np.asarray(slot.quaternion, dtype=float)
        self._target_rotation = geometry.quat_to_matrices(self.target_quaternion[None])[0]
        inward = -np.sign(self.target_position[1])
        start = self.target_position + np.array([
            rng.uniform(-0.1, 0.1), inward * rng.uniform(c.start_distance_min,
                                                         c.start_distance_max),
            rng.uniform(-0.1, 0.1)])
        q0 = yaw_quaternion(rng.uniform(-0.08, 0.08))
        self.scene = spawn_carried(self, world, spec, start, q0)
        self.rng = rng
        self.hold = HoldTimer(c.hold_seconds)
        self.released_at = -1.0
        self._prev: tuple[float, float, np.ndarray] | None = None
        self._placed = c.placed()
        self._clear_memo = frame_geometry.FrameMemo()

    def _clearance(self, r: frame_geometry.RobotArrays, load: BodyState) -> np.ndarray:
        """Each robot's bounding sphere to the load box surface (m), computed once per
        frame (score_step and observe ask; the same arrays when the robots' estimates are
        exact)."""
        return self._clear_memo.get(  # type: ignore[no-any-return]
            r, lambda: box_distance(r.position, load, self.scene.spec) - self.model.radius)

    def observe(self, frame: Frame) -> np.ndarray:
        """See the class docstring's Observation Space
        (:func:`~cobot_envs.tasks.cargo.scenes.carrier_rows`)."""
        return carrier_rows(self, frame, self.scene, self.rng, self.target_position,
                            self._target_rotation, False, _NO_ROUTE,
                            self._clearance(frame.measured, frame.loads[0]))

    def score_step(self, world: ZeroGWorld, frame: Frame) -> Outcome:
        """Slot approach, release, retreat."""
        c = self.config
        costs = self.safety_costs(frame)
        load = frame.loads[0]
        dist, angle, speed, rate, _ = load_errors(
            load.position, load.quaternion, load.linear_velocity, load.angular_velocity,
            self.target_position, self.target_quaternion, False, _NO_ROUTE)
        clear = self._clearance(frame.robots, load)
        if self._prev is None:
            self._prev = (dist, angle, clear)
        released = self.released_at >= 0
        bonus = np.zeros(self.n)
        if not released:
            if self.hold.update(within(dist, angle, speed, rate, self._placed), frame.time):
                self.scene.release(world)
                self.safety.exempt_group(range(self.n), exempt=False)
                self.released_at = frame.time
                bonus += c.release_bonus
        step_impulse = sum(ct.impulse for ct in frame.contacts if ct.kind in
                           ("load-wall", "robot-load"))
        peak = max(self.safety.peak_impulse.get("load-wall", 0.0),
                   self.safety.peak_impulse.get("robot-load", 0.0))
        failure = None
        if peak > c.max_impulse:
            failure = "contact impulse above the limit"
        elif self.safety.collisions.get("robot-wall", 0):
            failure = "robot-wall collision"
        elif released and self.safety.collisions.get("robot-load", 0):
            failure = "bumped the released load"
        elif released and dist > c.stow_tolerance:
            failure = "load left the slot"
        success = released and failure is None and all_clear(clear, c.clear_distance)
        if not released:
            shaped = np.full(self.n, (self._prev[0] - dist)
                             + c.attitude_weight * (self._prev[1] - angle))
        else:
            shaped = np.minimum(clear, c.clear_distance) - np.minimum(self._prev[2],
                                                                      c.clear_distance)
        rewards = terminal_reward(
            shaped + bonus - c.impulse_weight * step_impulse - c.energy_weight * frame.energy,
            success, failure, c.success_bonus, c.failure_penalty)
        self._prev = (dist, angle, clear)
        metrics = {"slot_distance": dist, "slot_angle": angle,
                   "released": float(self.released_at >= 0),
                   "release_time": float(self.released_at), "min_clearance": float(clear.min()),
                   "load_speed": speed}
        return Outcome(rewards, costs, success, failure, metrics)
