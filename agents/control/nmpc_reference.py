"""The NMPC's reference over its horizon (:class:`NmpcReference`), validated and stacked."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from cobot_envs.validation import check_finite


@dataclass(frozen=True, eq=False)
class NmpcReference:
    """Reference over the horizon; row ``k`` is at ``t + k dt`` (1 row = setpoint).

    Attributes:
        positions: (H+1, 3) positions of ``P_c`` in the world frame, m.
        quaternions: (H+1, 4) attitudes, scalar-last (x, y, z, w), body to world.
        linear_velocities: (H+1, 3) world-frame velocities of ``P_c``; ``None`` = 0.
        angular_velocities: (H+1, 3) body-frame angular velocities; ``None`` = 0.
    """

    positions: np.ndarray
    quaternions: np.ndarray
    linear_velocities: np.ndarray | None = None
    angular_velocities: np.ndarray | None = None

    @staticmethod
    def hold(position: np.ndarray, quaternion: np.ndarray = (0.0, 0.0, 0.0, 1.0)) -> NmpcReference:
        """A fixed pose setpoint at rest."""
        return NmpcReference(np.asarray(position, dtype=float)[None, :],
                             np.asarray(quaternion, dtype=float)[None, :])

    @staticmethod
    def from_sampler(sampler: object, times: np.ndarray) -> NmpcReference:
        """Sample any reference with ``sample(t)`` returning an object with ``position``,
        ``quaternion``, ``velocity`` and ``angular_velocity`` (body) attributes, e.g.
        the tracker's ``agents.control.reference`` objects, at ``times``."""
        samples = [sampler.sample(float(t)) for t in times]  # type: ignore[attr-defined]
        return NmpcReference(np.array([s.position for s in samples], dtype=float),
                             np.array([s.quaternion for s in samples], dtype=float),
                             np.array([s.velocity for s in samples], dtype=float),
                             np.array([s.angular_velocity for s in samples], dtype=float))

    def stacked(self, n: int) -> np.ndarray:
        """The reference as an (n, 13) array of states, validated and broadcast.

        Raises:
            ValueError: On a wrong shape, a non-finite entry or a zero quaternion.
        """
        parts = []
        for name, width in (("positions", 3), ("quaternions", 4), ("linear_velocities", 3),
                            ("angular_velocities", 3)):
            value = getattr(self, name)
            arr = np.zeros((1, width)) if value is None else np.asarray(value, dtype=float)
            if arr.ndim == 1:
                arr = arr[None, :]
            if arr.ndim != 2 or arr.shape[1] != width or arr.shape[0] not in (1, n):
                raise ValueError(f"NmpcReference.{name} must have shape ({n}, {width}) or "
                                 f"(1, {width}), got {arr.shape}")
            check_finite(f"NmpcReference.{name}", arr)
            parts.append(np.broadcast_to(arr, (n, width)))
        ref = np.concatenate(parts, axis=1)
        norms = np.linalg.norm(ref[:, 3:7], axis=1)
        if np.any(norms < 1e-9):
            raise ValueError("NmpcReference.quaternions has a zero-norm row "
                             f"{int(np.argmin(norms))}")
        ref[:, 3:7] /= norms[:, None]
        return ref


ReferenceLike = NmpcReference | Callable[[np.ndarray], NmpcReference] | object
