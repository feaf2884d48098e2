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

_EPS = 1e-12
#: The robots' route parameters (the defaults of :func:`cobot_envs.tasks.terms.route_waypoints`).
ROUTE_MARGIN, ROUTE_CLEAR_LENGTH, ROUTE_LATERAL_TOL = 0.7, 0.3, 0.08


@njit(cache=True)
def norm3(a: np.ndarray) -> float:
    """Norm of a 3-vector (a compiled call: cheaper than numpy's or ``math.hypot`` on an
    array)."""
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


@njit(cache=True)
def dist3(a: np.ndarray, b: np.ndarray) -> float:
    """Distance between two 3-vectors (compiled, like :func:`norm3`)."""
    dx, dy, dz = a[0] - b[0], a[1] - b[1], a[2] - b[2]
    return math.sqrt(dx * dx + dy * dy + dz * dz)


@njit(cache=True)
def _quat_matrix_into(q: np.ndarray, out: np.ndarray) -> None:
    """Rotation matrix (world <- body) of unit quaternion ``q`` (x, y, z, w) into ``out``."""
    x, y, z, w = q[0], q[1], q[2], q[3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    out[0, 0] = 1.0 - 2.0 * (yy + zz)
    out[0, 1] = 2.0 * (xy - wz)
    out[0, 2] = 2.0 * (xz + wy)
    out[1, 0] = 2.0 * (xy + wz)
    out[1, 1] = 1.0 - 2.0 * (xx + zz)
    out[1, 2] = 2.0 * (yz - wx)
    out[2, 0] = 2.0 * (xz - wy)
    out[2, 1] = 2.0 * (yz + wx)
    out[2, 2] = 1.0 - 2.0 * (xx + yy)


@njit(cache=True)
def _hamilton(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """``out = a * b`` (Hamilton product, x y z w)."""
    ax, ay, az, aw = a[0], a[1], a[2], a[3]
    bx, by, bz, bw = b[0], b[1], b[2], b[3]
    out[0] = aw * bx + ax * bw + ay * bz - az * by
    out[1] = aw * by - ax * bz + ay * bw + az * bx
    out[2] = aw * bz + ax * by - ay * bx + az * bw
    out[3] = aw * bw - ax * bx - ay * by - az * bz


def body_frames(raw: np.ndarray, arm: np.ndarray, turn: np.ndarray, moved: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """:func:`body_frames_into` into new arrays: ``(pos, quat, rot, vel, rate, bad)``."""
    n = raw.shape[0]
    pos, quat, vel, rate = np.empty((n, 3)), np.empty((n, 4)), np.empty((n, 3)), np.empty((n, 3))
    rot = np.empty((n, 3, 3))
    bad = body_frames_into(raw, arm, turn, moved, pos, quat, rot, vel, rate)
    return pos, quat, rot, vel, rate, bad


@njit(cache=True)
def body_frames_into(raw: np.ndarray, arm: np.ndarray, turn: np.ndarray, moved: np.ndarray,
                     pos: np.ndarray, quat: np.ndarray, rot: np.ndarray, vel: np.ndarray,
                     rate: np.ndarray) -> int:
    """Body-frame states from pybullet's centre-of-mass states, into the given arrays
    (new arrays returned from compiled code cost more than the conversion itself).

    Args:
        raw: (n, 13) rows ``[p (3), q (4, x y z w), v (3), w (3, world)]`` of the
            inertial (CoM) frame as pybullet reports them (``q`` is renormalised).
        arm, turn: (n, 3) / (n, 4) the body frame in the inertial frame (``frame_inverse``),
            used where ``moved[i]``.
        moved: (n,) bool, the body frame differs from the inertial frame.

        pos, quat, rot, vel, rate: outputs: position (n, 3), quaternion (n, 4, unit,
            w >= 0), rotation (n, 3, 3, world <- body), velocity (n, 3, world) and body
            rate (n, 3, body frame) of each body frame.

    Returns:
        The first row that is not finite (-1 if none).
    """
    n = raw.shape[0]
    tmp = np.empty((3, 3))
    q = np.empty(4)
    bad = -1
    for i in range(n):
        p, v, w = raw[i, 0:3], raw[i, 7:10], raw[i, 10:13]
        qn = math.sqrt(raw[i, 3] ** 2 + raw[i, 4] ** 2 + raw[i, 5] ** 2 + raw[i, 6] ** 2)
        for k in range(4):  # pybullet's quaternion, renormalised
            q[k] = raw[i, 3 + k] / qn
        if moved[i]:
            _quat_matrix_into(q, tmp)
            for r in range(3):
                pos[i, r] = p[r] + tmp[r, 0] * arm[i, 0] + tmp[r, 1] * arm[i, 1] + \
                    tmp[r, 2] * arm[i, 2]
            _hamilton(q, turn[i], quat[i])
            dx, dy, dz = pos[i, 0] - p[0], pos[i, 1] - p[1], pos[i, 2] - p[2]
            vel[i, 0] = v[0] + (w[1] * dz - w[2] * dy)
            vel[i, 1] = v[1] + (w[2] * dx - w[0] * dz)
            vel[i, 2] = v[2] + (w[0] * dy - w[1] * dx)
        else:
            pos[i] = p
            quat[i] = q
            vel[i] = v
        qi = quat[i]
        norm = math.sqrt(qi[0] * qi[0] + qi[1] * qi[1] + qi[2] * qi[2] + qi[3] * qi[3])
        sign = -1.0 if qi[3] < 0.0 else 1.0
        for k in range(4):
            qi[k] = sign * (qi[k] / norm)
        _quat_matrix_into(qi, rot[i])
        for r in range(3):  # R^T w: world rate to body frame
            rate[i, r] = rot[i, 0, r] * w[0] + rot[i, 1, r] * w[1] + rot[i, 2, r] * w[2]
        if bad < 0:
            for k in range(13):
                if not math.isfinite(raw[i, k]):
                    bad = i
                    break
            for k in range(4):
                if not math.isfinite(qi[k]):
                    bad = i
    return bad


def pair_geometry(pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Relative positions ``rel[i, j] = p_j - p_i`` (n, n, 3) and centre distances (n, n),
    inf on the diagonal (:func:`pair_geometry_into` into new arrays)."""
    n = pos.shape[0]
    rel, dist = np.zeros((n, n, 3)), np.empty((n, n))
    pair_geometry_into(pos, rel, dist)
    return rel, dist


@njit(cache=True)
def pair_geometry_into(pos: np.ndarray, rel: np.ndarray, dist: np.ndarray) -> None:
    """:func:`pair_geometry` into ``rel`` (zeroed) and ``dist``."""
    n = pos.shape[0]
    for i in range(n):
        dist[i, i] = np.inf
        for j in range(i + 1, n):
            dx, dy, dz = pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1], pos[j, 2] - pos[i, 2]
            rel[i, j, 0], rel[i, j, 1], rel[i, j, 2] = dx, dy, dz
            rel[j, i, 0], rel[j, i, 1], rel[j, i, 2] = -dx, -dy, -dz
            d = math.sqrt(dx * dx + dy * dy + dz * dz)
            dist[i, j] = d
            dist[j, i] = d


def wall_nearest(points: np.ndarray, center: np.ndarray, half: np.ndarray, lo: np.ndarray,
                 hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each point: the vector to the nearest point of the nearest wall box (centres
    ``center``, half extents ``half``, corners ``lo = center - half``, ``hi``) and the
    signed distance to that box (< 0 inside) (:func:`wall_nearest_into`, new arrays)."""
    n = points.shape[0]
    vec, out = np.empty((n, 3)), np.empty(n)
    wall_nearest_into(points, center, half, lo, hi, vec, out)
    return vec, out


@njit(cache=True)
def wall_nearest_into(points: np.ndarray, center: np.ndarray, half: np.ndarray,
                      lo: np.ndarray, hi: np.ndarray, vec: np.ndarray, out: np.ndarray) -> None:
    """:func:`wall_nearest` into ``vec`` (n, 3) and ``out`` (n)."""
    n, m = points.shape[0], lo.shape[0]
    for i in range(n):
        best, kbest = np.inf, 0
        for k in range(m):
            outside, inside = 0.0, -np.inf
            for a in range(3):
                q = abs(points[i, a] - center[k, a]) - half[k, a]
                if q > 0.0:
                    outside += q * q
                if q > inside:
                    inside = q
            d = math.sqrt(outside) + min(inside, 0.0)
            if d < best:
                best, kbest = d, k
        out[i] = best
        for a in range(3):
            vec[i, a] = min(max(points[i, a], lo[kbest, a]), hi[kbest, a]) - points[i, a]


@njit(cache=True)
def _rotvec_into(q: np.ndarray, g: np.ndarray, conj: np.ndarray, e: np.ndarray,
                 out: np.ndarray) -> None:
    """Rotation vector (body frame of ``q``) taking ``q`` to ``g`` into ``out`` (3);
    ``conj``, ``e``: scratch (4)."""
    conj[0], conj[1], conj[2], conj[3] = -q[0], -q[1], -q[2], q[3]
    _hamilton(conj, g, e)
    if e[3] < 0.0:
        for k in range(4):
            e[k] = -e[k]
    _log_into(e, out)


@njit(cache=True)
def _log_into(e: np.ndarray, out: np.ndarray) -> None:
    """Rotation vector (3) of unit quaternion ``e`` (x y z w, ``w >= 0``) into ``out``:
    ``2 atan2(|v|, w) v / |v|`` (``2 v`` near the identity)."""
    s = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    f = 2.0 * math.atan2(s, e[3]) / s if s > _EPS else 2.0
    for k in range(3):
        out[k] = e[k] * f


@njit(cache=True)
def attitude_error(q: np.ndarray, q_goal: np.ndarray) -> float:
    """Angle (rad) of the shortest rotation taking attitude ``q`` to ``q_goal`` (x y z w):
    the norm of their :func:`rotvecs_between` row."""
    conj, e, rv = np.empty(4), np.empty(4), np.empty(3)
    _rotvec_into(q, q_goal, conj, e, rv)
    return norm3(rv)


@njit(cache=True)
def rotvecs_between(q: np.ndarray, q_goal: np.ndarray) -> np.ndarray:
    """Rotation vectors (n, 3, body frame of ``q``) taking attitudes ``q`` to ``q_goal``
    (shortest way; rows of (n, 4) x y z w; ``q_goal`` may be one row for all)."""
    n = q.shape[0]
    out = np.empty((n, 3))
    conj = np.empty(4)
    e = np.empty(4)
    for i in range(n):
        g = q_goal[i] if q_goal.shape[0] == n else q_goal[0]
        _rotvec_into(q[i], g, conj, e, out[i])
    return out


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
def _allocate_row(inv: np.ndarray, w: np.ndarray, u: np.ndarray, um: np.ndarray,
                  uf: np.ndarray) -> tuple[float, float, bool]:
    """One row of :func:`allocate_rows` into ``u`` (``um``, ``uf``: scratch); returns the
    force scale, torque scale and whether it saturated."""
    peak = 0.0
    for r in range(6):
        f = inv[r, 0] * w[0] + inv[r, 1] * w[1] + inv[r, 2] * w[2]
        t = inv[r, 3] * w[3] + inv[r, 4] * w[4] + inv[r, 5] * w[5]
        uf[r], um[r] = f, t
        u[r] = f + t
        peak = max(peak, abs(f + t))
    if peak <= 1.0:
        return 1.0, 1.0, False
    peak_m = 0.0
    for r in range(6):
        peak_m = max(peak_m, abs(um[r]))
    if peak_m > 1.0:
        for r in range(6):
            u[r] = um[r] / peak_m
        return 0.0, 1.0 / peak_m, True
    a = 1.0
    for r in range(6):
        if uf[r] > _EPS:
            a = min(a, (1.0 - um[r]) / uf[r])
        elif uf[r] < -_EPS:
            a = min(a, (-1.0 - um[r]) / uf[r])
    a = max(a, 0.0)
    for r in range(6):
        u[r] = min(max(um[r] + a * uf[r], -1.0), 1.0)
    return a, 1.0, True


@njit(cache=True)
def allocate_rows(inv: np.ndarray, wrenches: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Saturation-aware rotor commands ``u`` (n, 6) of body wrenches (n, 6).

    ``u = A^-1 w`` when it is inside ``[-1, 1]^6``; otherwise the torque alone is kept
    (scaled down if it saturates by itself, force dropped) and the force is scaled by
    the largest ``alpha`` in [0, 1] that keeps every rotor within bounds. Also returns
    each row's force scale, torque scale and whether it saturated.
    """
    n = wrenches.shape[0]
    u = np.empty((n, 6))
    alpha = np.ones(n)
    beta = np.ones(n)
    saturated = np.zeros(n, dtype=np.bool_)
    um = np.empty(6)
    uf = np.empty(6)
    for i in range(n):
        alpha[i], beta[i], saturated[i] = _allocate_row(inv, wrenches[i], u[i], um, uf)
    return u, alpha, beta, saturated


@njit(cache=True)
def allocate_commands(inv: np.ndarray, wrenches: np.ndarray, u: np.ndarray) -> None:
    """The ``u`` (n, 6) of :func:`allocate_rows` alone, in place (the environments' hot
    path)."""
    um = np.empty(6)
    uf = np.empty(6)
    for i in range(wrenches.shape[0]):
        _allocate_row(inv, wrenches[i], u[i], um, uf)


@njit(cache=True)
def allocate_scaled(actions: np.ndarray, scale: np.ndarray, inv: np.ndarray,
                    u: np.ndarray) -> None:
    """:func:`allocate_commands` of the wrenches ``actions * scale`` (rows (n, 6) times
    (6,), the wrench action mode's normalised force and torque), into ``u``."""
    um, uf, w = np.empty(6), np.empty(6), np.empty(6)
    for i in range(actions.shape[0]):
        for r in range(6):
            w[r] = actions[i, r] * scale[r]
        _allocate_row(inv, w, u[i], um, uf)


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
def clip_rows(x: np.ndarray, bound: float, out: np.ndarray) -> int:
    """``out = clip(x, -1, 1)`` row by row; returns the first row holding a non-finite
    entry or one with ``|x| > bound`` (``-1`` when there is none; ``out`` is then
    complete). ``bound = inf`` checks finiteness only."""
    for i in range(x.shape[0]):
        for j in range(x.shape[1]):
            v = x[i, j]
            if not (v - v == 0.0) or abs(v) > bound:  # NaN or +-inf, or out of bounds
                return i
            out[i, j] = min(max(v, -1.0), 1.0)
    return -1


@njit(cache=True)
def rotor_wrenches(actuation: np.ndarray, u: np.ndarray, out: np.ndarray) -> None:
    """``out[i] = A u_i``: body force and torque (eq. 3) of each robot's rotor commands,
    summed in column order (deterministic on every machine, unlike BLAS)."""
    for i in range(u.shape[0]):
        for r in range(6):
            s = 0.0
            for j in range(6):
                s += actuation[r, j] * u[i, j]
            out[i, r] = s


@njit(cache=True)
def add_rotor_energy(energy: np.ndarray, u: np.ndarray, coeff: float, dt: float) -> None:
    """``energy_i += coeff * sum_r |u_ir|^1.5 * dt``: the rotor power proxy over ``dt``."""
    for i in range(u.shape[0]):
        s = 0.0
        for r in range(u.shape[1]):
            s += abs(u[i, r]) ** 1.5
        energy[i] += coeff * s * dt


@njit(cache=True)
def bounded_float32(x: np.ndarray, bound: float, out: np.ndarray) -> int:
    """``out = float32(clip(x, -bound, bound))`` with NaN -> 0; returns how many NaN
    entries were replaced (observations are never handed out non-finite)."""
    bad = 0
    for i in range(x.shape[0]):
        for j in range(x.shape[1]):
            v = x[i, j]
            if v != v:
                out[i, j] = 0.0
                bad += 1
            else:
                out[i, j] = min(max(v, -bound), bound)
    return bad


@njit(cache=True)
def held_wrenches(actuation: np.ndarray, u: np.ndarray, bound: float, clipped: np.ndarray,
                  wrench: np.ndarray) -> int:
    """:func:`clip_rows` of rotor commands ``u`` into ``clipped`` then, when every row is
    sound, :func:`rotor_wrenches` of them into ``wrench``; returns ``clip_rows``'s row."""
    bad = clip_rows(u, bound, clipped)
    if bad < 0:
        rotor_wrenches(actuation, clipped, wrench)
    return bad


@njit(cache=True)
def _mat_vec(m: np.ndarray, v: np.ndarray, out: np.ndarray) -> None:
    """``out = m v`` for a 3x3 matrix (row by row, in column order)."""
    for r in range(3):
        out[r] = m[r, 0] * v[0] + m[r, 1] * v[1] + m[r, 2] * v[2]


@njit(cache=True)
def _cross_into(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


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
def _matrix_quat_into(a: np.ndarray, q: np.ndarray) -> None:
    """Unit quaternion (x y z w, ``w >= 0``) of rotation matrix ``a`` into ``q``:
    Shepperd's method (the largest of trace and diagonal picks the stable formula)."""
    tr = a[0, 0] + a[1, 1] + a[2, 2]
    k = 3
    best = tr
    for d in range(3):
        if a[d, d] > best:
            best, k = a[d, d], d
    if k == 3:
        q[3] = 1.0 + tr
        q[0], q[1], q[2] = a[2, 1] - a[1, 2], a[0, 2] - a[2, 0], a[1, 0] - a[0, 1]
    else:
        j, m2 = (k + 1) % 3, (k + 2) % 3
        q[k] = 1.0 - tr + 2.0 * a[k, k]
        q[j] = a[j, k] + a[k, j]
        q[m2] = a[m2, k] + a[k, m2]
        q[3] = a[m2, j] - a[j, m2]
    norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    sign = -1.0 if q[3] < 0.0 else 1.0
    for c in range(4):
        q[c] = sign * q[c] / norm


@njit(cache=True)
def matrix_quaternions(m: np.ndarray, out: np.ndarray) -> None:
    """Unit quaternions (n, 4, x y z w, ``w >= 0``) of rotation matrices (n, 3, 3)
    into ``out`` (scipy's ``from_matrix(...).as_quat()`` to round-off, sign fixed)."""
    for i in range(m.shape[0]):
        _matrix_quat_into(m[i], out[i])


@njit(cache=True)
def matrix_rotvecs(m: np.ndarray, out: np.ndarray) -> None:
    """Rotation vectors (n, 3) of rotation matrices (n, 3, 3) into ``out``: the
    quaternion of :func:`matrix_quaternions`, then ``2 atan2(|v|, w) v / |v|``
    (scipy's ``as_rotvec`` of ``from_matrix`` to round-off)."""
    q = np.empty(4)
    for i in range(m.shape[0]):
        _matrix_quat_into(m[i], q)
        _log_into(q, out[i])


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
def _frame_from_columns_into(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """The rotation matrix (3, 3) with columns ``a``, ``b`` and ``a x b`` into ``out``."""
    for r in range(3):
        out[r, 0] = a[r]
        out[r, 1] = b[r]
    out[0, 2] = a[1] * b[2] - a[2] * b[1]
    out[1, 2] = a[2] * b[0] - a[0] * b[2]
    out[2, 2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True)
def frames_from_columns(c1: np.ndarray, c2: np.ndarray, out: np.ndarray) -> None:
    """Rotation matrices (n, 3, 3) into ``out`` with columns ``c1``, ``c2`` and
    ``c1 x c2`` (the arithmetic of :func:`cobot_envs.robots.rotations.cross`)."""
    for i in range(c1.shape[0]):
        _frame_from_columns_into(c1[i], c2[i], out[i])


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
