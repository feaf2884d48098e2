"""Unload: the whole mission, every phase chained, several loads to their storage slots."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cobot_envs.kernels import attitude_error, dist3, norm3
from cobot_envs.loads import CTB_PRESETS, random_ctb
from cobot_envs.tasks import cargo, terms
from cobot_envs.tasks.base import Frame, Outcome, Task, TaskConfig
from cobot_envs.tasks.cargo_kernels import (
    carried_rows,
    face_goal,
    unload_observation,
    wait_point,
)
from cobot_envs.tasks.terms import ObsLayout
from cobot_envs.tasks.transport import (
    CLEAR_LENGTH,
    LOAD_ROUTE_LATERAL_TOL,
    LOAD_ROUTE_MARGIN,
    yaw_quaternion,
)
from cobot_envs.validation import check_range
from cobot_envs.world.sim import ZeroGWorld

#: Robot phases (one-hot ``phase`` block), in mission order.
PHASES = ("parked", "approach", "grasp", "carry", "place", "retreat")
PARKED, APPROACH, GRASP, CARRY, PLACE, RETREAT = range(6)

#: Parking positions in the logistics module, by the end cap and out of the carriers' sweep.
PARKING = ((11.7, 0.45, 0.45), (11.7, -0.45, 0.45), (11.7, 0.45, -0.45), (11.7, -0.45, -0.45),
           (11.7, 0.0, 0.0), (10.5, 0.0, 0.65), (10.5, 0.0, -0.65), (9.5, 0.0, 0.65))

#: Half length of the hatch corridor (one robot or carried load inside at a time) and the
#: zone in which robots whose route crosses the hatch ask for it (m from the bulkhead).
CORRIDOR = CLEAR_LENGTH + 0.9
REQUEST_ZONE = CORRIDOR + 1.0
_UP = np.array([0.0, 0.0, 1.0])  # the facing frames' up hint


@dataclass(frozen=True)
class UnloadConfig(TaskConfig):
    """Unload settings (plus every :class:`TaskConfig` field).

    Attributes:
        n_loads: Loads in the logistics module's racks (1-3, never two facing each other).
        load_kind: CTB preset (mass properties randomised, unobserved).
        pipeline: Start the next load's approach once the previous carrier has left its
            pick-up point for the hatch (else when the previous load is stowed).
        d1: Approach standoff (m) before the final grasp move.
        waypoint_tolerance, waypoint_angle: Reaching an intermediate waypoint (m, rad).
        slot_tolerance, slot_angle, release_speed: Release conditions in the slot.
        clear_distance: A released load counts as stowed once its robot is this far (m).
        max_impulse: A contact above this impulse ends the mission (N s).
        seconds_per_load: ``max_seconds`` is this times ``n_loads`` (s).
    """

    n_robots: int = 4
    max_robots = 8
    control_hz: int = 30
    max_seconds: float = 0.0
    n_loads: int = 3
    load_kind: str = "ctb_1.0"
    pipeline: bool = True
    d1: float = 0.4
    waypoint_tolerance: float = 0.08
    waypoint_angle: float = math.radians(8.0)
    slot_tolerance: float = 0.03
    slot_angle: float = math.radians(5.0)
    release_speed: float = 0.015
    clear_distance: float = 0.2
    max_impulse: float = 2.0
    seconds_per_load: float = 150.0

    def __post_init__(self) -> None:
        if self.max_seconds == 0.0 and isinstance(self.n_loads, int) and \
                isinstance(self.seconds_per_load, (int, float)):
            object.__setattr__(self, "max_seconds",
                               float(self.seconds_per_load * max(1, self.n_loads)))
        super().__post_init__()

    def check(self) -> None:
        """Loads, kind and tolerances."""
        if not isinstance(self.n_loads, int) or isinstance(self.n_loads, bool):
            raise ValueError(f"UnloadConfig.n_loads must be an int, got {self.n_loads!r}")
        check_range("UnloadConfig.n_loads", self.n_loads, 1, 3)
        if self.load_kind not in CTB_PRESETS:
            raise ValueError(f"UnloadConfig.load_kind must be one of {sorted(CTB_PRESETS)}, "
                             f"got {self.load_kind!r}")
        for f in ("d1", "waypoint_tolerance", "waypoint_angle", "slot_tolerance", "slot_angle",
                  "release_speed", "clear_distance", "max_impulse", "seconds_per_load"):
            check_range(f"UnloadConfig.{f}", getattr(self, f), 1e-6, 1e4)


@dataclass
class LoadJob:
    """One load's mission state."""

    index: int
    robot: int
    pick: np.ndarray
    pick_quaternion: np.ndarray
    slot: np.ndarray
    slot_quaternion: np.ndarray
    plan: list[tuple[np.ndarray, np.ndarray]]
    plan_rotations: np.ndarray  # (len(plan), 3, 3): the plan attitudes as matrices
    stage: int = PARKED  # the phase of its robot while the job is active
    step: int = 0  # index into plan
    hold_since: float = -1.0
    attachment: int = -1
    retreat_goal: np.ndarray | None = None
    done: bool = False


class UnloadTask(Task):
    """Unload the logistics module: each load approached, grasped, carried, stowed.

    ``n_loads`` CTBs (default 3) sit in the logistics module's racks; ``n_robots``
    robots (default 4) start parked there. Load ``k`` goes to robot ``k mod
    n`` and to a storage slot of the station module (aft-most first). The
    phases are chained by the task and shown to the robot (``phase``):
    ``approach`` to D1 in front of the load's aisle face, ``grasp`` (the
    gripper closes within tolerances), ``carry`` along a planned route (out
    of the rack, turn so the robot leads, through the hatch, turn, in front
    of the slot), ``place`` (into the slot; the gripper opens when the load
    is there and still) and ``retreat`` (back off clear); then ``parked``.
    With ``pipeline`` the next approach starts once the previous carrier has
    left its pick-up point for the hatch. A robot whose route crosses the hatch waits for
    ``hatch_granted`` (one body in the corridor at a time).

    ## Action Space
    ``Box(-1, 1, (6,), float32)`` per robot (``rotor`` / ``wrench`` / ``setpoint`` / ``velocity``).

    ## Observation Space
    Own state blocks; ``phase`` (one-hot, :data:`PHASES`); ``goal_position``,
    ``goal_attitude`` (own goal pose in approach, grasp, retreat, parked);
    ``robot_waypoint`` (own route point: along the module axis, clear of the
    racks, and through the hatch when granted); the carried-load
    blocks of the assigned load (:data:`cobot_envs.tasks.cargo.CARRY_BLOCKS`);
    ``load_waypoint``, ``load_waypoint_attitude``, ``load_waypoint_final``
    (the load's next plan pose; final = the slot); ``hatch_granted``;
    ``neighbors``; ``time_left``.

    ## Rewards
    Progress towards the current goal (robot or load, 1 per metre), +1 per
    phase completed, +10 per load stowed (to every robot), minus energy,
    collision and contact-impulse penalties; +10 when all are stowed.

    ## Starting State
    Loads at rest in distinct logistics slots, never two facing each other,
    grasp face towards the aisle; robots at rest at parking poses.

    ## Episode End
    Success when every load is stowed and its robot clear. Failure on a
    contact impulse above ``max_impulse``. Truncated at ``max_seconds``
    (``seconds_per_load * n_loads``). ``info['loads_stowed']`` counts loads.

    ## Arguments
    :class:`UnloadConfig` fields, e.g. ``n_robots=4, n_loads=3, pipeline=False``.
    """

    name = "unload"
    config_class = UnloadConfig
    config: UnloadConfig

    def n_loads(self) -> int:
        """Configured loads."""
        return self.config.n_loads

    def observation_layout(self) -> ObsLayout:
        """Own state, phase, goals, load, plan, hatch, neighbours, time."""
        k = min(self.config.k_neighbors, self.n - 1)
        return ObsLayout(list(terms.OWN_STATE_BLOCKS) + [
            ("phase", len(PHASES), "one-hot robot phase: " + ", ".join(PHASES)),
            ("goal_position", 3, "own goal position minus own position, world (m)"),
            ("goal_attitude", 3, "rotation vector to own goal attitude, body frame"),
            ("robot_waypoint", 3, "own next route point (hatch-aware) minus position (m)"),
        ] + list(cargo.CARRY_BLOCKS) + [
            ("load_waypoint", 3, "load's next plan point (hatch-aware) minus load position"),
            ("load_waypoint_attitude", 3, "rotation vector load -> plan attitude, box frame"),
            ("load_waypoint_final", 1, "1 when the plan point is the storage slot"),
            ("hatch_granted", 1, "1 when this robot may use the hatch corridor"),
            ("neighbors", 7 * k, "k nearest robots: rel. position, rel. velocity, valid"),
            ("time_left", 1, "fraction of the episode time left")])

    # ---------------------------------------------------------------- reset
    def reset(self, world: ZeroGWorld, rng: np.random.Generator) -> None:
        """Loads in alternating-side logistics slots, robots parked."""
        c = self.config
        xs = sorted(rng.choice([9.0, 10.0, 11.0], size=c.n_loads, replace=False))
        side = 1.0 if rng.random() < 0.5 else -1.0
        station = sorted(self.station.slots_in("station"), key=lambda s: s.position[0])
        store_x = sorted({s.position[0] for s in station})
        self.specs, self.jobs = [], []
        for k, x in enumerate(xs):
            s_pick = side * (1 if k % 2 == 0 else -1)
            pick = np.array([x, 0.7 * s_pick, 0.0])
            q_pick = yaw_quaternion(0.0 if s_pick > 0 else math.pi)
            s_store = -s_pick
            slot = np.array([store_x[min(2 * k, len(store_x) - 1)], 0.7 * s_store, 0.0])
            q_slot = yaw_quaternion(0.0 if s_store > 0 else math.pi)
            spec = random_ctb(rng, c.load_kind)
            self.specs.append(spec)
            self.load_ids.append(world.add_load(spec, pick, q_pick))
            q_transit = yaw_quaternion(math.pi / 2)
            plan = [(np.array([x, 0.0, 0.0]), q_pick), (np.array([x, 0.0, 0.0]), q_transit),
                    (np.array([slot[0], 0.0, 0.0]), q_transit),
                    (np.array([slot[0], 0.0, 0.0]), q_slot),
                    (np.array([slot[0], slot[1] - np.sign(slot[1]) * 0.45, 0.0]), q_slot),
                    (slot, q_slot)]
            self.jobs.append(LoadJob(k, k % self.n, pick, q_pick, slot, q_slot, plan,
                                     terms.quat_to_matrices(np.array([q for _, q in plan]))))
        self.parking = []
        for i in range(self.n):
            self.parking.append(np.array(PARKING[i], dtype=float))
            self.robot_ids.append(world.add_robot(self.model, self.parking[-1],
                                                  yaw_quaternion(math.pi / 2)))
        self.hold = [(p.copy(), yaw_quaternion(math.pi / 2)) for p in self.parking]
        self._face_goals: dict[int, tuple[object, int, tuple[np.ndarray, np.ndarray]]] = {}
        self.face_normal = cargo.grasp_point(self.specs[0], "-y")[1]  # the same for every load
        self._face_points = [cargo.grasp_point(spec, "-y")[0] for spec in self.specs]
        self._sizes = [np.asarray(spec.size, dtype=float) for spec in self.specs]
        self._goal_memo: tuple[object, ...] | None = None
        h = self.station.config
        self._station_params = np.array([h.hatch_x, h.hatch_width, h.hatch_height,
                                         LOAD_ROUTE_MARGIN, CLEAR_LENGTH, LOAD_ROUTE_LATERAL_TOL,
                                         CORRIDOR, REQUEST_ZONE])
        self.rng = rng
        self.holder = np.full(self.n, -1)  # job index each robot works on (-1: none)
        self.hatch_owner = -1
        self.granted = np.ones(self.n, dtype=bool)
        self._start_job(0, 0.0)
        self._prev_goal = np.zeros(self.n)
        self._phase_bonus = np.zeros(self.n)

    def _start_job(self, k: int, t: float) -> None:
        job = self.jobs[k]
        if self.holder[job.robot] >= 0:
            return
        job.stage = APPROACH
        self.holder[job.robot] = k

    # --------------------------------------------------------------- goals
    def _face_normal(self, load: object) -> np.ndarray:
        """The outward normal of a load's grasp face, world frame."""
        rot = terms.quat_to_matrices(load.quaternion[None])[0]  # type: ignore[attr-defined]
        return rot @ self.face_normal  # type: ignore[no-any-return]

    def robot_goal(self, i: int, loads: list[object]) -> tuple[np.ndarray, np.ndarray]:
        """Goal pose of robot ``i``'s body frame in its current phase."""
        k = self.holder[i]
        if k < 0:
            return self.hold[i]
        job = self.jobs[k]
        if job.stage in (APPROACH, GRASP):
            # a pure function of the stage and the load's state: asked several times per
            # step, computed once per frame (the memo keeps the load object, so its
            # identity means this frame)
            memo = self._face_goals.get(k)
            if memo is None or memo[0] is not loads[k] or memo[1] != job.stage:
                d = self.config.d1 if job.stage == APPROACH else 0.0
                pose = np.empty(7)  # face centre + normal (d + radius), facing it
                load = loads[k]
                face_goal(load.position, load.quaternion,  # type: ignore[attr-defined]
                          self._face_points[k], self.face_normal, d + self.model.radius,
                          _UP, pose)
                memo = self._face_goals[k] = (loads[k], job.stage, (pose[:3], pose[3:]))
            return memo[2]  # type: ignore[no-any-return]
        if job.stage == RETREAT and job.retreat_goal is not None:
            return job.retreat_goal, self.hold[i][1]
        return self.hold[i]

    def robot_goals(self, frame: Frame) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`robot_goal` of every robot stacked (positions (n, 3), quaternions (n, 4))
        and each robot's phase index; kept while the frame, the robots' jobs and the
        jobs' phases are the same (the goals are a function of them)."""
        key = (frame, self.holder.tobytes(), [j.stage for j in self.jobs])
        memo = self._goal_memo
        if memo is not None and memo[0] is frame and memo[1] == key[1] and memo[2] == key[2]:
            return memo[3], memo[4], memo[5]  # type: ignore[return-value]
        n = self.n
        goal_p, goal_q, stage = np.empty((n, 3)), np.empty((n, 4)), np.zeros(n, dtype=np.int64)
        for i in range(n):
            goal_p[i], goal_q[i] = self.robot_goal(i, frame.loads)
            k = self.holder[i]
            if k >= 0:
                stage[i] = self.jobs[k].stage
        self._goal_memo = (*key, goal_p, goal_q, stage)
        return goal_p, goal_q, stage

    def load_goal(self, job: LoadJob, load_pos: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
        """The load's next plan pose (hatch-aware, waiting for the grant) and whether it is
        the slot."""
        pos, quat = job.plan[min(job.step, len(job.plan) - 1)]
        way = terms.route_waypoint(load_pos, pos, self.station, margin=LOAD_ROUTE_MARGIN,
                                   clear_length=CLEAR_LENGTH, lateral_tol=LOAD_ROUTE_LATERAL_TOL)
        if not self.granted[job.robot]:  # hold outside the corridor (in place: a new array)
            wait_point(np.asarray(load_pos, dtype=float), way,
                       float(self.station.config.hatch_x), CORRIDOR, REQUEST_ZONE)
        return way, quat, job.step >= len(job.plan) - 1

    def _update_hatch(self, frame: Frame) -> None:
        """Grant the corridor to one requesting robot at a time (lowest index first): a
        robot requests it when its current route (its load's plan point while carrying,
        else its goal) crosses the bulkhead or runs in the corridor, and what it moves is
        within the request zone."""
        hx = self.station.config.hatch_x
        goal_x = self.robot_goals(frame)[0][:, 0].tolist()
        robot_x = frame.robots.position[:, 0].tolist()
        requesting = []
        for i, k in enumerate(self.holder.tolist()):
            job = self.jobs[k] if k >= 0 else None
            if job is not None and job.attachment >= 0:
                x = float(frame.loads[k].position[0])
                target = job.plan[min(job.step, len(job.plan) - 1)][0][0]
            else:
                x, target = robot_x[i], goal_x[i]
            crosses = (target - hx) * (x - hx) < 0 or abs(x - hx) < CORRIDOR
            if crosses and abs(x - hx) < REQUEST_ZONE:
                requesting.append(i)
        if self.hatch_owner not in requesting:
            self.hatch_owner = requesting[0] if requesting else -1
        self.granted = np.ones(self.n, dtype=bool)
        for i in requesting:
            self.granted[i] = i == self.hatch_owner

    # ------------------------------------------------------------- observe
    def observe(self, frame: Frame) -> np.ndarray:
        """See the class docstring's Observation Space (one compiled pass:
        :func:`~cobot_envs.tasks.cargo_kernels.unload_observation`)."""
        m = frame.measured
        c = self.config
        n = self.n
        goal_p, goal_q, stage = self.robot_goals(frame)
        carry = np.zeros((n, 23))
        plan_p, plan_rot, final = np.zeros((n, 3)), np.zeros((n, 3, 3)), np.zeros(n)
        noise = (c.position_noise, c.attitude_noise, c.velocity_noise, c.rate_noise)
        noisy = any(noise)
        for i in range(n):
            k = self.holder[i]
            if k < 0:
                continue
            job, load = self.jobs[k], frame.loads[k]
            if noisy:  # the robot's estimate of the load, noise drawn robot after robot
                carry[i] = cargo.carried_observation(
                    _one(m, i), load, self.specs[k], np.array([job.attachment >= 0]), noise,
                    self.rng)[0]
            else:
                carried_rows(m.position[i:i + 1], load.position, load.quaternion,
                             load.linear_velocity, load.angular_velocity, self._sizes[k],
                             np.array([1.0 if job.attachment >= 0 else 0.0]), carry[i:i + 1])
            s = min(job.step, len(job.plan) - 1)
            plan_p[i], plan_rot[i] = job.plan[s][0], job.plan_rotations[s]
            final[i] = 1.0 if job.step >= len(job.plan) - 1 else 0.0
        wall_vec, wall_dist = m.walls(self.walls)
        dist = m.distances()
        out = np.zeros((n, self.layout.size))
        unload_observation(m.position, m.quaternion, m.rotation, m.velocity, m.angular_velocity,
                           wall_vec, wall_dist, m.cache["rel"], dist, stage, goal_p, goal_q,
                           carry, plan_p, plan_rot, final, self.granted, self._station_params,
                           min(c.k_neighbors, n - 1), max(0.0, 1.0 - frame.time / c.max_seconds),
                           out)
        return out

    # ------------------------------------------------------------ evaluate
    def evaluate(self, world: ZeroGWorld, frame: Frame) -> Outcome:
        """Advance every job's phase; score progress, stowage and contacts."""
        c = self.config
        costs = self.safety_costs(frame)
        r = frame.robots
        rewards = np.zeros(self.n)
        goal_dist = np.linalg.norm(self.robot_goals(frame)[0] - r.position, axis=1)
        for job in self.jobs:
            if job.done or job.stage == PARKED:
                continue
            rewards += self._advance(world, frame, job)
        for i in range(self.n):  # carriers: progress of the load towards its plan point
            k = self.holder[i]
            if k >= 0 and self.jobs[k].stage in (CARRY, PLACE):
                way, _, _ = self.load_goal(self.jobs[k], frame.loads[k].position)
                goal_dist[i] = float(np.linalg.norm(way - frame.loads[k].position))
        progress = self._prev_goal - goal_dist
        self._prev_goal = goal_dist
        rewards += np.minimum(np.maximum(progress, -0.1), 0.1) + self._phase_bonus
        self._phase_bonus[:] = 0.0
        self._schedule(frame)
        self._update_hatch(frame)
        stowed = sum(j.done for j in self.jobs)
        success = stowed == len(self.jobs)
        peak = max(self.safety.peak_impulse.values(), default=0.0)
        failure = "contact impulse above the limit" if peak > c.max_impulse else None
        rewards = rewards - c.energy_weight * frame.energy - costs["cost_collision"] \
            + (10.0 if success else 0.0)
        metrics = {"loads_stowed": float(stowed), "loads_total": float(len(self.jobs)),
                   "load_success_rate": stowed / len(self.jobs),
                   "phase_mean": sum(j.stage for j in self.jobs) / len(self.jobs)}
        return Outcome(rewards, costs, success, failure, metrics)

    def _advance(self, world: ZeroGWorld, frame: Frame, job: LoadJob) -> float:
        """Phase transitions of one job; returns the team reward it earns now."""
        c = self.config
        i = job.robot
        load = frame.loads[job.index]
        r = frame.robots
        if job.stage == APPROACH:
            goal, quat = self.robot_goal(i, frame.loads)
            err = dist3(goal, r.position[i])
            ang = attitude_error(r.quaternion[i], quat)
            if err < 0.03 and ang < math.radians(5) and norm3(r.velocity[i]) < 0.03:
                job.stage = GRASP
                self._phase_bonus[i] += 1.0
        elif job.stage == GRASP:
            p_box = self._face_points[job.index]
            _, dist, speed, angle = cargo.grasp_errors(_one(r, i), self.model, load,
                                                       p_box[None], self.face_normal[None], 0.0)
            if dist[0] < 0.02 and speed[0] < 0.05 and angle[0] < math.radians(10):
                job.attachment = world.attach(frame.robot_ids[i], self.load_ids[job.index],
                                              robot_point=self.model.gripper_point,
                                              load_point=p_box, max_gap=0.03)
                job.stage = CARRY
                self._phase_bonus[i] += 1.0
        elif job.stage in (CARRY, PLACE):
            pos, quat = job.plan[job.step]
            err = dist3(pos, load.position)
            ang = attitude_error(load.quaternion, quat)
            final = job.step == len(job.plan) - 1
            if not final and err < c.waypoint_tolerance and ang < c.waypoint_angle:
                job.step += 1
                if job.step == len(job.plan) - 1:
                    job.stage = PLACE
                self._phase_bonus[i] += 0.2
            elif final:
                still = norm3(load.linear_velocity) < c.release_speed and \
                    norm3(load.angular_velocity) < 2 * c.release_speed
                ok = err < c.slot_tolerance and ang < c.slot_angle and still
                job.hold_since = (-1.0 if not ok else
                                  (frame.time if job.hold_since < 0 else job.hold_since))
                if ok and frame.time - job.hold_since >= 0.5 - 1e-9:
                    world.detach(job.attachment)
                    job.attachment = -1
                    job.stage = RETREAT
                    n = self._face_normal(load)
                    job.retreat_goal = r.position[i] + n * 0.45
                    self.hold[i] = (job.retreat_goal.copy(), r.quaternion[i].copy())
                    self._phase_bonus[i] += 1.0
        elif job.stage == RETREAT:
            spec = self.specs[job.index]
            rot = terms.quat_to_matrices(load.quaternion[None])[0]
            local = (r.position[i] - load.position) @ rot
            gap = float(np.linalg.norm(np.maximum(np.abs(local) - np.asarray(spec.size) / 2,
                                                  0.0))) - self.model.radius
            if gap >= c.clear_distance:
                job.done = True
                job.stage = PARKED
                self.holder[i] = -1
                return 10.0
        return 0.0

    def _schedule(self, frame: Frame) -> None:
        """Start the next job when the pipeline allows."""
        for k, job in enumerate(self.jobs):
            if job.done or job.stage != PARKED:
                continue
            prev = self.jobs[k - 1] if k > 0 else None
            # pipelined: once the previous carrier has turned and left its pick-up point
            # towards the hatch, the aisle beyond it is free (loads are taken nearest first)
            ready = prev is None or prev.done or (
                self.config.pipeline and prev.stage in (CARRY, PLACE, RETREAT)
                and prev.step >= 2 and frame.loads[prev.index].position[0] < prev.pick[0] - 0.5)
            if ready:
                self._start_job(k, frame.time)
            break


def _one(r: terms.RobotArrays, i: int) -> terms.RobotArrays:
    """Robot ``i`` alone as a RobotArrays."""
    sl = slice(i, i + 1)
    return terms.RobotArrays(r.position[sl], r.quaternion[sl], r.rotation[sl], r.velocity[sl],
                             r.angular_velocity[sl])
