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

from cobot_envs.robots.cobot import CobotModel

_EPS = 1e-12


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


def _max_scale(base: np.ndarray, delta: np.ndarray) -> float:
    """Largest a in [0, 1] with |base + a delta|_inf <= 1, assuming |base|_inf <= 1."""
    scale = 1.0
    pos = delta > _EPS
    neg = delta < -_EPS
    if np.any(pos):
        scale = min(scale, float(np.min((1.0 - base[pos]) / delta[pos])))
    if np.any(neg):
        scale = min(scale, float(np.min((-1.0 - base[neg]) / delta[neg])))
    return max(0.0, scale)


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
    inv = model.actuation_inverse
    u = inv @ w
    if np.max(np.abs(u)) <= 1.0:
        return Allocation(u, False, 1.0, 1.0)
    u_m = inv[:, 3:] @ w[3:]
    peak_m = float(np.max(np.abs(u_m)))
    if peak_m > 1.0:
        return Allocation(u_m / peak_m, True, 0.0, 1.0 / peak_m)
    u_f = inv[:, :3] @ w[:3]
    alpha = _max_scale(u_m, u_f)
    u = np.clip(u_m + alpha * u_f, -1.0, 1.0)
    return Allocation(u, True, alpha, 1.0)


def allocate_many(model: CobotModel, wrenches: np.ndarray) -> np.ndarray:
    """Rotor commands of :func:`allocate` for many wrenches at once, rows (n, 6) -> (n, 6).

    The same rule and the same arithmetic, batched: row ``i`` equals
    ``allocate(model, wrenches[i]).u`` bitwise (the matrix-vector products are the
    same BLAS calls, the ratio tests the same element-wise operations). Every branch
    is evaluated for every row and the right one selected. Inputs are trusted
    (finite, shape (n, 6)): this is the environments' hot path.
    """
    w = np.ascontiguousarray(wrenches, dtype=float)[:, :, None]
    inv = model.actuation_inverse
    u = np.matmul(inv, w)[:, :, 0]
    u_m = np.matmul(inv[:, 3:], w[:, 3:])[:, :, 0]  # torque alone
    u_f = np.matmul(inv[:, :3], w[:, :3])[:, :, 0]  # force alone
    peak_m = np.abs(u_m).max(axis=1, keepdims=True)
    torque_only = peak_m > 1.0
    # largest alpha in [0, 1] with |u_m + alpha u_f|_inf <= 1 (_max_scale, per row)
    pos, neg = u_f > _EPS, u_f < -_EPS
    ratio = np.empty_like(u_f)
    ratio.fill(np.inf)
    np.divide(np.where(pos, 1.0 - u_m, -1.0 - u_m), u_f, out=ratio, where=pos | neg)
    alpha = np.maximum(np.minimum(ratio.min(axis=1, keepdims=True), 1.0), 0.0)
    mixed = np.minimum(np.maximum(u_m + alpha * u_f, -1.0), 1.0)  # np.clip's arithmetic
    scaled = np.divide(u_m, peak_m, out=np.zeros(u_m.shape), where=torque_only)
    free = np.abs(u).max(axis=1, keepdims=True) <= 1.0
    return np.where(free, u, np.where(torque_only, scaled, mixed))
