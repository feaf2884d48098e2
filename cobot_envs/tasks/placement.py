"""Placement: put the carried load into a rack slot gently, release it and back off clear."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cobot_envs.kernels import box_surface_distance
from cobot_envs.loads import CTB_PRESETS, random_ctb
from cobot_envs.tasks import terms
from cobot_envs.tasks.base import Frame, Outcome, Task, TaskConfig
from cobot_envs.tasks.cargo_kernels import load_errors
from cobot_envs.tasks.terms import ObsLayout
from cobot_envs.tasks.transport import carrier_layout, carrier_rows, spawn_carried, yaw_quaternion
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
    """

    n_robots: int = 2
    max_robots = 2
    max_seconds: float = 60.0
    load_kind: str = "ctb_1.0"
    start_distance_min: float = 0.3
    start_distance_max: float = 0.6
    slot_tolerance: float = 0.03
    slot_angle: float = math.radians(5.0)
    release_speed: float = 0.01
    release_rate: float = 0.02
    hold_seconds: float = 0.5
    stow_tolerance: float = 0.06
    clear_distance: float = 0.2
    max_impulse: float = 1.0
    success_bonus: float = 10.0
    failure_penalty: float = 5.0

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


#: carrier_observation's route parameters for the straight way to the slot (no hatch).
_STRAIGHT = np.zeros(7)


def box_distance(points: np.ndarray, box: object, spec: object) -> np.ndarray:
    """Distance from world points to the surface of a load's box (0 inside)."""
    p = np.ascontiguousarray(points, dtype=float).reshape(-1, 3)
    out = np.empty(p.shape[0])
    box_surface_distance(p, np.asarray(box.position, dtype=float),  # type: ignore[attr-defined]
                         np.asarray(box.quaternion, dtype=float),  # type: ignore[attr-defined]
                         np.asarray(spec.size, dtype=float) / 2, out)  # type: ignore[attr-defined]
    return out


class PlacementTask(Task):
    """Stow a carried load in a rack slot, release it and leave it undisturbed.

    1-2 robots hold a randomised CTB (fore and aft faces) a little off a
    storage slot of the station module's side racks. They must bring it to
    the slot pose gently; when the load is within ``slot_tolerance`` /
    ``slot_angle`` and nearly still for ``hold_seconds``, the grippers open
    (the release is automatic) and the robots must back off until every
    robot's bounding sphere is ``clear_distance`` from the box, without
    touching it, while the load stays within ``stow_tolerance`` of the slot.

    ## Action Space
    ``Box(-1, 1, (6,), float32)`` per robot (``rotor`` / ``wrench`` / ``setpoint`` / ``velocity``).

    ## Observation Space
    The ``transport`` blocks (own state, carried load with ``attached``,
    ``target_position``/``target_attitude`` of the slot, ``waypoint`` = the
    slot, ``neighbors``, ``time_left``) plus ``load_clearance`` (own bounding
    sphere to the box surface, m).

    ## Rewards
    Before the release: progress of the slot distance (1 per metre) and
    attitude (0.5 per radian), +2 at the release; after it: progress of the
    robots' clearance (1 per metre, until ``clear_distance``); minus energy,
    minus 10 per N s of contact impulse; terminal bonus / penalty.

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
    config: PlacementConfig

    def n_loads(self) -> int:
        """One load."""
        return 1

    def observation_layout(self) -> ObsLayout:
        """Transport blocks plus the clearance to the load."""
        return carrier_layout(min(self.config.k_neighbors, self.n - 1), "slot",
                              "the slot minus load position (no hatch on this route)",
                              clearance=True)

    def reset(self, world: ZeroGWorld, rng: np.random.Generator) -> None:
        """A carried CTB just off a random station slot."""
        c = self.config
        self.spec = random_ctb(rng, c.load_kind)
        slots = self.station.slots_in("station")
        slot = slots[int(rng.integers(len(slots)))]
        self.slot = slot
        self.target_position = np.asarray(slot.position, dtype=float)
        self.target_quaternion = np.asarray(slot.quaternion, dtype=float)
        self._target_rotation = terms.quat_to_matrices(self.target_quaternion[None])[0]
        inward = -np.sign(self.target_position[1])
        start = self.target_position + np.array([
            rng.uniform(-0.1, 0.1), inward * rng.uniform(c.start_distance_min,
                                                         c.start_distance_max),
            rng.uniform(-0.1, 0.1)])
        q0 = yaw_quaternion(rng.uniform(-0.08, 0.08))
        spawn_carried(self, world, start, q0)
        self.rng = rng
        self.hold_since = -1.0
        self.released_at = -1.0
        self._prev: tuple[float, float, np.ndarray] | None = None

    def _clearance(self, r: terms.RobotArrays, load: object) -> np.ndarray:
        """Each robot's bounding sphere to the load box surface (m), computed once per
        frame (evaluate and observe ask; the same arrays when the robots' estimates are
        exact)."""
        return r.cached("load_clearance",  # type: ignore[no-any-return]
                        lambda: box_distance(r.position, load, self.spec) - self.model.radius)

    def observe(self, frame: Frame) -> np.ndarray:
        """See the class docstring's Observation Space
        (:func:`~cobot_envs.tasks.transport.carrier_rows`)."""
        return carrier_rows(self, frame, _STRAIGHT, self._clearance(frame.measured,
                                                                    frame.loads[0]))

    def evaluate(self, world: ZeroGWorld, frame: Frame) -> Outcome:
        """Slot approach, release, retreat."""
        c = self.config
        costs = self.safety_costs(frame)
        load = frame.loads[0]
        errors = np.empty(5)  # distance, attitude error, speed, rate (straight route)
        load_errors(load.position, load.quaternion, load.linear_velocity, load.angular_velocity,
                    self.target_position, self.target_quaternion, _STRAIGHT, errors)
        dist, angle, speed, rate, _ = errors.tolist()
        clear = self._clearance(frame.robots, load)
        if self._prev is None:
            self._prev = (dist, angle, clear)
        released = self.released_at >= 0
        bonus = np.zeros(self.n)
        if not released:
            ok = dist < c.slot_tolerance and angle < c.slot_angle and \
                speed < c.release_speed and rate < c.release_rate
            if not ok:
                self.hold_since = -1.0
            elif self.hold_since < 0:
                self.hold_since = frame.time
            if ok and frame.time - self.hold_since >= c.hold_seconds - 1e-9:
                for att in self.attachments:
                    world.detach(att)
                self.attached[:] = False
                self.safety.exempt_group(range(self.n), exempt=False)
                self.released_at = frame.time
                bonus += 2.0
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
        success = released and failure is None and bool(np.all(clear >= c.clear_distance))
        if not released:
            shaped = np.full(self.n, (self._prev[0] - dist) + 0.5 * (self._prev[1] - angle))
        else:
            shaped = np.minimum(clear, c.clear_distance) - np.minimum(self._prev[2],
                                                                      c.clear_distance)
        rewards = shaped + bonus - 10.0 * step_impulse - c.energy_weight * frame.energy \
            + (c.success_bonus if success else 0.0) - (c.failure_penalty if failure else 0.0)
        self._prev = (dist, angle, clear)
        metrics = {"slot_distance": dist, "slot_angle": angle,
                   "released": float(self.released_at >= 0),
                   "release_time": float(self.released_at), "min_clearance": float(clear.min()),
                   "load_speed": speed}
        return Outcome(rewards, costs, success, failure, metrics)
