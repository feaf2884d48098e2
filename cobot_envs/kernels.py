"""Compiled kernels of the environments' per-step hot path (numba ``njit``).

A control step of a fleet env is a few dozen small-array operations (a
handful of robots, 3-vectors and quaternions). In numpy each costs a
microsecond of dispatch whatever its size, which made the Python side of a
step several times slower than the physics engine itself (``cobot bench
envs``). These kernels do the shared per-frame geometry in one compiled
loop each: the state read's frame conversion, rotation matrices, rotation
vectors between attitudes and the saturating allocation (the tasks' per-frame
kernels live beside their terms: :mod:`cobot_envs.tasks.frame_kernels`,
:mod:`cobot_envs.tasks.load_kernels`). They are the single implementation:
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


#: Public name of :func:`_quat_matrix_into` (the task kernels use it).
quat_matrix_into = _quat_matrix_into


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


#: Public name of :func:`_rotvec_into` (the task kernels use it).
rotvec_into = _rotvec_into


@njit(cache=True)
def _log_into(e: np.ndarray, out: np.ndarray) -> None:
    """Rotation vector (3) of unit quaternion ``e`` (x y z w, ``w >= 0``) into ``out``:
    ``2 atan2(|v|, w) v / |v|`` (``2 v`` near the identity)."""
    s = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    f = 2.0 * math.atan2(s, e[3]) / s if s > _EPS else 2.0
    for k in range(3):
        out[k] = e[k] * f


#: Public name of :func:`_log_into` (the task kernels use it).
log_into = _log_into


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


#: Public name of :func:`_mat_vec` (the task kernels use it).
mat_vec = _mat_vec


@njit(cache=True)
def _cross_into(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


#: Public name of :func:`_cross_into` (the task kernels use it).
cross_into = _cross_into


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


#: Public name of :func:`_matrix_quat_into` (the task kernels use it).
matrix_quat_into = _matrix_quat_into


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
def _frame_from_columns_into(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """The rotation matrix (3, 3) with columns ``a``, ``b`` and ``a x b`` into ``out``."""
    for r in range(3):
        out[r, 0] = a[r]
        out[r, 1] = b[r]
    out[0, 2] = a[1] * b[2] - a[2] * b[1]
    out[1, 2] = a[2] * b[0] - a[0] * b[2]
    out[2, 2] = a[0] * b[1] - a[1] * b[0]


#: Public name of :func:`_frame_from_columns_into` (the task kernels use it).
frame_from_columns_into = _frame_from_columns_into


@njit(cache=True)
def frames_from_columns(c1: np.ndarray, c2: np.ndarray, out: np.ndarray) -> None:
    """Rotation matrices (n, 3, 3) into ``out`` with columns ``c1``, ``c2`` and
    ``c1 x c2`` (the arithmetic of :func:`cobot_envs.robots.rotations.cross`)."""
    for i in range(c1.shape[0]):
        _frame_from_columns_into(c1[i], c2[i], out[i])


