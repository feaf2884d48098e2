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

from cobot_envs.kernels import allocate_commands, allocate_rows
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

    The same compiled rule (:func:`cobot_envs.kernels.allocate_rows`), so row ``i``
    equals ``allocate(model, wrenches[i]).u`` bitwise. Inputs are trusted (finite,
    shape (n, 6)): this is the environments' hot path.
    """
    w = np.ascontiguousarray(wrenches, dtype=float)
    u = np.empty(w.shape)
    allocate_commands(model.actuation_inverse, w, u)
    return u
