"""The robots of a frame as arrays, and the frame's geometry: pairs, walls, the guard.

A :class:`~cobot_envs.tasks.base.Frame` (the world read once per control step)
holds its robots' states as :class:`RobotArrays`, stacked over robots in agent order
(first axis ``n``). Their pair and wall geometry (:class:`WallGeometry`) is computed
once per frame: by the environment, with the numerical guard, in one compiled pass
(:func:`guard_and_geometry`), or on first use. Plus the small vector helpers the tasks
share. Frames: *world* is the station frame of :mod:`cobot_envs.world.station`;
*body* is a robot's body frame (CoM, Fig. 4).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit

from cobot_envs.geometry import (
    pair_geometry,
    pair_geometry_into,
    quat_to_matrices,
    rotvecs_between,
    wall_nearest,
    wall_nearest_into,
)
from cobot_envs.geometry.linalg import vec_norm
from cobot_envs.robots.state import BodyState
from cobot_envs.world.station import Station

# ====================================================================== state arrays


@dataclass
class RobotArrays:
    """States of ``n`` robots stacked in agent order, with their pair and wall geometry.

    The geometry (:meth:`pairs`, :meth:`distances`, :meth:`walls`) is computed from the
    positions on first use and kept; the environment, which computes it for the whole
    frame in one compiled pass, hands it over with :meth:`set_geometry`. The arrays are
    read-only by convention once the geometry is known.
    """

    position: np.ndarray  # (n, 3)
    quaternion: np.ndarray  # (n, 4) xyzw
    rotation: np.ndarray  # (n, 3, 3) world <- body
    velocity: np.ndarray  # (n, 3) world
    angular_velocity: np.ndarray  # (n, 3) body
    _pairs: tuple[np.ndarray, np.ndarray] | None = field(default=None, init=False, repr=False)
    _walls: tuple[WallGeometry, np.ndarray, np.ndarray] | None = field(default=None, init=False,
                                                                       repr=False)

    @staticmethod
    def stack(states: Sequence[BodyState]) -> RobotArrays:
        """Stack :class:`BodyState` objects (rotation with the fast helper)."""
        if not states:
            z = np.zeros((0, 3))
            return RobotArrays(z, np.zeros((0, 4)), np.zeros((0, 3, 3)), z.copy(), z.copy())
        x = np.empty((len(states), 13))
        for i, s in enumerate(states):
            x[i, 0:3], x[i, 3:7] = s.position, s.quaternion
            x[i, 7:10], x[i, 10:13] = s.linear_velocity, s.angular_velocity
        quat = x[:, 3:7]
        return RobotArrays(x[:, 0:3], quat, quat_to_matrices(quat), x[:, 7:10], x[:, 10:13])

    def state(self, i: int) -> BodyState:
        """Robot ``i`` as a :class:`BodyState`."""
        return BodyState(self.position[i], self.quaternion[i], self.velocity[i],
                         self.angular_velocity[i])

    def one(self, i: int) -> RobotArrays:
        """Robot ``i`` alone (views of its rows)."""
        sl = slice(i, i + 1)
        return RobotArrays(self.position[sl], self.quaternion[sl], self.rotation[sl],
                           self.velocity[sl], self.angular_velocity[sl])

    @property
    def n(self) -> int:
        """Number of robots."""
        return int(self.position.shape[0])

    def set_geometry(self, rel: np.ndarray, dist: np.ndarray, walls: WallGeometry,
                     wall_vec: np.ndarray, wall_dist: np.ndarray) -> None:
        """Hand over this frame's geometry computed elsewhere from these positions:
        ``rel`` (n, n, 3) and ``dist`` (n, n) of :func:`pair_geometry`, and ``wall_vec``
        (n, 3), ``wall_dist`` (n) of ``walls.nearest``."""
        n = self.n
        if rel.shape != (n, n, 3) or dist.shape != (n, n) or wall_vec.shape != (n, 3) or \
                wall_dist.shape != (n,):
            raise ValueError(f"RobotArrays.set_geometry: shapes {rel.shape}, {dist.shape}, "
                             f"{wall_vec.shape}, {wall_dist.shape} do not match n={n}")
        self._pairs = (rel, dist)
        self._walls = (walls, wall_vec, wall_dist)

    @classmethod
    def read(cls, position: np.ndarray, quaternion: np.ndarray, rotation: np.ndarray,
             velocity: np.ndarray, angular_velocity: np.ndarray, rel: np.ndarray,
             dist: np.ndarray, walls: WallGeometry, wall_vec: np.ndarray, wall_dist: np.ndarray
             ) -> RobotArrays:
        """The arrays of a frame the environment read, with the geometry it computed from
        these positions (:meth:`set_geometry`'s arguments, of the matching shapes by
        construction: not checked)."""
        robots = cls(position, quaternion, rotation, velocity, angular_velocity)
        robots._pairs = (rel, dist)
        robots._walls = (walls, wall_vec, wall_dist)
        return robots

    def pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """Relative positions ``rel[i, j] = p_j - p_i`` (n, n, 3) and centre distances
        (n, n, inf on the diagonal)."""
        if self._pairs is None:
            self._pairs = pair_geometry(self.position)
        return self._pairs

    def distances(self) -> np.ndarray:
        """(n, n) centre distances, inf on the diagonal (of :meth:`pairs`)."""
        return self.pairs()[1]

    def walls(self, geometry: WallGeometry) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`WallGeometry.nearest` of the positions: vectors to and signed distances
        from the nearest wall."""
        if self._walls is None or self._walls[0] is not geometry:
            self._walls = (geometry, *geometry.nearest(self.position))
        return self._walls[1], self._walls[2]


class FrameMemo:
    """One value per :class:`RobotArrays` object (a pure function of it that a task asks
    for in both ``observe`` and ``score_step``): computed once, kept while the same
    object is asked about."""

    def __init__(self) -> None:
        self._key: RobotArrays | None = None
        self._value: Any = None

    def get(self, r: RobotArrays, compute: Any) -> Any:
        """``compute()`` for ``r``, computed once."""
        if self._key is not r:
            self._key, self._value = r, compute()
        return self._value


# ============================================================================ geometry


def rotvec_between(q: np.ndarray, q_goal: np.ndarray) -> np.ndarray:
    """Rotation vector (body frame of ``q``) taking attitude ``q`` to ``q_goal``; batched."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    q_goal = np.atleast_2d(np.asarray(q_goal, dtype=float))
    if q.shape[0] != q_goal.shape[0] and q.shape[0] != 1 and q_goal.shape[0] != 1:
        raise ValueError(f"rotvec_between needs matching rows, got {q.shape} and {q_goal.shape}")
    if q.shape[0] == 1 and q_goal.shape[0] > 1:
        q = np.repeat(q, q_goal.shape[0], axis=0)
    return rotvecs_between(q, q_goal)  # type: ignore[no-any-return]


def norms(x: np.ndarray) -> np.ndarray:
    """``np.linalg.norm(x, axis=-1)`` (same arithmetic) without its dispatch overhead."""
    return np.sqrt(np.add.reduce(x * x, axis=-1))


def unit(v: np.ndarray) -> np.ndarray:
    """``v / |v|`` (zero stays zero)."""
    n = vec_norm(v)
    return v / n if n > 1e-12 else np.zeros_like(v)


class WallGeometry:
    """Vectorised signed distances to the station's wall boxes (from :class:`Station`)."""

    def __init__(self, station: Station) -> None:
        self.station = station
        self.centers = np.array([b.center for b in station.boxes], dtype=float)
        self.half = np.array([b.half_extents for b in station.boxes], dtype=float)
        self.lo, self.hi = self.centers - self.half, self.centers + self.half

    def nearest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For each point: vector to the nearest wall surface point and its signed distance."""
        return wall_nearest(np.atleast_2d(np.asarray(points, dtype=float)), self.centers,
                            self.half, self.lo, self.hi)

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance of each point to the nearest wall box (< 0 inside one)."""
        return self.nearest(points)[1]


# ============================================================================ compiled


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
def guard_and_geometry(pos: np.ndarray, vel: np.ndarray, rate: np.ndarray, n: int,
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
def guard_and_geometry_many(pos: np.ndarray, vel: np.ndarray, rate: np.ndarray,
                            starts: np.ndarray, n: int, max_speed: float, max_rate: float,
                            lo: np.ndarray, hi: np.ndarray, centers: np.ndarray, half: np.ndarray,
                            wall_lo: np.ndarray, wall_hi: np.ndarray, rel: np.ndarray,
                            dist: np.ndarray, wall_vec: np.ndarray, wall_dist: np.ndarray,
                            codes: np.ndarray) -> None:
    """:func:`guard_and_geometry` of several frames stacked: frame ``b``'s rows are
    ``starts[b]:starts[b + 1]`` (its ``n`` robots first), its geometry goes to ``rel[b]``,
    ``dist[b]``, ``wall_vec[b]``, ``wall_dist[b]`` and its verdict to ``codes[b]``."""
    for b in range(codes.shape[0]):
        s, e = starts[b], starts[b + 1]
        codes[b] = guard_and_geometry(pos[s:e], vel[s:e], rate[s:e], n, max_speed, max_rate, lo,
                                      hi, centers, half, wall_lo, wall_hi, rel[b], dist[b],
                                      wall_vec[b], wall_dist[b])
