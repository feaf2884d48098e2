"""The unload mission's plan and hatch traffic: phases, parking, load jobs, corridor grants.

Pure bookkeeping of :class:`~cobot_envs.tasks.unload.UnloadTask` (no physics): the
phases a robot goes through, where robots park, each load's job and its planned
poses (out of the rack, turn, through the hatch, turn, into the slot), and the
rule that lets one robot or carried load into the hatch corridor at a time; and, with a
load detector, each robot's own belief of its load (:func:`seen_goals`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from cobot_envs.geometry import quat_to_matrices
from cobot_envs.loads import LoadSpec
from cobot_envs.robots.state import BodyState
from cobot_envs.tasks.base import Frame
from cobot_envs.tasks.cargo import load_geometry
from cobot_envs.tasks.cargo.load_kernels import carried_rows, face_goal
from cobot_envs.tasks.cargo.scenes import yaw_quaternion
from cobot_envs.tasks.detectors import LoadEstimator
from cobot_envs.tasks.phases import HOLD_SECONDS, HoldTimer
from cobot_envs.tasks.routes import LOAD_CLEAR_LENGTH

#: Robot phases (one-hot ``phase`` block), in mission order.
PHASES = ("parked", "approach", "grasp", "carry", "place", "retreat")
PARKED, APPROACH, GRASP, CARRY, PLACE, RETREAT = range(6)

#: Parking positions in the logistics module, by the end cap and out of the carriers' sweep.
PARKING = ((11.7, 0.45, 0.45), (11.7, -0.45, 0.45), (11.7, 0.45, -0.45), (11.7, -0.45, -0.45),
           (11.7, 0.0, 0.0), (10.5, 0.0, 0.65), (10.5, 0.0, -0.65), (9.5, 0.0, 0.65))

#: Half length of the hatch corridor (one robot or carried load inside at a time) and the
#: zone in which robots whose route crosses the hatch ask for it (m from the bulkhead).
CORRIDOR = LOAD_CLEAR_LENGTH + 0.9
REQUEST_ZONE = CORRIDOR + 1.0
#: Free robots keep to the module axis within this (m) until this near (along X) to
#: their waypoint (m).
AISLE_AXIS_TOL, AISLE_NEAR = 0.15, 0.3
#: Rack offset of the pick-up and storage slots from the module axis (m), and how far
#: in front of its slot a load lines up before going in (m).
RACK_OFFSET, SLOT_APPROACH = 0.7, 0.45
_UP = np.array([0.0, 0.0, 1.0])  # the facing frames' up hint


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
    hold: HoldTimer = field(default_factory=lambda: HoldTimer(HOLD_SECONDS))
    attachment: int = -1
    retreat_goal: np.ndarray | None = None
    done: bool = False


def plan_job(index: int, robot: int, x: float, pick_side: float, store_x: float,
             hold_seconds: float) -> LoadJob:
    """Load ``index`` at rack ``x`` on side ``pick_side`` (+-1, y) of the logistics module,
    for ``robot``, to the storage slot at ``store_x`` on the other side; the plan: out of
    the rack onto the axis, turn so the robot leads, along the axis (through the hatch),
    turn, in front of the slot, into the slot."""
    pick = np.array([x, RACK_OFFSET * pick_side, 0.0])
    q_pick = yaw_quaternion(0.0 if pick_side > 0 else math.pi)
    s_store = -pick_side
    slot = np.array([store_x, RACK_OFFSET * s_store, 0.0])
    q_slot = yaw_quaternion(0.0 if s_store > 0 else math.pi)
    q_transit = yaw_quaternion(math.pi / 2)
    plan = [(np.array([x, 0.0, 0.0]), q_pick), (np.array([x, 0.0, 0.0]), q_transit),
            (np.array([slot[0], 0.0, 0.0]), q_transit),
            (np.array([slot[0], 0.0, 0.0]), q_slot),
            (np.array([slot[0], slot[1] - np.sign(slot[1]) * SLOT_APPROACH, 0.0]), q_slot),
            (slot, q_slot)]
    return LoadJob(index, robot, pick, q_pick, slot, q_slot, plan,
                   quat_to_matrices(np.array([q for _, q in plan])),
                   hold=HoldTimer(hold_seconds))


def requests_hatch(x: float, target_x: float, hatch_x: float) -> bool:
    """Whether what a robot moves (at ``x``, heading for ``target_x``) asks for the hatch
    corridor: its route crosses the bulkhead or runs in the corridor, and it is within
    the request zone."""
    crosses = (target_x - hatch_x) * (x - hatch_x) < 0 or abs(x - hatch_x) < CORRIDOR
    return crosses and abs(x - hatch_x) < REQUEST_ZONE


def grant_hatch(owner: int, requesting: list[int], n: int) -> tuple[int, np.ndarray]:
    """The corridor's owner (kept while it still asks, else the lowest requesting index,
    -1 when none) and which of ``n`` robots may go on (all but the requesting others)."""
    if owner not in requesting:
        owner = requesting[0] if requesting else -1
    granted = np.ones(n, dtype=bool)
    for i in requesting:
        granted[i] = i == owner
    return owner, granted


def next_job(jobs: list[LoadJob], loads: list[BodyState], pipeline: bool) -> int:
    """The job to start now (-1: none): the first not started yet, once the one before it
    is done or, with ``pipeline``, its carrier has turned and left its pick-up point
    towards the hatch (the aisle beyond it is then free: loads are taken nearest first)."""
    for k, job in enumerate(jobs):
        if job.done or job.stage != PARKED:
            continue
        prev = jobs[k - 1] if k > 0 else None
        ready = prev is None or prev.done or (
            pipeline and prev.stage in (CARRY, PLACE, RETREAT)
            and prev.step >= 2 and loads[prev.index].position[0] < prev.pick[0] - 0.5)
        return k if ready else -1
    return -1


def pick_offset(rng: np.random.Generator, error: float, side: float) -> np.ndarray:
    """A load's offset from its rack slot: uniform within ``error`` along the rack (x) and
    vertically (z), and up to ``error`` towards the aisle (the rack's ``side`` is +-1, y)."""
    return np.array([rng.uniform(-error, error), -side * rng.uniform(0.0, error),
                     rng.uniform(-error, error)])


def face_pose(load: BodyState, face_point: np.ndarray, face_normal: np.ndarray,
              offset: float) -> tuple[np.ndarray, np.ndarray]:
    """The body pose (position, quaternion) facing ``load``'s face (centre ``face_point``,
    outward normal ``face_normal``, box frame) from ``offset`` along the normal, up = +z
    (compiled: :func:`~cobot_envs.tasks.cargo.load_kernels.face_goal`)."""
    pose = np.empty(7)
    face_goal(load.position, load.quaternion, face_point, face_normal, offset, _UP, pose)
    return pose[:3], pose[3:]


def hatch_requests(holder: list[int], jobs: list[LoadJob], loads: list[BodyState],
                   robot_x: list[float], goal_x: list[float], hatch_x: float) -> list[int]:
    """The robots asking for the hatch corridor (:func:`requests_hatch`): a carrier for its
    load (at its plan point's x), any other robot for itself (at its goal's x)."""
    requesting = []
    for i, k in enumerate(holder):
        job = jobs[k] if k >= 0 else None
        if job is not None and job.attachment >= 0:
            x = float(loads[k].position[0])
            target = job.plan[min(job.step, len(job.plan) - 1)][0][0]
        else:
            x, target = robot_x[i], goal_x[i]
        if requests_hatch(x, target, hatch_x):
            requesting.append(i)
    return requesting


def seen_goals(detector: LoadEstimator, frame: Frame, jobs: list[LoadJob], holder: list[int],
               believed: list[BodyState], face_points: list[np.ndarray], face_normal: np.ndarray,
               offsets: tuple[float, float], goal_p: np.ndarray, goal_q: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """``goal_p`` / ``goal_q`` (copies) with each approaching or grasping robot's goal
    (:func:`face_pose` at ``offsets``: approach, grasp) on its own belief of its load:
    its detector track when it has one, else the track it had last, else (``believed``
    starts so) the plan's slot pose. ``believed`` is updated in place; the detector looks
    only for the loads of those robots."""
    targets = [k if k >= 0 and jobs[k].stage in (APPROACH, GRASP) else -1 for k in holder]
    detector.set_targets(targets)
    estimates = detector.estimates(frame)
    goal_p, goal_q = goal_p.copy(), goal_q.copy()
    for i, k in enumerate(targets):
        if k < 0:
            continue
        if estimates[i] is not None:
            believed[k] = estimates[i]
        offset = offsets[0] if jobs[k].stage == APPROACH else offsets[1]
        goal_p[i], goal_q[i] = face_pose(believed[k], face_points[k], face_normal, offset)
    return goal_p, goal_q


def job_rows(frame: Frame, jobs: list[LoadJob], holder: list[int], specs: list[LoadSpec],
             sizes: list[np.ndarray], noise: tuple[float, float, float, float],
             rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Each robot's rows of its job: the carried-load blocks of its load (``(n,
    CARRY_LAYOUT.size)``; with ``noise`` its noisy estimate, drawn robot after robot from
    ``rng``), its load's plan point, plan attitude and whether that is the slot (zeros
    for robots without a job)."""
    m = frame.measured
    n = len(holder)
    carry = np.zeros((n, load_geometry.CARRY_LAYOUT.size))
    plan_p, plan_rot, final = np.zeros((n, 3)), np.zeros((n, 3, 3)), np.zeros(n)
    noisy = any(noise)
    for i in range(n):
        k = holder[i]
        if k < 0:
            continue
        job, load = jobs[k], frame.loads[k]
        if noisy:  # the robot's estimate of the load, noise drawn robot after robot
            carry[i] = load_geometry.carried_observation(
                m.one(i), load, specs[k], np.array([job.attachment >= 0]), noise,
                rng)[0]
        else:
            carried_rows(m.position[i:i + 1], load.position, load.quaternion,
                         load.linear_velocity, load.angular_velocity, sizes[k],
                         np.array([1.0 if job.attachment >= 0 else 0.0]), load_geometry.CARRIED_AT,
                         carry[i:i + 1])
        s = min(job.step, len(job.plan) - 1)
        plan_p[i], plan_rot[i] = job.plan[s][0], job.plan_rotations[s]
        final[i] = 1.0 if job.step >= len(job.plan) - 1 else 0.0
    return carry, plan_p, plan_rot, final
