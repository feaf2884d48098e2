"""Compiled observations of the cargo tasks (approach, grasp, transport, placement, unload).

Like :mod:`cobot_envs.tasks.navigation_kernels`, compositions of the shared row
kernels (:mod:`cobot_envs.tasks.layout`, :mod:`cobot_envs.tasks.routes`,
:mod:`cobot_envs.tasks.cargo.load_kernels`), so that a cargo task's per-frame
observation is one compiled pass instead of dozens of small numpy operations. Every
observation writer takes the starts of its blocks from the task's
:class:`~cobot_envs.tasks.layout.ObsLayout` (a pack of one of the NamedTuples below,
:meth:`ObsLayout.offsets`; an optional block absent from a layout reads -1; packs:
:mod:`cobot_envs.tasks.packs`). The scores are in
:mod:`cobot_envs.tasks.cargo.score_kernels`. ``tests/tasks/test_cargo_kernels.py`` and
``tests/tasks/test_cargo_observations.py`` check each against numpy references
written in the tests.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from cobot_envs.geometry import frame_from_columns_into, log_into, matrix_to_quaternion_into, rotvec_into
from cobot_envs.tasks.cargo.load_kernels import CA
from cobot_envs.tasks.layout import NEIGHBOUR_SIZE, OwnStateAt, neighbours_into, own_state_rows
from cobot_envs.tasks.packs import indices
from cobot_envs.tasks.routes import route_into


class DetectorObsAt(NamedTuple):
    """Block starts of the approach / grasp observation (``scenes.detector_layout``)."""

    position: int
    velocity: int
    attitude: int
    angular_velocity: int
    wall: int
    detected: int  # the detection row (``load_geometry.DETECTION_BLOCKS``) is copied from here
    unseen_time: int
    standoff: int
    neighbors: int
    time_left: int
    attached: int = -1


class CarrierObsAt(NamedTuple):
    """Block starts of the transport / placement observation (``scenes.carrier_layout``)."""

    position: int
    velocity: int
    attitude: int
    angular_velocity: int
    wall: int
    load_position: int  # the carried row (``load_geometry.CARRY_BLOCKS``) is copied from here
    target_position: int
    target_attitude: int
    waypoint: int
    neighbors: int
    time_left: int
    load_clearance: int = -1


class UnloadObsAt(NamedTuple):
    """Block starts of the unload observation (``UnloadTask.observation_layout``)."""

    position: int
    velocity: int
    attitude: int
    angular_velocity: int
    wall: int
    phase: int
    goal_position: int
    goal_attitude: int
    robot_waypoint: int
    load_position: int  # the carried row (``load_geometry.CARRY_BLOCKS``) is copied from here
    load_waypoint: int
    load_waypoint_attitude: int
    load_waypoint_final: int
    hatch_granted: int
    neighbors: int
    time_left: int


class HatchRules(NamedTuple):
    """Unload's hatch traffic rules (m): the bulkhead's ``x``, the corridor's half length,
    the request zone, and the aisle rule of the free robots (axis tolerance, how near
    along X a waypoint counts as abreast)."""

    hatch_x: float
    corridor: float
    zone: float
    aisle_axis_tol: float
    aisle_near: float


#: Entry names of the packs the kernels here read.
DOBS, COBS, UOBS = indices(DetectorObsAt), indices(CarrierObsAt), indices(UnloadObsAt)
HATCH = indices(HatchRules)
for _at in (DetectorObsAt, CarrierObsAt, UnloadObsAt):  # own_state_rows reads these packs
    assert _at._fields[:5] == OwnStateAt._fields


@njit(cache=True)
def _tail_into(rel: np.ndarray, dist: np.ndarray, vel: np.ndarray, k: int, i: int,
               time_left: float, row: np.ndarray, neighbors: int, time_at: int) -> None:
    """Robot ``i``'s ``k`` nearest neighbours (zeroed block from ``neighbors``) and the
    time left (at ``time_at``) into ``row``."""
    if k > 0:
        neighbours_into(rel, dist, vel, k, i, row[neighbors:neighbors + NEIGHBOUR_SIZE * k])
    row[time_at] = time_left


@njit(cache=True)
def wait_point(position: np.ndarray, way: np.ndarray, hatch: np.ndarray) -> None:
    """Unload's hold outside the hatch corridor (in place on ``way``) when the route
    enters the corridor or crosses the bulkhead without the grant (``hatch``: a pack of
    :class:`HatchRules`)."""
    hatch_x, corridor = hatch[HATCH.hatch_x], hatch[HATCH.corridor]
    if abs(way[0] - hatch_x) < corridor or (way[0] - hatch_x) * (position[0] - hatch_x) < 0:
        side = 1.0 if position[0] > hatch_x else -1.0
        way[0], way[1], way[2] = hatch_x + side * hatch[HATCH.zone], 0.0, 0.0


@njit(cache=True)
def _aisle(position: np.ndarray, way: np.ndarray, axis_tol: float, near: float) -> None:
    """Unload's free robots travel along the module axis, clear of the racks' loads (in
    place on ``way``): off the axis and farther than ``near`` (along X) from the
    waypoint, first back to the axis; on it, along it to abreast of the waypoint; then
    to the waypoint itself."""
    if abs(position[0] - way[0]) <= near:
        return
    if math.hypot(position[1], position[2]) > axis_tol:
        way[0], way[1], way[2] = position[0], 0.0, 0.0
    else:
        way[1], way[2] = 0.0, 0.0


@njit(cache=True)
def _load_target_into(c: np.ndarray, ca: np.ndarray, target_rot: np.ndarray, rot_l: np.ndarray,
                      rel_rot: np.ndarray, q: np.ndarray, out: np.ndarray) -> None:
    """Rotation vector (box frame) from a carried row's load attitude to ``target_rot``
    into ``out`` (3); ``rot_l``, ``rel_rot`` (3, 3), ``q`` (4): scratch."""
    a = ca[CA.load_attitude]  # the carried load's attitude: its first two columns
    frame_from_columns_into(c[a:a + 3], c[a + 3:a + 6], rot_l)
    for r in range(3):  # rot_l^T target_rot
        for s in range(3):
            rel_rot[r, s] = (rot_l[0, r] * target_rot[0, s] + rot_l[1, r] * target_rot[1, s]
                             + rot_l[2, r] * target_rot[2, s])
    matrix_to_quaternion_into(rel_rot, q)
    log_into(q, out)


@njit(cache=True)
def unload_observation(pos: np.ndarray, quat: np.ndarray, rot: np.ndarray, vel: np.ndarray,
                       rate: np.ndarray, wall_vec: np.ndarray, wall_dist: np.ndarray,
                       rel: np.ndarray, dist: np.ndarray, stage: np.ndarray,
                       goal_p: np.ndarray, goal_q: np.ndarray, carry: np.ndarray,
                       ca: np.ndarray, plan_p: np.ndarray, plan_rot: np.ndarray,
                       final: np.ndarray, granted: np.ndarray, robot_route: np.ndarray,
                       load_route: np.ndarray, hatch: np.ndarray, k: int, time_left: float,
                       at: np.ndarray, out: np.ndarray) -> None:
    """Observations into ``out`` (n, layout size, zeroed) at the block starts ``at``.

    Per robot: ``stage`` its phase index, ``goal_p`` / ``goal_q`` its goal pose; the
    robots with a job (``stage > 0``) also have their carried row ``carry`` (layout
    ``ca``), the load's plan point ``plan_p`` with attitude ``plan_rot`` and ``final``
    (1 when the plan point is the slot). Robots route by ``robot_route`` (then the aisle
    rule), loads by ``load_route``; without the grant both hold outside the corridor
    (``hatch``)."""
    n = pos.shape[0]
    own_state_rows(pos, vel, rot, rate, wall_vec, wall_dist, at, out)
    conj, e, way = np.empty(4), np.empty(4), np.empty(3)
    rot_l, rel_rot, q = np.empty((3, 3)), np.empty((3, 3)), np.empty(4)
    lp = ca[CA.load_position]
    for i in range(n):
        row = out[i]
        row[at[UOBS.phase] + stage[i]] = 1.0
        for a in range(3):
            row[at[UOBS.goal_position] + a] = goal_p[i, a] - pos[i, a]
        rotvec_into(quat[i], goal_q[i], conj, e, row[at[UOBS.goal_attitude]:at[UOBS.goal_attitude] + 3])
        route_into(pos[i], goal_p[i], robot_route, way)
        _aisle(pos[i], way, hatch[HATCH.aisle_axis_tol], hatch[HATCH.aisle_near])
        if not granted[i]:
            wait_point(pos[i], way, hatch)
        for a in range(3):
            row[at[UOBS.robot_waypoint] + a] = way[a] - pos[i, a]
        if stage[i] > 0:
            c = carry[i]
            for j in range(c.shape[0]):
                row[at[UOBS.load_position] + j] = c[j]
            route_into(c[lp:lp + 3], plan_p[i], load_route, way)
            if not granted[i]:
                wait_point(c[lp:lp + 3], way, hatch)
            for a in range(3):
                row[at[UOBS.load_waypoint] + a] = way[a] - c[lp + a]
            w = at[UOBS.load_waypoint_attitude]
            _load_target_into(c, ca, plan_rot[i], rot_l, rel_rot, q, row[w:w + 3])
            row[at[UOBS.load_waypoint_final]] = final[i]
        row[at[UOBS.hatch_granted]] = 1.0 if granted[i] else 0.0
        _tail_into(rel, dist, vel, k, i, time_left, row, at[UOBS.neighbors], at[UOBS.time_left])


@njit(cache=True)
def carrier_observation(pos: np.ndarray, vel: np.ndarray, rot: np.ndarray, rate: np.ndarray,
                        wall_vec: np.ndarray, wall_dist: np.ndarray, rel: np.ndarray,
                        dist: np.ndarray, carry: np.ndarray, ca: np.ndarray, target_p: np.ndarray,
                        target_rot: np.ndarray, via_hatch: bool, route: np.ndarray,
                        clearance: np.ndarray, k: int, time_left: float, at: np.ndarray,
                        out: np.ndarray) -> None:
    """Observations of robots carrying one load into ``out`` (n, layout size, zeroed) at
    the block starts ``at``, the layout of the transport and placement tasks: own state,
    the carried rows ``carry`` (layout ``ca``), target minus load position, rotation
    vector from the load's to the target attitude ``target_rot`` (box frame), the next
    waypoint minus the load position (:func:`route_into` of ``route`` when
    ``via_hatch``, else the target), then each robot's ``clearance`` (when the layout has
    the block), ``k`` neighbours and the time left. Every quantity of the load is the
    robot's own estimate (its carried row)."""
    own_state_rows(pos, vel, rot, rate, wall_vec, wall_dist, at, out)
    rot_l, rel_rot, q, way = np.empty((3, 3)), np.empty((3, 3)), np.empty(4), np.empty(3)
    lp, ta = ca[CA.load_position], at[COBS.target_attitude]
    for i in range(pos.shape[0]):
        row, c = out[i], carry[i]
        for j in range(c.shape[0]):
            row[at[COBS.load_position] + j] = c[j]
        for a in range(3):
            row[at[COBS.target_position] + a] = target_p[a] - c[lp + a]
        _load_target_into(c, ca, target_rot, rot_l, rel_rot, q, row[ta:ta + 3])
        if via_hatch:
            route_into(c[lp:lp + 3], target_p, route, way)
        else:
            way[0], way[1], way[2] = target_p[0], target_p[1], target_p[2]
        for a in range(3):
            row[at[COBS.waypoint] + a] = way[a] - c[lp + a]
        if at[COBS.load_clearance] >= 0:
            row[at[COBS.load_clearance]] = clearance[i]
        _tail_into(rel, dist, vel, k, i, time_left, row, at[COBS.neighbors], at[COBS.time_left])


@njit(cache=True)
def detector_observation(pos: np.ndarray, vel: np.ndarray, rot: np.ndarray, rate: np.ndarray,
                         wall_vec: np.ndarray, wall_dist: np.ndarray, rel: np.ndarray,
                         dist: np.ndarray, det: np.ndarray, unseen: np.ndarray, standoff: float,
                         attached: np.ndarray, k: int, time_left: float, at: np.ndarray,
                         out: np.ndarray) -> None:
    """Observations of robots seeing a load through the detector into ``out`` (n, layout
    size, zeroed) at the block starts ``at``, the layout of the approach and grasp
    tasks: own state, the detector rows ``det``
    (:data:`cobot_envs.tasks.cargo.load_geometry.DETECTION_BLOCKS`), the time ``unseen``
    since the load was seen, the ``standoff`` target, then the ``attached`` flag (when the
    layout has the block), ``k`` neighbours and the time left."""
    own_state_rows(pos, vel, rot, rate, wall_vec, wall_dist, at, out)
    for i in range(pos.shape[0]):
        row = out[i]
        for j in range(det.shape[1]):
            row[at[DOBS.detected] + j] = det[i, j]
        row[at[DOBS.unseen_time]] = unseen[i]
        row[at[DOBS.standoff]] = standoff
        if at[DOBS.attached] >= 0:
            row[at[DOBS.attached]] = 1.0 if attached[i] else 0.0
        _tail_into(rel, dist, vel, k, i, time_left, row, at[DOBS.neighbors], at[DOBS.time_left])
