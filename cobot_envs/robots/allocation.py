"""Wrench -> rotor command allocation for the hexarotor (eq. 3 inverted).

``A`` is square and invertible for Table 2, so inside the feasible polytope
``u = A^-1 w`` is the exact (and only) solution.

Saturation rule (torque first, direction preserving)
----------------------------------------------------
Outside the polytope we keep attitude authority first, as a free-flyer must
to stay controllable:

1. ``u_M = A^-1 [0; M]``. If ``max|u_M| > 1`` the torque alone is infeasible:
   it is scaled down along its direction to fit and the force is dropped.
2. Otherwise ``u = u_M + alpha A^-1 [F; 0]`` with the largest ``alpha`` in
   ``[0, 1]`` that keeps every ``|u_i| <= 1`` (closed form, per rotor).

The result always satisfies ``|u_i| <= 1``; force and torque keep their
directions; :class:`Allocation` reports whether it saturated and the scales.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from cobot_envs.geometry import EPS
from cobot_envs.robots.cobot import CobotModel


@dataclass(frozen=True)
class Allocation:
    """Result of :func:`allocate`.

    Attributes:
        u: Rotor commands in [-1, 1]^6.
        saturated: True when the requested wrench was outside the polytope.
        force_scale: Fraction of the requested force that is delivered.
        torque_scale: Fraction of the requested torque that is delivered.
    """

    u: np.ndarray
    saturated: bool
    force_scale: float
    torque_scale: float


def allocate(model: CobotModel, wrench: np.ndarray) -> Allocation:
    """Rotor commands for a body wrench ``[Fx, Fy, Fz, Mx, My, Mz]`` (N, N m).

    Args:
        model: The robot model whose actuation matrix is inverted.
        wrench: Desired body-frame force and torque, shape (6,).

    Returns:
        The :class:`Allocation`; ``A @ result.u == wrench`` whenever not saturated.

    Raises:
        ValueError: If ``wrench`` has the wrong shape or a non-finite entry.
    """
    w = np.asarray(wrench, dtype=float)
    if w.shape != (6,):
        raise ValueError(f"wrench must have shape (6,), got {w.shape}")
    if not np.all(np.isfinite(w)):
        raise ValueError(f"wrench has a non-finite entry at index {int(np.argmax(~np.isfinite(w)))}")
    u, alpha, beta, saturated = allocate_rows(model.actuation_inverse, w[None, :])
    return Allocation(u[0], bool(saturated[0]), float(alpha[0]), float(beta[0]))


def allocate_many(model: CobotModel, wrenches: np.ndarray) -> np.ndarray:
    """Rotor commands of :func:`allocate` for many wrenches at once, rows (n, 6) -> (n, 6).

    The same compiled rule (:func:`allocate_rows`), so row ``i``
    equals ``allocate(model, wrenches[i]).u`` bitwise. Inputs are trusted (finite,
    shape (n, 6)): this is the environments' hot path.
    """
    w = np.ascontiguousarray(wrenches, dtype=float)
    u = np.empty(w.shape)
    allocate_commands(model.actuation_inverse, w, u)
    return u


# ---------------------------------------------------------------- compiled rule (numba)
@njit(cache=True)
def allocate_row(inv: np.ndarray, w: np.ndarray, u: np.ndarray, um: np.ndarray,
                  uf: np.ndarray) -> tuple[float, float, bool]:
    """One row of :func:`allocate_rows` (the saturation rule of this module's docstring)
    into ``u`` (``um``, ``uf``: scratch); returns the force scale, torque scale and
    whether it saturated."""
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
        if uf[r] > EPS:
            a = min(a, (1.0 - um[r]) / uf[r])
        elif uf[r] < -EPS:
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
        alpha[i], beta[i], saturated[i] = allocate_row(inv, wrenches[i], u[i], um, uf)
    return u, alpha, beta, saturated


@njit(cache=True)
def allocate_commands(inv: np.ndarray, wrenches: np.ndarray, u: np.ndarray) -> None:
    """The ``u`` (n, 6) of :func:`allocate_rows` alone, in place (the environments' hot
    path)."""
    um = np.empty(6)
    uf = np.empty(6)
    for i in range(wrenches.shape[0]):
        allocate_row(inv, wrenches[i], u[i], um, uf)


@njit(cache=True)
def allocate_scaled(actions: np.ndarray, scale: np.ndarray, inv: np.ndarray,
                    u: np.ndarray) -> None:
    """:func:`allocate_commands` of the wrenches ``actions * scale`` (rows (n, 6) times
    (6,), the wrench action mode's normalised force and torque), into ``u``."""
    um, uf, w = np.empty(6), np.empty(6), np.empty(6)
    for i in range(actions.shape[0]):
        for r in range(6):
            w[r] = actions[i, r] * scale[r]
        allocate_row(inv, w, u[i], um, uf)
