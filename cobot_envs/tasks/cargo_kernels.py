"""Compiled terms of the cargo tasks (approach, grasp, transport, placement, unload).

Like :mod:`cobot_envs.tasks.navigation_kernels`, these are compositions of the
shared row kernels of :mod:`cobot_envs.kernels`, so that a cargo task's
per-frame observation is one compiled pass instead of dozens of small numpy
operations: the grasp-facing frame and goal of a face, the carried-load
blocks (:data:`cobot_envs.tasks.cargo.CARRY_BLOCKS`) and the unload
mission's observation. ``tests/tasks/test_cargo_kernels.py`` checks each
against the numpy formulas it replaces.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from cobot_envs.kernels import (
    ROUTE_CLEAR_LENGTH,
    ROUTE_LATERAL_TOL,
    ROUTE_MARGIN,
    _frame_from_columns_into,
    _log_into,
    _mat_vec,
    _matrix_quat_into,
    _neighbours_into,
    _quat_matrix_into,
    _rotvec_into,
    _route_into,
    dist3,
    norm3,
    own_state_rows,
)


@njit(cache=True)
def _dot3(a: np.ndarray, b: np.ndarray) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True)
def facing_frame(normal: np.ndarray, hint: np.ndarray, out: np.ndarray) -> None:
    """Rotation (world <- body) with body +Y along ``normal`` into ``out`` (3, 3): body Z
    is ``hint`` made orthogonal to Y (another axis when ``hint`` is within 0.9 of
    ``normal``), X = Y x Z (:func:`cobot_envs.tasks.cargo.facing_rotation`)."""
    ny = math.sqrt(_dot3(normal, normal))
    y = np.empty(3)
    for a in range(3):
        y[a] = normal[a] / ny
    h = np.empty(3)
    for a in range(3):
        h[a] = hint[a]
    d = _dot3(h, y)
    if abs(d) > 0.9:
        h[0], h[1], h[2] = (1.0, 0.0, 0.0) if abs(y[0]) < 0.9 else (0.0, 1.0, 0.0)
        d = _dot3(h, y)
    z = np.empty(3)
    for a in range(3):
        z[a] = h[a] - d * y[a]
    nz = math.sqrt(_dot3(z, z))
    for a in range(3):
        z[a] = z[a] / nz
    out[0, 0] = y[1] * z[2] - y[2] * z[1]
    out[1, 0] = y[2] * z[0] - y[0] * z[2]
    out[2, 0] = y[0] * z[1] - y[1] * z[0]
    for a in range(3):
        out[a, 1] = y[a]
        out[a, 2] = z[a]


@njit(cache=True)
def face_goal(load_pos: np.ndarray, load_quat: np.ndarray, point_box: np.ndarray,
              normal_box: np.ndarray, offset: float, up: np.ndarray,
              goal: np.ndarray) -> None:
    """The body pose facing a load's face from ``offset`` along its outward normal into
    ``goal`` (7: position, quaternion x y z w with ``w >= 0``): the face's centre
    ``point_box`` and normal ``normal_box`` (box frame) moved to the world, the
    position pushed out by ``offset``, the attitude :func:`facing_frame` of the
    normal with hint ``up``."""
    rot = np.empty((3, 3))
    _quat_matrix_into(load_quat, rot)
    arm, n = np.empty(3), np.empty(3)
    _mat_vec(rot, point_box, arm)
    _mat_vec(rot, normal_box, n)
    for a in range(3):
        goal[a] = load_pos[a] + arm[a] + n[a] * offset
    face = np.empty((3, 3))
    facing_frame(n, up, face)
    _matrix_quat_into(face, goal[3:7])


@njit(cache=True)
def carried_rows(robot_pos: np.ndarray, load_pos: np.ndarray, load_quat: np.ndarray,
                 load_vel: np.ndarray, load_rate: np.ndarray, size: np.ndarray,
                 attached: np.ndarray, out: np.ndarray) -> None:
    """The exact (noise-free) :data:`cobot_envs.tasks.cargo.CARRY_BLOCKS` of each robot
    into ``out`` (n, 23): load position, velocity, first two rotation columns, world
    angular velocity, size, own position in the box frame, attached, attached count."""
    rot = np.empty((3, 3))
    _quat_matrix_into(load_quat, rot)
    w = np.empty(3)
    _mat_vec(rot, load_rate, w)
    count = 0.0
    for i in range(attached.shape[0]):
        count += attached[i]
    for i in range(robot_pos.shape[0]):
        row = out[i]
        for a in range(3):
            row[a] = load_pos[a]
            row[3 + a] = load_vel[a]
            row[6 + a] = rot[a, 0]
            row[9 + a] = rot[a, 1]
            row[12 + a] = w[a]
            row[15 + a] = size[a]
        d0, d1, d2 = (robot_pos[i, 0] - load_pos[0], robot_pos[i, 1] - load_pos[1],
                      robot_pos[i, 2] - load_pos[2])
        for a in range(3):
            row[18 + a] = rot[0, a] * d0 + rot[1, a] * d1 + rot[2, a] * d2
        row[21] = attached[i]
        row[22] = count


@njit(cache=True)
def _tail_into(rel: np.ndarray, dist: np.ndarray, vel: np.ndarray, k: int, i: int,
               time_left: float, row: np.ndarray, start: int) -> None:
    """The observation tail of robot ``i`` from ``row[start]``: its ``k`` nearest
    neighbours (7 k, zeroed) then the time left."""
    if k > 0:
        _neighbours_into(rel, dist, vel, k, i, row[start:start + 7 * k])
    row[start + 7 * k] = time_left


@njit(cache=True)
def wait_point(position: np.ndarray, way: np.ndarray, hatch_x: float, corridor: float,
                zone: float) -> None:
    """Unload's hold outside the hatch corridor (in place on ``way``) when the route
    enters the corridor or crosses the bulkhead without the grant."""
    if abs(way[0] - hatch_x) < corridor or (way[0] - hatch_x) * (position[0] - hatch_x) < 0:
        side = 1.0 if position[0] > hatch_x else -1.0
        way[0], way[1], way[2] = hatch_x + side * zone, 0.0, 0.0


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
def _load_target_into(c: np.ndarray, target_rot: np.ndarray, rot_l: np.ndarray,
                      rel_rot: np.ndarray, q: np.ndarray, out: np.ndarray) -> None:
    """Rotation vector (box frame) from a carried row's load attitude to ``target_rot``
    into ``out`` (3); ``rot_l``, ``rel_rot`` (3, 3), ``q`` (4): scratch."""
    _frame_from_columns_into(c[6:9], c[9:12], rot_l)  # the carried load's attitude
    for r in range(3):  # rot_l^T target_rot
        for s in range(3):
            rel_rot[r, s] = (rot_l[0, r] * target_rot[0, s] + rot_l[1, r] * target_rot[1, s]
                             + rot_l[2, r] * target_rot[2, s])
    _matrix_quat_into(rel_rot, q)
    _log_into(q, out)


@njit(cache=True)
def unload_observation(pos: np.ndarray, quat: np.ndarray, rot: np.ndarray, vel: np.ndarray,
                       rate: np.ndarray, wall_vec: np.ndarray, wall_dist: np.ndarray,
                       rel: np.ndarray, dist: np.ndarray, stage: np.ndarray,
                       goal_p: np.ndarray, goal_q: np.ndarray, carry: np.ndarray,
                       plan_p: np.ndarray, plan_rot: np.ndarray, final: np.ndarray,
                       granted: np.ndarray, station: np.ndarray, k: int, time_left: float,
                       out: np.ndarray) -> None:
    """Observations into ``out`` (n, 66 + 7 k, zeroed) in the layout of
    ``UnloadTask.observation_layout``.

    Per robot: ``stage`` its phase index, ``goal_p`` / ``goal_q`` its goal pose; the
    robots with a job (``stage > 0``) also have their carried row ``carry`` (23), the
    load's plan point ``plan_p`` with attitude ``plan_rot`` and ``final`` (1 when the
    plan point is the slot). ``station`` packs hatch x, width, height, the load route's
    margin, clear length and lateral tolerance, the corridor and request zone
    (:mod:`cobot_envs.tasks.unload`)."""
    hatch_x, hatch_w, hatch_h = station[0], station[1], station[2]
    margin, clear, lateral, corridor, zone = (station[3], station[4], station[5],
                                              station[6], station[7])
    n = pos.shape[0]
    own_state_rows(pos, vel, rot, rate, wall_vec, wall_dist, out)
    conj, e, way = np.empty(4), np.empty(4), np.empty(3)
    rot_l, rel_rot, q = np.empty((3, 3)), np.empty((3, 3)), np.empty(4)
    for i in range(n):
        row = out[i]
        row[19 + stage[i]] = 1.0
        for a in range(3):
            row[25 + a] = goal_p[i, a] - pos[i, a]
        _rotvec_into(quat[i], goal_q[i], conj, e, row[28:31])
        _route_into(pos[i], goal_p[i], hatch_x, hatch_w, hatch_h, ROUTE_MARGIN,
                    ROUTE_CLEAR_LENGTH, ROUTE_LATERAL_TOL, way)
        _aisle(pos[i], way, 0.15, 0.3)
        if not granted[i]:
            wait_point(pos[i], way, hatch_x, corridor, zone)
        for a in range(3):
            row[31 + a] = way[a] - pos[i, a]
        if stage[i] > 0:
            c = carry[i]
            for j in range(23):
                row[34 + j] = c[j]
            _route_into(c[0:3], plan_p[i], hatch_x, hatch_w, hatch_h, margin, clear, lateral,
                        way)
            if not granted[i]:
                wait_point(c[0:3], way, hatch_x, corridor, zone)
            for a in range(3):
                row[57 + a] = way[a] - c[a]
            _load_target_into(c, plan_rot[i], rot_l, rel_rot, q, row[60:63])
            row[63] = final[i]
        row[64] = 1.0 if granted[i] else 0.0
        _tail_into(rel, dist, vel, k, i, time_left, row, 65)


@njit(cache=True)
def carrier_observation(pos: np.ndarray, vel: np.ndarray, rot: np.ndarray, rate: np.ndarray,
                        wall_vec: np.ndarray, wall_dist: np.ndarray, rel: np.ndarray,
                        dist: np.ndarray, carry: np.ndarray, target_p: np.ndarray,
                        target_rot: np.ndarray, route: np.ndarray, clearance: np.ndarray,
                        k: int, time_left: float, out: np.ndarray) -> None:
    """Observations of robots carrying one load into ``out`` (n, 51 [+ 1] + 7 k + 1,
    zeroed), the layout of the transport and placement tasks: own state (19), the
    carried rows ``carry`` (23), target minus load position, rotation vector from the
    load's to the target attitude ``target_rot`` (box frame), the next waypoint minus
    the load position, then (when ``clearance`` has n entries) each robot's clearance,
    ``k`` neighbours and the time left.

    ``route`` packs [use the hatch route (1) or go straight (0), hatch x, width, height,
    margin, clear length, lateral tolerance] (:func:`cobot_envs.kernels.route_points`).
    Every quantity of the load is the robot's own estimate (its carried row)."""
    own_state_rows(pos, vel, rot, rate, wall_vec, wall_dist, out)
    rot_l, rel_rot, q, way = np.empty((3, 3)), np.empty((3, 3)), np.empty(4), np.empty(3)
    use_route = route[0] > 0.5
    extra = 1 if clearance.shape[0] == pos.shape[0] else 0
    for i in range(pos.shape[0]):
        row, c = out[i], carry[i]
        for j in range(23):
            row[19 + j] = c[j]
        for a in range(3):
            row[42 + a] = target_p[a] - c[a]
        _load_target_into(c, target_rot, rot_l, rel_rot, q, row[45:48])
        if use_route:
            _route_into(c[0:3], target_p, route[1], route[2], route[3], route[4], route[5],
                        route[6], way)
        else:
            way[0], way[1], way[2] = target_p[0], target_p[1], target_p[2]
        for a in range(3):
            row[48 + a] = way[a] - c[a]
        if extra:
            row[51] = clearance[i]
        _tail_into(rel, dist, vel, k, i, time_left, row, 51 + extra)


@njit(cache=True)
def detector_observation(pos: np.ndarray, vel: np.ndarray, rot: np.ndarray, rate: np.ndarray,
                         wall_vec: np.ndarray, wall_dist: np.ndarray, rel: np.ndarray,
                         dist: np.ndarray, det: np.ndarray, unseen: np.ndarray, standoff: float,
                         attached: np.ndarray, k: int, time_left: float, out: np.ndarray
                         ) -> None:
    """Observations of robots seeing a load through the detector into ``out`` (n, 43 [+ 1]
    + 7 k + 1, zeroed), the layout of the approach and grasp tasks: own state (19), the
    detector rows ``det`` (22, :data:`cobot_envs.tasks.cargo.LOAD_BLOCKS`), the time
    ``unseen`` since the load was seen, the ``standoff`` target, then (when
    ``attached`` has n entries) the attached flag, ``k`` neighbours and the time left."""
    own_state_rows(pos, vel, rot, rate, wall_vec, wall_dist, out)
    extra = 1 if attached.shape[0] == pos.shape[0] else 0
    for i in range(pos.shape[0]):
        row = out[i]
        for j in range(22):
            row[19 + j] = det[i, j]
        row[41] = unseen[i]
        row[42] = standoff
        if extra:
            row[43] = 1.0 if attached[i] else 0.0
        _tail_into(rel, dist, vel, k, i, time_left, row, 43 + extra)


@njit(cache=True)
def approach_scores(err: np.ndarray, speed: np.ndarray, angle: np.ndarray, seen: np.ndarray,
                    prev_err: np.ndarray, prev_angle: np.ndarray, energy: np.ndarray,
                    collision: np.ndarray, params: np.ndarray, rewards: np.ndarray
                    ) -> tuple[bool, float, float, float, float]:
    """The approach task's per-robot rewards without the terminal bonus into ``rewards``
    (its Rewards section, the arithmetic of its numpy form), from the D2 errors, speeds,
    gripper angles, views, last step's errors and angles, energies and collision costs.

    ``params`` packs [success tolerance, success speed, success angle, view reward,
    energy weight, precision weight, precision scale].

    Returns:
        Whether every robot is within the success tolerances with the load in view, and
        the largest error, speed and angle and the share of robots seeing the load.
    """
    tol, tol_speed, tol_angle, view, w_energy, w_precision, scale = (
        params[0], params[1], params[2], params[3], params[4], params[5], params[6])
    ok = True
    e_max, s_max, a_max, seen_sum = -np.inf, -np.inf, -np.inf, 0.0
    for i in range(err.shape[0]):
        v = 1.0 if seen[i] else 0.0
        r = ((prev_err[i] - err[i]) + 0.2 * (prev_angle[i] - angle[i]) + view * v
             - w_energy * energy[i] - collision[i])
        if w_precision:
            kk = 1.0 / scale
            r = r + w_precision * (math.exp(-kk * err[i]) - math.exp(-kk * prev_err[i]))
        rewards[i] = r
        ok = ok and err[i] < tol and speed[i] < tol_speed and angle[i] < tol_angle and seen[i]
        e_max, s_max, a_max = max(e_max, err[i]), max(s_max, speed[i]), max(a_max, angle[i])
        seen_sum += v
    return ok, e_max, s_max, a_max, seen_sum / err.shape[0]


@njit(cache=True)
def grasp_scores(dist: np.ndarray, speed: np.ndarray, angle: np.ndarray,
                 attached: np.ndarray, newly: np.ndarray, step_impulse: np.ndarray,
                 impulse_before: np.ndarray, prev: np.ndarray, energy: np.ndarray,
                 reach: float, energy_weight: float, rewards: np.ndarray
                 ) -> tuple[bool, float, float, float, float, float]:
    """The grasp task's per-robot rewards without the terminal bonus into ``rewards``
    (its Rewards section, the arithmetic of its numpy form): progress of the gripper
    distances ``dist`` from ``prev`` while not ``attached``, +1 where ``newly``
    attached, minus 10 per N s of this step's contact impulse and the energy.

    Returns:
        Whether an unattached gripper is farther than ``reach``, and the largest
        distance, speed, angle, the share attached and the largest contact impulse
        before the grasp (``impulse_before``).
    """
    far = False
    d_max, s_max, a_max, i_max, share = -np.inf, -np.inf, -np.inf, -np.inf, 0.0
    for i in range(dist.shape[0]):
        free = 0.0 if attached[i] else 1.0
        rewards[i] = (((prev[i] - dist[i]) * free + newly[i]) - 10.0 * step_impulse[i]
                      - energy_weight * energy[i])
        far = far or (not attached[i] and dist[i] > reach)
        d_max, s_max, a_max = max(d_max, dist[i]), max(s_max, speed[i]), max(a_max, angle[i])
        i_max = max(i_max, impulse_before[i])
        share += 1.0 - free
    return far, d_max, s_max, a_max, share / dist.shape[0], i_max


@njit(cache=True)
def load_errors(pos: np.ndarray, quat: np.ndarray, vel: np.ndarray, rate: np.ndarray,
                target_p: np.ndarray, target_q: np.ndarray, route: np.ndarray,
                out: np.ndarray) -> None:
    """A carried load's errors to its target pose into ``out`` (5): distance, attitude
    error (rad), speed, body-rate norm and the length of the route through its next
    waypoint (``route`` as in :func:`carrier_observation`; straight: the distance)."""
    out[0] = dist3(target_p, pos)
    conj, e, rv = np.empty(4), np.empty(4), np.empty(3)
    _rotvec_into(quat, target_q, conj, e, rv)
    out[1] = norm3(rv)
    out[2] = norm3(vel)
    out[3] = norm3(rate)
    if route[0] > 0.5:
        way = np.empty(3)
        _route_into(pos, target_p, route[1], route[2], route[3], route[4], route[5], route[6],
                    way)
        out[4] = dist3(way, pos) + dist3(target_p, way)
    else:
        out[4] = out[0]
