"""Compiled rotor kernels (numba ``njit``): command validation, ``A u`` and the energy proxy.

The environments and the world hold rotor commands ``u`` in ``[-1, 1]^6`` per robot;
these kernels check and clip them (:func:`clip_rows`, :func:`clip_live_rows`), turn them into body wrenches
(:func:`rotor_wrenches`, eq. 3, summed in column order: deterministic on every
machine, unlike BLAS) and add the rotor power proxy (:func:`add_rotor_energy`).
:func:`bounded_float32` is the observation side's clip to float32.
"""

from __future__ import annotations

import numpy as np
from numba import njit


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
def clip_live_rows(x: np.ndarray, live: np.ndarray, out: np.ndarray) -> int:
    """:func:`clip_rows` (finiteness only) of the rows where ``live``; the other rows of
    ``out`` are zeroed, whatever ``x`` holds there. Returns the first live row holding a
    non-finite entry (``-1`` when there is none; ``out`` is then complete)."""
    for i in range(x.shape[0]):
        if not live[i]:
            for j in range(x.shape[1]):
                out[i, j] = 0.0
            continue
        for j in range(x.shape[1]):
            v = x[i, j]
            if not (v - v == 0.0):  # NaN or +-inf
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
def held_wrenches(actuation: np.ndarray, u: np.ndarray, bound: float, clipped: np.ndarray,
                  wrench: np.ndarray) -> int:
    """:func:`clip_rows` of rotor commands ``u`` into ``clipped`` then, when every row is
    sound, :func:`rotor_wrenches` of them into ``wrench``; returns ``clip_rows``'s row."""
    bad = clip_rows(u, bound, clipped)
    if bad < 0:
        rotor_wrenches(actuation, clipped, wrench)
    return bad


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
