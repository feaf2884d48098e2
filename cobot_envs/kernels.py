"""Compiled kernels of the environments' per-step hot path (numba ``njit``).

A control step of a fleet env is a few dozen small-array operations (a
handful of robots, 3-vectors and quaternions). In numpy each costs a
microsecond of dispatch whatever its size, which made the Python side of a
step several times slower than the physics engine itself (``cobot bench
envs``). These kernels do the shared per-frame geometry in one compiled
loop each: the state read's frame conversion, rotation matrices, pairwise
distances, wall distances, rotation vectors between attitudes, the k nearest
neighbours and the saturating allocation. They are the single implementation:
the one-body helpers (``ZeroGWorld.body_state``, ``allocate``) call them
with one row, so batched and single results agree bitwise.

Plain IEEE arithmetic (no ``fastmath``), so results are deterministic and
the same in every process; compiled once per machine (``cache=True``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# Moved to the domains they serve (geometry, robots.actuation, robots.allocation) and
# re-exported here, names unchanged, until the task kernels import them from there.
from cobot_envs.geometry import attitude_error as attitude_error
from cobot_envs.geometry import body_frames as body_frames
from cobot_envs.geometry import body_frames_into as body_frames_into
from cobot_envs.geometry import cross_into as _cross_into  # noqa: F401
from cobot_envs.geometry import cross_into as cross_into
from cobot_envs.geometry import dist3 as dist3
from cobot_envs.geometry import frame_from_columns_into as _frame_from_columns_into  # noqa: F401
from cobot_envs.geometry import frame_from_columns_into as frame_from_columns_into
from cobot_envs.geometry import frames_from_columns as frames_from_columns
from cobot_envs.geometry import hamilton_into as _hamilton  # noqa: F401
from cobot_envs.geometry import hamilton_into as hamilton_into
from cobot_envs.geometry import log_into as _log_into  # noqa: F401
from cobot_envs.geometry import log_into as log_into
from cobot_envs.geometry import mat_vec as _mat_vec  # noqa: F401
from cobot_envs.geometry import mat_vec as mat_vec
from cobot_envs.geometry import matrix_quat_into as _matrix_quat_into  # noqa: F401
from cobot_envs.geometry import matrix_quat_into as matrix_quat_into
from cobot_envs.geometry import matrix_quaternions as matrix_quaternions
from cobot_envs.geometry import matrix_rotvecs as matrix_rotvecs
from cobot_envs.geometry import norm3 as norm3
from cobot_envs.geometry import pair_geometry as pair_geometry
from cobot_envs.geometry import pair_geometry_into as pair_geometry_into
from cobot_envs.geometry import quat_matrix_into as _quat_matrix_into  # noqa: F401
from cobot_envs.geometry import quat_matrix_into as quat_matrix_into
from cobot_envs.geometry import rotvec_into as _rotvec_into  # noqa: F401
from cobot_envs.geometry import rotvec_into as rotvec_into
from cobot_envs.geometry import rotvecs_between as rotvecs_between
from cobot_envs.geometry import wall_nearest as wall_nearest
from cobot_envs.geometry import wall_nearest_into as wall_nearest_into
from cobot_envs.robots.actuation import add_rotor_energy as add_rotor_energy
from cobot_envs.robots.actuation import bounded_float32 as bounded_float32
from cobot_envs.robots.actuation import clip_rows as clip_rows
from cobot_envs.robots.actuation import held_wrenches as held_wrenches
from cobot_envs.robots.actuation import rotor_wrenches as rotor_wrenches
from cobot_envs.robots.allocation import allocate_commands as allocate_commands
from cobot_envs.robots.allocation import allocate_rows as allocate_rows
from cobot_envs.robots.allocation import allocate_scaled as allocate_scaled

_EPS = 1e-12
#: The robots' route parameters (the defaults of :func:`cobot_envs.tasks.terms.route_waypoints`).
ROUTE_MARGIN, ROUTE_CLEAR_LENGTH, ROUTE_LATERAL_TOL = 0.7, 0.3, 0.08


@njit(cache=True)
def _neighbours_into(rel: np.ndarray, dist: np.ndarray, vel: np.ndarray, k: int, i: int,
                     out: np.ndarray) -> None:
    """Robot ``i``'s block of :func:`nearest_neighbours` into ``out`` (7 k, zeroed)."""
    order = np.argsort(dist[i], kind="mergesort")  # stable; self (inf) sorts last
    for s in range(min(k, dist.shape[0] - 1)):
        j = order[s]
        for a in range(3):
            out[7 * s + a] = rel[i, j, a]
            out[7 * s + 3 + a] = vel[j, a] - vel[i, a]
        out[7 * s + 6] = 1.0


@njit(cache=True)
def nearest_neighbours(rel: np.ndarray, dist: np.ndarray, vel: np.ndarray, k: int) -> np.ndarray:
    """The ``k`` nearest other robots of each robot, nearest first (ties by index):
    ``[rel position (3), rel velocity (3), 1]`` each, zero-padded; shape (n, 7 k)."""
    n = dist.shape[0]
    out = np.zeros((n, 7 * k))
    for i in range(n):
        _neighbours_into(rel, dist, vel, k, i, out[i])
    return out


@njit(cache=True)
def own_state_rows(pos: np.ndarray, vel: np.ndarray, rot: np.ndarray, rate: np.ndarray,
                   wall_vec: np.ndarray, wall_dist: np.ndarray, out: np.ndarray) -> None:
    """The 19 own-state entries of each robot into ``out[:, :19]``: position, velocity,
    the first two columns of R, body rates, vector and distance to the nearest wall."""
    for i in range(pos.shape[0]):
        for a in range(3):
            out[i, a] = pos[i, a]
            out[i, 3 + a] = vel[i, a]
            out[i, 6 + a] = rot[i, a, 0]
            out[i, 9 + a] = rot[i, a, 1]
            out[i, 12 + a] = rate[i, a]
            out[i, 15 + a] = wall_vec[i, a]
        out[i, 18] = wall_dist[i]


@njit(cache=True)
def _route_into(p: np.ndarray, g: np.ndarray, hatch_x: float, hatch_width: float,
                hatch_height: float, margin: float, clear_length: float, lateral_tol: float,
                out: np.ndarray) -> None:
    """One row of :func:`route_points` into ``out`` (3)."""
    px, py, pz = p[0], p[1], p[2]
    through = clear_length + 0.25
    side = 1.0 if g[0] > hatch_x else -1.0
    gap = (px - hatch_x) * side  # > 0 on the goal side
    if gap >= 0.0:
        if gap < clear_length and abs(py) < hatch_width / 2 and abs(pz) < hatch_height / 2:
            out[0], out[1], out[2] = hatch_x + side * through, py, pz
        else:
            out[0], out[1], out[2] = g[0], g[1], g[2]
    elif -gap < margin and math.hypot(py, pz) < lateral_tol:
        out[0], out[1], out[2] = hatch_x + side * through, 0.0, 0.0
    else:  # to the entry point just inside the margin: it then switches
        out[0], out[1], out[2] = hatch_x - side * (margin - 0.15), 0.0, 0.0


@njit(cache=True)
def route_points(positions: np.ndarray, goals: np.ndarray, hatch_x: float, hatch_width: float,
                 hatch_height: float, margin: float, clear_length: float, lateral_tol: float
                 ) -> np.ndarray:
    """Next route waypoint of each robot towards its goal, through the hatch of the
    bulkhead at ``x = hatch_x`` when the goal is across it (the rule of
    :func:`cobot_envs.tasks.terms.route_waypoint`, one row per robot)."""
    n = positions.shape[0]
    out = np.empty((n, 3))
    for i in range(n):
        _route_into(positions[i], goals[i], hatch_x, hatch_width, hatch_height, margin,
                    clear_length, lateral_tol, out[i])
    return out


@njit(cache=True)
def blowup_code(pos: np.ndarray, vel: np.ndarray, rate: np.ndarray, max_speed: float,
                max_rate: float, lo: np.ndarray, hi: np.ndarray) -> int:
    """The numerical guard's verdict on stacked body states: 0 sound, 1 a velocity or
    rate is NaN, 2 a velocity component above ``max_speed``, 3 a body-rate component
    above ``max_rate``, 4 a position outside the box ``[lo, hi]`` (checked in that
    order over all rows)."""
    v = 0.0
    w = 0.0
    for i in range(vel.shape[0]):
        for a in range(3):
            x, y = abs(vel[i, a]), abs(rate[i, a])
            if x != x or y != y:
                return 1
            v, w = max(v, x), max(w, y)
    if v > max_speed:
        return 2
    if w > max_rate:
        return 3
    for i in range(pos.shape[0]):
        for a in range(3):
            if pos[i, a] < lo[a] or pos[i, a] > hi[a]:
                return 4
    return 0


@njit(cache=True)
def frame_geometry(pos: np.ndarray, vel: np.ndarray, rate: np.ndarray, n: int,
                   max_speed: float, max_rate: float, lo: np.ndarray, hi: np.ndarray,
                   centers: np.ndarray, half: np.ndarray, wall_lo: np.ndarray,
                   wall_hi: np.ndarray, rel: np.ndarray, dist: np.ndarray,
                   wall_vec: np.ndarray, wall_dist: np.ndarray) -> int:
    """One pass over a frame's stacked body states: :func:`blowup_code` of every row,
    then :func:`pair_geometry_into` (``rel`` zeroed, ``dist``) and
    :func:`wall_nearest_into` (``wall_vec``, ``wall_dist``) of the first ``n`` rows
    (the robots); returns the guard's verdict."""
    code = blowup_code(pos, vel, rate, max_speed, max_rate, lo, hi)
    robots = pos[:n]
    pair_geometry_into(robots, rel, dist)
    wall_nearest_into(robots, centers, half, wall_lo, wall_hi, wall_vec, wall_dist)
    return code


@njit(cache=True)
def safety_step(dist: np.ndarray, exempt: np.ndarray, wall_distance: np.ndarray,
                radius: float, safe_separation: float, wall_clearance: float,
                energy_total: np.ndarray, energy_step: np.ndarray,
                agent_collisions: np.ndarray, table: np.ndarray) -> tuple[float, float, float]:
    """One control step of the safety bookkeeping, per robot, into the rows of ``table``
    (7, n): 0 collision onsets (filled by the caller, read here), 1 separation and
    2 clearance violations as 0/1 (``sep < safe_separation``, ``gap < wall_clearance``),
    3 their sum with row 0 (the step cost), 4 ``agent_collisions``, 5 ``energy_total``
    after adding ``energy_step`` to it (in place), 6 ``energy_step``.

    ``sep`` is the distance to the nearest robot not ``exempt`` from the pair (inf when
    none), ``gap`` the bounding sphere's gap to the nearest wall. Returns the fleet's
    smallest ``sep`` and ``gap`` and its total energy (summed in robot order).
    """
    n = dist.shape[0]
    smin, gmin, energy = np.inf, np.inf, 0.0
    for i in range(n):
        d = np.inf
        for j in range(n):
            if j != i and not exempt[i, j] and dist[i, j] < d:
                d = dist[i, j]
        gap = wall_distance[i] - radius
        smin, gmin = min(smin, d), min(gmin, gap)
        table[1, i] = 1.0 if d < safe_separation else 0.0
        table[2, i] = 1.0 if gap < wall_clearance else 0.0
        table[3, i] = table[0, i] + table[1, i] + table[2, i]
        table[4, i] = agent_collisions[i]
        energy_total[i] += energy_step[i]
        table[5, i] = energy_total[i]
        table[6, i] = energy_step[i]
        energy += energy_total[i]
    return smin, gmin, energy


@njit(cache=True)
def grasp_geometry(pos: np.ndarray, rot: np.ndarray, vel: np.ndarray, rate: np.ndarray,
                   gripper_point: np.ndarray, gripper_axis: np.ndarray, load_pos: np.ndarray,
                   load_quat: np.ndarray, load_vel: np.ndarray, load_rate: np.ndarray,
                   points_box: np.ndarray, normals_box: np.ndarray, standoff: float,
                   out: np.ndarray) -> None:
    """Per robot ``i`` into ``out[i]``: the distance from its gripper point to the grasp
    point ``points_box[i]`` (box frame) pushed out by ``standoff`` along the face
    normal ``normals_box[i]``, the gripper-to-grasp distance, the relative speed of
    the two points and the angle between the gripper axis and the inward normal.

    Robot states: position, rotation (world <- body), velocity (world), body rates;
    the load's: box-frame position, quaternion, velocity (world), body rates. The
    gripper point and axis are body-frame vectors of the robot model.
    """
    rot_l = np.empty((3, 3))
    _quat_matrix_into(load_quat, rot_l)
    w_l = np.empty(3)
    _mat_vec(rot_l, load_rate, w_l)
    arm, grip, w, t, axis, nrm = (np.empty(3), np.empty(3), np.empty(3), np.empty(3),
                                  np.empty(3), np.empty(3))
    for i in range(pos.shape[0]):
        _mat_vec(rot[i], gripper_point, arm)  # gripper point and its velocity
        for a in range(3):
            grip[a] = pos[i, a] + arm[a]
        _mat_vec(rot[i], rate[i], w)
        _cross_into(w, arm, t)
        gv0, gv1, gv2 = vel[i, 0] + t[0], vel[i, 1] + t[1], vel[i, 2] + t[2]
        _mat_vec(rot_l, points_box[i], arm)  # grasp point and its velocity
        _cross_into(w_l, arm, t)
        _mat_vec(rot_l, normals_box[i], nrm)
        _mat_vec(rot[i], gripper_axis, axis)
        e2, d2, s2, c = 0.0, 0.0, 0.0, 0.0
        lv = (gv0 - (load_vel[0] + t[0]), gv1 - (load_vel[1] + t[1]), gv2 - (load_vel[2] + t[2]))
        for a in range(3):
            gp = load_pos[a] + arm[a]
            e = grip[a] - (gp + standoff * nrm[a])
            d = grip[a] - gp
            e2 += e * e
            d2 += d * d
            s2 += lv[a] * lv[a]
            c += axis[a] * nrm[a]
        out[i, 0], out[i, 1], out[i, 2] = math.sqrt(e2), math.sqrt(d2), math.sqrt(s2)
        out[i, 3] = math.acos(max(-1.0, min(1.0, -c)))


@njit(cache=True)
def load_detections(pos: np.ndarray, rot: np.ndarray, vel: np.ndarray,
                    gripper_point: np.ndarray, load_pos: np.ndarray, load_quat: np.ndarray,
                    load_vel: np.ndarray, load_rate: np.ndarray, points_box: np.ndarray,
                    normals_box: np.ndarray, seen: np.ndarray, z: np.ndarray,
                    scales: np.ndarray, out: np.ndarray) -> None:
    """The 22 load-detection entries of each robot that ``seen[i]`` into ``out[i]``
    (zeroed rows stay for the others): ``[1, p, R[:, 0], R[:, 1], v, w, grasp point
    from gripper, face normal]``, the load relative to the robot in its body frame.

    Detector noise: the ``k``-th seen robot uses the standard normals ``z[k]``
    (position 3, attitude 3, velocity 3, rate 3), times ``scales`` (position,
    attitude, velocity, velocity std); no noise when ``z`` has no rows. The attitude
    noise is the rotation ``exp(attitude std * z[3:6])`` applied on the left.
    """
    rot_l = np.empty((3, 3))
    _quat_matrix_into(load_quat, rot_l)
    w_l = np.empty(3)
    _mat_vec(rot_l, load_rate, w_l)
    rel_p, rel_v, rate, tmp, dq = np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(4)
    rel_r, turn, noisy = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    noise = z.shape[0] > 0
    k = 0
    for i in range(pos.shape[0]):
        if not seen[i]:
            continue
        rt = rot[i]
        for a in range(3):  # R^T (.) column by column
            rel_p[a] = (rt[0, a] * (load_pos[0] - pos[i, 0]) + rt[1, a] * (load_pos[1] - pos[i, 1])
                        + rt[2, a] * (load_pos[2] - pos[i, 2]))
            rel_v[a] = (rt[0, a] * (load_vel[0] - vel[i, 0]) + rt[1, a] * (load_vel[1] - vel[i, 1])
                        + rt[2, a] * (load_vel[2] - vel[i, 2]))
            rate[a] = rt[0, a] * w_l[0] + rt[1, a] * w_l[1] + rt[2, a] * w_l[2]
            for b in range(3):
                rel_r[a, b] = rt[0, a] * rot_l[0, b] + rt[1, a] * rot_l[1, b] + rt[2, a] * rot_l[2, b]
        if noise:
            for a in range(3):
                rel_p[a] = rel_p[a] + (0.0 + scales[0] * z[k, a])
            if scales[1] > 0:
                vx, vy, vz = (0.0 + scales[1] * z[k, 3], 0.0 + scales[1] * z[k, 4],
                              0.0 + scales[1] * z[k, 5])
                angle = math.sqrt(vx * vx + vy * vy + vz * vz)
                half = 0.5 * angle
                f = math.sin(half) / max(angle, 1e-12) if angle > 1e-12 else 0.5
                dq[0], dq[1], dq[2], dq[3] = vx * f, vy * f, vz * f, math.cos(half)
                _quat_matrix_into(dq, turn)
                for a in range(3):
                    for b in range(3):
                        noisy[a, b] = (turn[a, 0] * rel_r[0, b] + turn[a, 1] * rel_r[1, b]
                                       + turn[a, 2] * rel_r[2, b])
                rel_r[:, :] = noisy
            for a in range(3):
                rel_v[a] = rel_v[a] + (0.0 + scales[2] * z[k, 6 + a])
                rate[a] = rate[a] + (0.0 + scales[3] * z[k, 9 + a])
            k += 1
        row = out[i]
        row[0] = 1.0
        _mat_vec(rel_r, points_box[i], tmp)
        for a in range(3):
            row[1 + a] = rel_p[a]
            row[4 + a] = rel_r[a, 0]
            row[7 + a] = rel_r[a, 1]
            row[10 + a] = rel_v[a]
            row[13 + a] = rate[a]
            row[16 + a] = rel_p[a] + tmp[a] - gripper_point[a]
        _mat_vec(rel_r, normals_box[i], tmp)
        for a in range(3):
            row[19 + a] = tmp[a]


@njit(cache=True)
def camera_sees(pos: np.ndarray, rot: np.ndarray, gripper_point: np.ndarray,
                gripper_axis: np.ndarray, target: np.ndarray, camera_range: float,
                cos_fov: float, out: np.ndarray) -> None:
    """Whether each robot's camera (at the gripper point, looking along the gripper
    axis) sees ``target``: within ``camera_range`` and ``cos(angle) >= cos_fov``."""
    cam, axis = np.empty(3), np.empty(3)
    for i in range(pos.shape[0]):
        _mat_vec(rot[i], gripper_point, cam)
        _mat_vec(rot[i], gripper_axis, axis)
        r0, r1, r2 = (target[0] - (pos[i, 0] + cam[0]), target[1] - (pos[i, 1] + cam[1]),
                      target[2] - (pos[i, 2] + cam[2]))
        dist = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
        cosang = (r0 * axis[0] + r1 * axis[1] + r2 * axis[2]) / max(dist, 1e-9)
        out[i] = dist <= camera_range and cosang >= cos_fov


@njit(cache=True)
def box_surface_distance(points: np.ndarray, center: np.ndarray, quat: np.ndarray,
                         half: np.ndarray, out: np.ndarray) -> None:
    """Distance (n) from world points to the surface of the box at ``center`` with
    attitude ``quat`` (x y z w) and half extents ``half``, into ``out`` (0 inside)."""
    rot = np.empty((3, 3))
    _quat_matrix_into(quat, rot)
    for i in range(points.shape[0]):
        d0, d1, d2 = points[i, 0] - center[0], points[i, 1] - center[1], points[i, 2] - center[2]
        s = 0.0
        for a in range(3):
            q = abs(d0 * rot[0, a] + d1 * rot[1, a] + d2 * rot[2, a]) - half[a]
            if q > 0.0:
                s += q * q
        out[i] = math.sqrt(s)
