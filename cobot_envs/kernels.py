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


@njit(cache=True)
def body_frames(raw: np.ndarray, arm: np.ndarray, turn: np.ndarray, moved: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """Body-frame states from pybullet's centre-of-mass states.

    Args:
        raw: (n, 13) rows ``[p (3), q (4, x y z w), v (3), w (3, world)]`` of the
            inertial (CoM) frame as pybullet reports them (``q`` is renormalised).
        arm, turn: (n, 3) / (n, 4) the body frame in the inertial frame (``frame_inverse``),
            used where ``moved[i]``.
        moved: (n,) bool, the body frame differs from the inertial frame.

    Returns:
        position (n, 3), quaternion (n, 4, unit, w >= 0), rotation (n, 3, 3, world <-
        body), velocity (n, 3, world) and body rate (n, 3, body frame) of each body
        frame, and the first row that is not finite (-1 if none).
    """
    n = raw.shape[0]
    pos, quat, vel, rate = np.empty((n, 3)), np.empty((n, 4)), np.empty((n, 3)), np.empty((n, 3))
    rot = np.empty((n, 3, 3))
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
    return pos, quat, rot, vel, rate, bad


@njit(cache=True)
def pair_geometry(pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Relative positions ``rel[i, j] = p_j - p_i`` (n, n, 3) and centre distances (n, n),
    inf on the diagonal."""
    n = pos.shape[0]
    rel = np.zeros((n, n, 3))
    dist = np.empty((n, n))
    for i in range(n):
        dist[i, i] = np.inf
        for j in range(i + 1, n):
            dx, dy, dz = pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1], pos[j, 2] - pos[i, 2]
            rel[i, j, 0], rel[i, j, 1], rel[i, j, 2] = dx, dy, dz
            rel[j, i, 0], rel[j, i, 1], rel[j, i, 2] = -dx, -dy, -dz
            d = math.sqrt(dx * dx + dy * dy + dz * dz)
            dist[i, j] = d
            dist[j, i] = d
    return rel, dist


@njit(cache=True)
def wall_nearest(points: np.ndarray, center: np.ndarray, half: np.ndarray, lo: np.ndarray,
                 hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each point: the vector to the nearest point of the nearest wall box (centres
    ``center``, half extents ``half``, corners ``lo = center - half``, ``hi``) and the
    signed distance to that box (< 0 inside)."""
    n, m = points.shape[0], lo.shape[0]
    vec = np.empty((n, 3))
    out = np.empty(n)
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
    return vec, out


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
        conj[0], conj[1], conj[2], conj[3] = -q[i, 0], -q[i, 1], -q[i, 2], q[i, 3]
        _hamilton(conj, g, e)
        if e[3] < 0.0:
            for k in range(4):
                e[k] = -e[k]
        s = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
        f = 2.0 * math.atan2(s, e[3]) / s if s > _EPS else 2.0
        for k in range(3):
            out[i, k] = e[k] * f
    return out


@njit(cache=True)
def nearest_neighbours(rel: np.ndarray, dist: np.ndarray, vel: np.ndarray, k: int) -> np.ndarray:
    """The ``k`` nearest other robots of each robot, nearest first (ties by index):
    ``[rel position (3), rel velocity (3), 1]`` each, zero-padded; shape (n, 7 k)."""
    n = dist.shape[0]
    out = np.zeros((n, 7 * k))
    m = min(k, n - 1)
    for i in range(n):
        order = np.argsort(dist[i], kind="mergesort")  # stable; self (inf) sorts last
        for s in range(m):
            j = order[s]
            for a in range(3):
                out[i, 7 * s + a] = rel[i, j, a]
                out[i, 7 * s + 3 + a] = vel[j, a] - vel[i, a]
            out[i, 7 * s + 6] = 1.0
    return out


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
        peak = 0.0
        for r in range(6):
            f = inv[r, 0] * wrenches[i, 0] + inv[r, 1] * wrenches[i, 1] + inv[r, 2] * wrenches[i, 2]
            t = inv[r, 3] * wrenches[i, 3] + inv[r, 4] * wrenches[i, 4] + inv[r, 5] * wrenches[i, 5]
            uf[r], um[r] = f, t
            u[i, r] = f + t
            peak = max(peak, abs(f + t))
        if peak <= 1.0:
            continue
        saturated[i] = True
        peak_m = 0.0
        for r in range(6):
            peak_m = max(peak_m, abs(um[r]))
        if peak_m > 1.0:
            for r in range(6):
                u[i, r] = um[r] / peak_m
            alpha[i], beta[i] = 0.0, 1.0 / peak_m
            continue
        a = 1.0
        for r in range(6):
            if uf[r] > _EPS:
                a = min(a, (1.0 - um[r]) / uf[r])
            elif uf[r] < -_EPS:
                a = min(a, (-1.0 - um[r]) / uf[r])
        a = max(a, 0.0)
        alpha[i] = a
        for r in range(6):
            u[i, r] = min(max(um[r] + a * uf[r], -1.0), 1.0)
    return u, alpha, beta, saturated


@njit(cache=True)
def route_points(positions: np.ndarray, goals: np.ndarray, hatch_x: float, hatch_width: float,
                 hatch_height: float, margin: float, clear_length: float, lateral_tol: float
                 ) -> np.ndarray:
    """Next route waypoint of each robot towards its goal, through the hatch of the
    bulkhead at ``x = hatch_x`` when the goal is across it (the rule of
    :func:`cobot_envs.tasks.terms.route_waypoint`, one row per robot)."""
    n = positions.shape[0]
    out = np.empty((n, 3))
    through = clear_length + 0.25
    for i in range(n):
        px, py, pz = positions[i, 0], positions[i, 1], positions[i, 2]
        side = 1.0 if goals[i, 0] > hatch_x else -1.0
        gap = (px - hatch_x) * side  # > 0 on the goal side
        if gap >= 0.0:
            if gap < clear_length and abs(py) < hatch_width / 2 and abs(pz) < hatch_height / 2:
                out[i, 0], out[i, 1], out[i, 2] = hatch_x + side * through, py, pz
            else:
                out[i, 0], out[i, 1], out[i, 2] = goals[i, 0], goals[i, 1], goals[i, 2]
        elif -gap < margin and math.hypot(py, pz) < lateral_tol:
            out[i, 0], out[i, 1], out[i, 2] = hatch_x + side * through, 0.0, 0.0
        else:  # to the entry point just inside the margin: it then switches
            out[i, 0], out[i, 1], out[i, 2] = hatch_x - side * (margin - 0.15), 0.0, 0.0
    return out


@njit(cache=True)
def state_extent(pos: np.ndarray, vel: np.ndarray, rate: np.ndarray) -> np.ndarray:
    """``[max |v_i|, max |w_i|, min x, min y, min z, max x, max y, max z]`` over all rows
    and components (NaN in either maximum if any velocity or rate is NaN)."""
    out = np.empty(8)
    v = 0.0
    w = 0.0
    for i in range(vel.shape[0]):
        for a in range(3):
            x, y = abs(vel[i, a]), abs(rate[i, a])
            if v == v and (x != x or x > v):  # a NaN, once met, is kept
                v = x
            if w == w and (y != y or y > w):
                w = y
    out[0], out[1] = v, w
    for a in range(3):
        out[2 + a] = np.inf
        out[5 + a] = -np.inf
    for i in range(pos.shape[0]):
        for a in range(3):
            out[2 + a] = min(out[2 + a], pos[i, a])
            out[5 + a] = max(out[5 + a], pos[i, a])
    return out


@njit(cache=True)
def separation_costs(dist: np.ndarray, exempt: np.ndarray, wall_distance: np.ndarray,
                     radius: float, safe_separation: float, wall_clearance: float
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per robot: distance to the nearest robot not ``exempt`` from the pair (inf when
    none), bounding-sphere gap to the nearest wall, and the 0/1 separation and
    clearance violation indicators (``sep < safe_separation``, ``gap < wall_clearance``)."""
    n = dist.shape[0]
    sep, gap = np.empty(n), np.empty(n)
    cost_sep, cost_clear = np.zeros(n), np.zeros(n)
    for i in range(n):
        d = np.inf
        for j in range(n):
            if j != i and not exempt[i, j] and dist[i, j] < d:
                d = dist[i, j]
        sep[i] = d
        gap[i] = wall_distance[i] - radius
        if d < safe_separation:
            cost_sep[i] = 1.0
        if gap[i] < wall_clearance:
            cost_clear[i] = 1.0
    return sep, gap, cost_sep, cost_clear
