"""Unload: the whole mission, every phase chained, several loads to their storage slots."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cobot_envs import geometry
from cobot_envs.geometry import attitude_error, dist3, norm3
from cobot_envs.geometry.linalg import matvec
from cobot_envs.loads import CTB_PRESETS, random_ctb
from cobot_envs.robots.state import BodyState
from cobot_envs.tasks import layout, mission, phases, routes
from cobot_envs.tasks.base import Frame, Outcome, Task, TaskConfig
from cobot_envs.tasks.cargo import load_geometry
from cobot_envs.tasks.cargo.observation_kernels import HatchRules, UnloadObsAt, unload_observation, wait_point
from cobot_envs.tasks.cargo.scenes import box_distance, yaw_quaternion
from cobot_envs.tasks.detectors import LoadEstimator, make_estimator
from cobot_envs.tasks.layout import ObsLayout, tail_blocks
from cobot_envs.tasks.packs import pack
from cobot_envs.validation import check_range
from cobot_envs.world.sim import ZeroGWorld


@dataclass(frozen=True)
class UnloadConfig(TaskConfig):
    """Unload settings (plus every :class:`TaskConfig` field).

    Attributes:
        n_loads: Loads in the logistics module's racks (1-3, never two facing each other).
        load_kind: CTB preset (mass properties randomised, unobserved).
        pick_error: Largest offset of a load from its rack slot (m, :func:`mission.pick_offset`);
            the robots' plan keeps the nominal slot (their prior, with a load detector).
        pipeline: Start the next load's approach once the previous carrier has left its
            pick-up point for the hatch (else when the previous load is stowed).
        d1: Approach standoff (m) before the final grasp move.
        approach_tolerance, approach_angle, approach_speed: The robot has reached its D1
            pose (m, rad, m/s; the defaults of :data:`cobot_envs.tasks.phases.REACHED`).
        attach_distance, attach_speed, attach_angle: The gripper closes (as in ``grasp``,
            :data:`cobot_envs.tasks.phases.GRASP_READY`).
        waypoint_tolerance, waypoint_angle: Reaching an intermediate waypoint (m, rad).
        slot_tolerance, slot_angle, release_speed, release_rate: Release conditions in the
            slot (m, rad, m/s, rad/s; as in ``placement``, a little less still).
        hold_seconds: The release conditions must hold this long (s).
        clear_distance: A released load counts as stowed once its robot is this far (m).
        max_impulse: A contact above this impulse ends the mission (N s).
        seconds_per_load: ``max_seconds`` is this times ``n_loads`` (s).
        progress_clip: Each step's goal progress reward is clipped to +-this (m).
        phase_bonus: Reward for each phase completed.
        waypoint_bonus: Reward for each intermediate plan waypoint reached.
        stow_bonus: Team reward per load stowed.
        collision_penalty: Penalty per collision onset of a robot.
        success_bonus, failure_penalty: Terminal rewards.
    """

    n_robots: int = 4
    max_robots = 8
    uses_load_detector = True
    control_hz: int = 30
    max_seconds: float = 0.0
    n_loads: int = 3
    load_kind: str = "ctb_1.0"
    pick_error: float = 0.0
    pipeline: bool = True
    d1: float = 0.4
    approach_tolerance: float = phases.REACHED.distance
    approach_angle: float = phases.REACHED.angle
    approach_speed: float = phases.REACHED.speed
    attach_distance: float = phases.GRASP_READY.distance
    attach_speed: float = phases.GRASP_READY.speed
    attach_angle: float = phases.GRASP_READY.angle
    waypoint_tolerance: float = 0.08
    waypoint_angle: float = math.radians(8.0)
    slot_tolerance: float = phases.PLACED.distance
    slot_angle: float = phases.PLACED.angle
    release_speed: float = 0.015
    release_rate: float = 0.03
    hold_seconds: float = phases.HOLD_SECONDS
    clear_distance: float = 0.2
    max_impulse: float = 2.0
    seconds_per_load: float = 150.0
    progress_clip: float = 0.1
    phase_bonus: float = 1.0
    waypoint_bonus: float = 0.2
    stow_bonus: float = 10.0
    collision_penalty: float = 1.0
    success_bonus: float = 10.0
    failure_penalty: float = 0.0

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
        for f in ("d1", "approach_tolerance", "approach_angle", "approach_speed",
                  "attach_distance", "attach_speed", "attach_angle", "waypoint_tolerance",
                  "waypoint_angle", "slot_tolerance", "slot_angle", "release_speed",
                  "release_rate", "clear_distance", "max_impulse", "seconds_per_load"):
            check_range(f"UnloadConfig.{f}", getattr(self, f), 1e-6, 1e4)
        check_range("UnloadConfig.pick_error", self.pick_error, 0.0, 0.05)
        for f in ("hold_seconds", "progress_clip", "phase_bonus", "waypoint_bonus", "stow_bonus",
                  "collision_penalty", "success_bonus", "failure_penalty"):
            check_range(f"UnloadConfig.{f}", getattr(self, f), 0.0, 1e4)

    def phase_checks(self) -> tuple[phases.Tolerance, ...]:
        """The phases' checks: the D1 pose reached (distance, attitude, speed), grasp ready
        (gripper-to-grasp distance, axis angle, speed), a plan pose reached (distance,
        attitude) and placed, ready to release (slot distance, attitude, speed, rate)."""
        tol = phases.Tolerance
        return (tol(self.approach_tolerance, self.approach_angle, self.approach_speed),
                tol(self.attach_distance, self.attach_angle, self.attach_speed),
                tol(self.waypoint_tolerance, self.waypoint_angle, math.inf),
                tol(self.slot_tolerance, self.slot_angle, self.release_speed, self.release_rate))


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

    ## Rewards
    Progress towards the current goal (robot or load, 1 per metre, clipped to
    ``progress_clip``), ``phase_bonus`` (1) per phase completed, ``waypoint_bonus``
    (0.2) per plan waypoint, ``stow_bonus`` (10) per load stowed (to every robot),
    minus energy and ``collision_penalty`` per collision onset; ``success_bonus``
    (10) when all are stowed.

    ## Starting State
    Loads at rest in distinct logistics slots, never two facing each other,
    grasp face towards the aisle; robots at rest at parking poses.

    ## Episode End
    Success when every load is stowed and its robot clear. Failure on a
    contact impulse above ``max_impulse``. Truncated at ``max_seconds``
    (``seconds_per_load * n_loads``). ``info['loads_stowed']`` counts loads.

    ## Load detector
    ``load_detector="abstract"`` (default): the approach and grasp goals are on the true
    load poses. Another (e.g. ``markers``, :func:`cobot_envs.tasks.detectors.make_estimator`):
    they are on each robot's own estimate of its load (:func:`mission.seen_goals`); the
    phase checks stay on the truth, and a held load is known through the gripper.

    ## Arguments
    :class:`UnloadConfig` fields, e.g. ``n_robots=4, n_loads=3, pipeline=False``.
    """

    name = "unload"
    config_class = UnloadConfig
    info_metrics = ("loads_stowed", "loads_total", "load_success_rate", "phase_mean")
    config: UnloadConfig

    def __init__(self, config: UnloadConfig | None = None) -> None:
        super().__init__(config)
        #: Per-robot load estimates (None: ``load_detector="abstract"``, the true poses).
        self.load_detector: LoadEstimator | None = (
            None if self.config.load_detector == "abstract"
            else make_estimator(self.config.load_detector, self.config))

    def n_loads(self) -> int:
        """Configured loads."""
        return self.config.n_loads

    def observation_layout(self) -> ObsLayout:
        """Own state, phase, goals, load, plan, hatch, neighbours, time."""
        return ObsLayout(list(layout.OWN_STATE_BLOCKS) + [
            ("phase", len(mission.PHASES), "one-hot robot phase: " + ", ".join(mission.PHASES)),
            ("goal_position", 3, "own goal position minus own position, world (m)"),
            ("goal_attitude", 3, "rotation vector to own goal attitude, body frame"),
            ("robot_waypoint", 3, "own next route point (hatch-aware) minus position (m)"),
        ] + list(load_geometry.CARRY_BLOCKS) + [
            ("load_waypoint", 3, "load's next plan point (hatch-aware) minus load position"),
            ("load_waypoint_attitude", 3, "rotation vector load -> plan attitude, box frame"),
            ("load_waypoint_final", 1, "1 when the plan point is the storage slot"),
            ("hatch_granted", 1, "1 when this robot may use the hatch corridor"),
        ] + tail_blocks(self.k))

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
            job = mission.plan_job(k, k % self.n, x, side * (1 if k % 2 == 0 else -1),
                                   store_x[min(2 * k, len(store_x) - 1)], c.hold_seconds)
            spec = random_ctb(rng, c.load_kind)
            self.specs.append(spec)
            at = job.pick + mission.pick_offset(rng, c.pick_error, job.pick[1] / abs(job.pick[1])) \
                if c.pick_error > 0 else job.pick
            self.load_ids.append(world.add_load(spec, at, job.pick_quaternion))
            self.jobs.append(job)
        self.parking = [np.array(mission.PARKING[i], dtype=float) for i in range(self.n)]
        for p in self.parking:
            self.robot_ids.append(world.add_robot(self.model, p, yaw_quaternion(math.pi / 2)))
        self.hold = [(p.copy(), yaw_quaternion(math.pi / 2)) for p in self.parking]
        self._face_goals: dict[int, tuple[object, int, tuple[np.ndarray, np.ndarray]]] = {}
        self.face_normal = load_geometry.grasp_point(self.specs[0], "-y")[1]  # the same for every load
        self._face_points = [load_geometry.grasp_point(spec, "-y")[0] for spec in self.specs]
        self._sizes = [np.asarray(spec.size, dtype=float) for spec in self.specs]
        self._goal_memo: tuple[object, ...] | None = None
        self._robot_route = pack(routes.route_params(self.station))
        self._load_route = pack(routes.load_route(self.station))
        self._hatch = pack(HatchRules(
            hatch_x=float(self.station.config.hatch_x), corridor=mission.CORRIDOR,
            zone=mission.REQUEST_ZONE, aisle_axis_tol=mission.AISLE_AXIS_TOL,
            aisle_near=mission.AISLE_NEAR))
        self._checks = c.phase_checks()
        self.rng = rng
        self.holder = np.full(self.n, -1)  # job index each robot works on (-1: none)
        self.hatch_owner = -1
        self.granted = np.ones(self.n, dtype=bool)
        self._start_job(0, 0.0)
        self._prev_goal = np.zeros(self.n)
        self._phase_bonus = np.zeros(self.n)
        if self.load_detector is not None:
            self.load_detector.reset(world, self.robot_ids, self.load_ids, self.model, rng)
            self.believed = [BodyState(j.pick.copy(), j.pick_quaternion.copy(), np.zeros(3),
                                       np.zeros(3)) for j in self.jobs]  # the plan's prior

    def _start_job(self, k: int, t: float) -> None:
        """Job ``k``'s robot starts its approach (when it has no other job)."""
        job = self.jobs[k]
        if self.holder[job.robot] >= 0:
            return
        job.stage = mission.APPROACH
        self.holder[job.robot] = k

    # --------------------------------------------------------------- goals
    def _face_normal(self, load: BodyState) -> np.ndarray:
        """The outward normal of a load's grasp face, world frame."""
        rot = geometry.quat_to_matrices(load.quaternion[None])[0]
        return matvec(rot, self.face_normal)  # type: ignore[no-any-return]

    def robot_goal(self, i: int, loads: list[BodyState]) -> tuple[np.ndarray, np.ndarray]:
        """Goal pose of robot ``i``'s body frame in its current phase."""
        k = self.holder[i]
        if k < 0:
            return self.hold[i]
        job = self.jobs[k]
        if job.stage in (mission.APPROACH, mission.GRASP):
            # a pure function of the stage and the load's state: asked several times per
            # step, computed once per frame (the memo keeps the load object, so its
            # identity means this frame)
            memo = self._face_goals.get(k)
            if memo is None or memo[0] is not loads[k] or memo[1] != job.stage:
                d = self.config.d1 if job.stage == mission.APPROACH else 0.0
                memo = self._face_goals[k] = (loads[k], job.stage, mission.face_pose(
                    loads[k], self._face_points[k], self.face_normal, d + self.model.radius))
            return memo[2]  # type: ignore[no-any-return]
        if job.stage == mission.RETREAT and job.retreat_goal is not None:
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

    def load_goal(self, job: mission.LoadJob, load_pos: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, bool]:
        """The load's next plan pose (hatch-aware, waiting for the grant) and whether it is
        the slot."""
        pos, quat = job.plan[min(job.step, len(job.plan) - 1)]
        way = routes.route_waypoint(load_pos, pos, self._load_route)
        if not self.granted[job.robot]:  # hold outside the corridor (in place: a new array)
            wait_point(np.asarray(load_pos, dtype=float), way, self._hatch)
        return way, quat, job.step >= len(job.plan) - 1

    def _update_hatch(self, frame: Frame) -> None:
        """Grant the corridor to one requesting robot at a time (lowest index first): a
        robot requests it when its current route (its load's plan point while carrying,
        else its goal) crosses the bulkhead or runs in the corridor, and what it moves is
        within the request zone."""
        requesting = mission.hatch_requests(
            self.holder.tolist(), self.jobs, frame.loads, frame.robots.position[:, 0].tolist(),
            self.robot_goals(frame)[0][:, 0].tolist(), self.station.config.hatch_x)
        self.hatch_owner, self.granted = mission.grant_hatch(self.hatch_owner, requesting, self.n)

    # ------------------------------------------------------------- observe
    def observe(self, frame: Frame) -> np.ndarray:
        """See the class docstring's Observation Space (one compiled pass:
        :func:`~cobot_envs.tasks.cargo.observation_kernels.unload_observation`)."""
        m = frame.measured
        c = self.config
        n = self.n
        goal_p, goal_q, stage = self.robot_goals(frame)
        if self.load_detector is not None:  # approach / grasp goals on the robots' estimates
            goal_p, goal_q = mission.seen_goals(
                self.load_detector, frame, self.jobs, self.holder.tolist(), self.believed,
                self._face_points, self.face_normal, (c.d1 + self.model.radius, self.model.radius),
                goal_p, goal_q)
        carry, plan_p, plan_rot, final = mission.job_rows(
            frame, self.jobs, self.holder.tolist(), self.specs, self._sizes,
            (c.position_noise, c.attitude_noise, c.velocity_noise, c.rate_noise), self.rng)
        wall_vec, wall_dist = m.walls(self.walls)
        rel, dist = m.pairs()
        out = np.zeros((n, self.layout.size))
        unload_observation(m.position, m.quaternion, m.rotation, m.velocity, m.angular_velocity,
                           wall_vec, wall_dist, rel, dist, stage, goal_p, goal_q, carry,
                           load_geometry.CARRIED_AT, plan_p, plan_rot, final, self.granted,
                           self._robot_route, self._load_route, self._hatch, self.k,
                           self.time_left(frame), self.layout.offsets(UnloadObsAt), out)
        return out

    # ---------------------------------------------------------- score_step
    def score_step(self, world: ZeroGWorld, frame: Frame) -> Outcome:
        """Advance every job's phase; score progress, stowage and contacts."""
        c = self.config
        costs = self.safety_costs(frame)
        r = frame.robots
        rewards = np.zeros(self.n)
        goal_dist = np.linalg.norm(self.robot_goals(frame)[0] - r.position, axis=1)
        for job in self.jobs:
            if job.done or job.stage == mission.PARKED:
                continue
            rewards += self._advance(world, frame, job)
        for i in range(self.n):  # carriers: progress of the load towards its plan point
            k = self.holder[i]
            if k >= 0 and self.jobs[k].stage in (mission.CARRY, mission.PLACE):
                way, _, _ = self.load_goal(self.jobs[k], frame.loads[k].position)
                goal_dist[i] = dist3(way, frame.loads[k].position)
        progress = self._prev_goal - goal_dist
        self._prev_goal = goal_dist
        clip = c.progress_clip
        rewards += np.minimum(np.maximum(progress, -clip), clip) + self._phase_bonus
        self._phase_bonus[:] = 0.0
        k = mission.next_job(self.jobs, frame.loads, c.pipeline)
        if k >= 0:
            self._start_job(k, frame.time)
        self._update_hatch(frame)
        stowed = sum(j.done for j in self.jobs)
        success = stowed == len(self.jobs)
        peak = max(self.safety.peak_impulse.values(), default=0.0)
        failure = "contact impulse above the limit" if peak > c.max_impulse else None
        rewards = phases.terminal_reward(
            rewards - c.energy_weight * frame.energy - c.collision_penalty * costs["cost_collision"],
            success, failure, c.success_bonus, c.failure_penalty)
        metrics = {"loads_stowed": float(stowed), "loads_total": float(len(self.jobs)),
                   "load_success_rate": stowed / len(self.jobs),
                   "phase_mean": sum(j.stage for j in self.jobs) / len(self.jobs)}
        return Outcome(rewards, costs, success, failure, metrics)

    def _advance(self, world: ZeroGWorld, frame: Frame, job: mission.LoadJob) -> float:
        """Phase transitions of one job; returns the team reward it earns now."""
        c = self.config
        i = job.robot
        load = frame.loads[job.index]
        r = frame.robots
        reached, ready, waypoint, placed = self._checks
        if job.stage == mission.APPROACH:
            goal, quat = self.robot_goal(i, frame.loads)
            err = dist3(goal, r.position[i])
            ang = attitude_error(r.quaternion[i], quat)
            if phases.within(err, ang, norm3(r.velocity[i]), 0.0, reached):
                job.stage = mission.GRASP
                self._phase_bonus[i] += c.phase_bonus
        elif job.stage == mission.GRASP:
            p_box = self._face_points[job.index]
            _, dist, speed, angle = load_geometry.grasp_errors(r.one(i), self.model, load,
                                                       p_box[None], self.face_normal[None], 0.0)
            if phases.within(dist[0], angle[0], speed[0], 0.0, ready):
                job.attachment = world.attach(frame.robot_ids[i], self.load_ids[job.index],
                                              robot_point=self.model.gripper_point,
                                              load_point=p_box,
                                              max_gap=c.attach_distance + phases.ATTACH_SLACK)
                job.stage = mission.CARRY
                self._phase_bonus[i] += c.phase_bonus
        elif job.stage in (mission.CARRY, mission.PLACE):
            pos, quat = job.plan[job.step]
            err = dist3(pos, load.position)
            ang = attitude_error(load.quaternion, quat)
            final = job.step == len(job.plan) - 1
            if not final and phases.within(err, ang, 0.0, 0.0, waypoint):
                job.step += 1
                if job.step == len(job.plan) - 1:
                    job.stage = mission.PLACE
                self._phase_bonus[i] += c.waypoint_bonus
            elif final:
                ok = phases.within(err, ang, norm3(load.linear_velocity),
                                   norm3(load.angular_velocity), placed)
                if job.hold.update(ok, frame.time):
                    world.detach(job.attachment)
                    job.attachment = -1
                    job.stage = mission.RETREAT
                    n = self._face_normal(load)
                    job.retreat_goal = r.position[i] + n * 0.45
                    self.hold[i] = (job.retreat_goal.copy(), r.quaternion[i].copy())
                    self._phase_bonus[i] += c.phase_bonus
        elif job.stage == mission.RETREAT:
            gap = box_distance(r.position[i], load, self.specs[job.index]) - self.model.radius
            if phases.all_clear(gap, c.clear_distance):
                job.done = True
                job.stage = mission.PARKED
                self.holder[i] = -1
                return c.stow_bonus
        return 0.0
