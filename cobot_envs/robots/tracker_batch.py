"""The :class:`~cobot_envs.robots.tracker.PoseTracker` step of many robots in one compiled pass.

:func:`tracker_commands` gives, row by row, the rotor commands ``PoseTracker.step(state,
ref).u`` of one tracker model and gains for many (state, reference) pairs: the same laws,
compiled from the same source. :func:`compiled` rebuilds a float-only hot-path function of
:mod:`cobot_envs.robots.laws` / :mod:`cobot_envs.geometry` (``pd_acceleration_fast``,
``so3_moment_fast``, ``rotate_inverse`` and what they call) with its callees compiled
too, so the formulas are written once, in Python; the body force ``F = m R^T p`` is
``m * rotate_inverse(q, p)`` (the tracker's inline form, term for term), the allocation
:func:`~cobot_envs.robots.allocation.allocate_row`. Numba compiles without ``fastmath``, so
the arithmetic is IEEE double in the source's order: the commands equal the tracker's bitwise
(``tests/robots/test_tracker_batch.py``).
"""

from __future__ import annotations

import types
from typing import Any

import numpy as np
from numba import njit
from numba.core.registry import CPUDispatcher

from cobot_envs.geometry import rotate_inverse
from cobot_envs.robots.allocation import allocate_row
from cobot_envs.robots.laws import pd_acceleration_fast, so3_moment_fast
from cobot_envs.robots.tracker import PoseTracker, ReferenceSample


def compiled(func: types.FunctionType) -> CPUDispatcher:
    """``njit`` of ``func`` whose global Python functions are :func:`compiled` as well
    (numba compiles only calls to compiled functions)."""
    scope = dict(func.__globals__)
    for name in func.__code__.co_names:
        callee = scope.get(name)
        if isinstance(callee, types.FunctionType) and callee.__module__.startswith("cobot_envs"):
            scope[name] = compiled(callee)
    clone = types.FunctionType(func.__code__, scope, func.__name__, func.__defaults__,
                               func.__closure__)
    return njit(cache=True)(clone)


_pd = compiled(pd_acceleration_fast)
_so3 = compiled(so3_moment_fast)
_rotate_inverse = compiled(rotate_inverse)


@njit(cache=True)
def _commands(pos: np.ndarray, quat: np.ndarray, vel: np.ndarray, rate: np.ndarray,
              ref: np.ndarray, gains: np.ndarray, exact: bool, mass: float,
              j9: tuple[float, float, float, float, float, float, float, float, float],
              inv: np.ndarray, u: np.ndarray, saturated: np.ndarray) -> int:
    um, uf, w = np.empty(6), np.empty(6), np.empty(6)
    k_x, k_v, k_r, k_w, speed_limit, rate_limit = (gains[0], gains[1], gains[2], gains[3],
                                                   gains[4], gains[5])
    for i in range(pos.shape[0]):
        r = ref[i]
        p, _ex = _pd((pos[i, 0], pos[i, 1], pos[i, 2]), (vel[i, 0], vel[i, 1], vel[i, 2]),
                     (r[0], r[1], r[2]), (r[3], r[4], r[5]), (r[6], r[7], r[8]), k_x, k_v,
                     speed_limit)
        q = (quat[i, 0], quat[i, 1], quat[i, 2], quat[i, 3])
        f = _rotate_inverse(q, p)
        mom, _er, _ew = _so3(q, (rate[i, 0], rate[i, 1], rate[i, 2]),
                             (r[9], r[10], r[11], r[12]), (r[13], r[14], r[15]),
                             (r[16], r[17], r[18]), j9, k_r, k_w, rate_limit, exact)
        w[0], w[1], w[2] = mass * f[0], mass * f[1], mass * f[2]
        w[3], w[4], w[5] = mom[0], mom[1], mom[2]
        for c in range(6):
            if not np.isfinite(w[c]):
                return i
        _a, _b, saturated[i] = allocate_row(inv, w, u[i], um, uf)
    return -1


#: Columns of a reference row: position, velocity, acceleration, quaternion, body rate and
#: body angular acceleration of a :class:`~cobot_envs.robots.tracker.ReferenceSample`.
REFERENCE_WIDTH = 19
#: Each :class:`~cobot_envs.robots.tracker.ReferenceSample` field's columns in a reference row.
REFERENCE_COLUMNS: dict[str, slice] = {
    "position": slice(0, 3), "velocity": slice(3, 6), "acceleration": slice(6, 9),
    "quaternion": slice(9, 13), "angular_velocity": slice(13, 16),
    "angular_acceleration": slice(16, 19)}


def reference_rows(refs: list[Any], out: np.ndarray) -> None:
    """``ReferenceSample`` s into rows (``out``: ``(len(refs), REFERENCE_WIDTH)``)."""
    out[:] = [(*r.position, *r.velocity, *r.acceleration, *r.quaternion, *r.angular_velocity,
               *r.angular_acceleration) for r in refs]


def reference_samples(rows: np.ndarray) -> list[ReferenceSample]:
    """Reference rows (:data:`REFERENCE_COLUMNS`) as ``ReferenceSample`` s, the inverse of
    :func:`reference_rows` (the same floats)."""
    cols = tuple(REFERENCE_COLUMNS.values())
    return [ReferenceSample(*(tuple(r[c]) for c in cols)) for r in rows.tolist()]


def tracker_commands(tracker: PoseTracker, pos: np.ndarray, quat: np.ndarray, vel: np.ndarray,
                     rate: np.ndarray, refs: np.ndarray, u: np.ndarray,
                     saturated: np.ndarray) -> int:
    """Rotor commands of ``tracker``'s model and gains (every row the same tracker config)
    for states (``(m, 3)`` / ``(m, 4)`` rows, body rates) and reference rows
    (:func:`reference_rows`), into ``u`` ``(m, 6)`` and ``saturated`` ``(m,)``. Returns
    ``-1``, or the first row whose wrench is not finite (the tracker raises on it; the rows
    after it are not computed). The step counters of the trackers are the caller's."""
    g = tracker.gains
    gains = np.array((g.k_x, g.k_v, g.k_r, g.k_omega, tracker.speed_limit, tracker.rate_limit))
    return _commands(pos, quat, vel, rate, refs, gains, bool(g.exact_cancellation),
                     tracker._mass, tracker._j9, tracker.model.actuation_inverse, u, saturated)
