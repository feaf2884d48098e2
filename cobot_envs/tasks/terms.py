"""Shared building blocks of the tasks: observation layouts, robot arrays, geometry, routes.

Everything here is a small function or a small class that a task composes;
no task-specific logic. Frames: *world* is the station frame of
:mod:`cobot_envs.world.station`; *body* is a robot's body frame (CoM, Fig. 4).
Arrays are stacked over robots in agent order (first axis ``n``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from cobot_envs.geometry import (
    pair_geometry,
    quat_from_rotvec,
    quat_to_matrices,
    rotvecs_between,
    wall_nearest,
)
from cobot_envs.geometry.linalg import vec_norm
from cobot_envs.robots.state import BodyState
from cobot_envs.tasks.frame_kernels import (
    NEIGHBOUR_SIZE,
    ROUTE_CLEAR_LENGTH,
    ROUTE_LATERAL_TOL,
    ROUTE_MARGIN,
    OwnStateAt,
    RouteParams,
    own_state_rows,
    route_into,
)
from cobot_envs.world.station import Station

# =============================================================== observation layout


class ObsLayout:
    """An ordered list of named observation blocks: ``name -> slice`` of a flat vector.

    Consumers (policies, wrappers) index observations only through
    :attr:`slices` (no magic indices); :meth:`table` renders the docstring table.
    """

    def __init__(self, blocks: Sequence[tuple[str, int, str]]) -> None:
        self.blocks = tuple((str(n), int(s), str(d)) for n, s, d in blocks)
        names = [b[0] for b in self.blocks]
        if len(set(names)) != len(names):
            raise ValueError(f"duplicate observation block names: {names}")
        self.slices: dict[str, slice] = {}
        start = 0
        for name, size, _ in self.blocks:
            self.slices[name] = slice(start, start + size)
            start += size
        self.size = start
        self._offsets: dict[type, np.ndarray] = {}

    def offsets(self, at: type[NamedTuple]) -> np.ndarray:
        """The starts of the blocks named by the fields of the NamedTuple class ``at``, in
        its field order, as the int64 pack a compiled kernel reads (``pack[indices(at).f]``,
        :func:`~cobot_envs.tasks.frame_kernels.indices`): no literal offsets in kernels. A
        field with a default (e.g. ``-1``) may be absent from the layout. Computed once per
        class."""
        if at in self._offsets:
            return self._offsets[at]
        defaults: dict[str, Any] = at._field_defaults
        starts = []
        for name in at._fields:
            if name in self.slices:
                starts.append(self.slices[name].start)
            elif name in defaults:
                starts.append(int(defaults[name]))
            else:
                raise ValueError(f"{at.__name__} needs the observation block {name!r}; "
                                 f"the layout has {list(self.slices)}")
        self._offsets[at] = np.array(starts, dtype=np.int64)
        return self._offsets[at]

    def split(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """The named views of one observation vector (or a batch, last axis)."""
        return {name: obs[..., sl] for name, sl in self.slices.items()}

    def table(self) -> str:
        """A Markdown table of the blocks (for docs)."""
        rows = ["| slice | name | size | meaning |", "|---|---|---|---|"]
        for name, size, doc in self.blocks:
            sl = self.slices[name]
            rows.append(f"| {sl.start}:{sl.stop} | {name} | {size} | {doc} |")
        return "\n".join(rows)


#: The robot's own state, first block of every task's observation.
OWN_STATE_BLOCKS: tuple[tuple[str, int, str], ...] = (
    ("position", 3, "own position, world frame (m)"),
    ("velocity", 3, "own linear velocity, world frame (m/s)"),
    ("attitude", 6, "first two columns of own rotation matrix R (world <- body)"),
    ("angular_velocity", 3, "own body rates (rad/s)"),
    ("wall", 4, "vector to the nearest wall point, world frame (m), and its distance"),
)
_OWN_LAYOUT = ObsLayout(OWN_STATE_BLOCKS)  # the layout of :func:`own_state`


def tail_blocks(k: int) -> list[tuple[str, int, str]]:
    """The blocks every task ends with: ``k`` nearest neighbours and the time left."""
    return [("neighbors", NEIGHBOUR_SIZE * k, "k nearest robots: rel. position, rel. velocity, valid"),
            ("time_left", 1, "fraction of the episode time left")]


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
    for in both ``observe`` and ``evaluate``): computed once, kept while the same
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


def random_quaternion(rng: np.random.Generator, max_angle: float) -> np.ndarray:
    """A rotation of uniform random axis and angle in [0, max_angle]."""
    axis = rng.normal(size=3)
    axis /= vec_norm(axis)
    return quat_from_rotvec(axis * rng.uniform(0.0, max_angle))[0]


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


def own_state(robots: RobotArrays, walls: WallGeometry) -> np.ndarray:
    """The own-state blocks (:data:`OWN_STATE_BLOCKS`) of every robot, (n, 19): what a new
    task's observation starts with (the compiled
    :func:`~cobot_envs.tasks.frame_kernels.own_state_rows` on a layout of just those blocks)."""
    wall_vec, wall_dist = robots.walls(walls)
    out = np.empty((robots.position.shape[0], _OWN_LAYOUT.size))
    own_state_rows(robots.position, robots.velocity, robots.rotation, robots.angular_velocity,
                   wall_vec, wall_dist, _OWN_LAYOUT.offsets(OwnStateAt), out)
    return out


def route_params(station: Station, margin: float = ROUTE_MARGIN,
                 clear_length: float = ROUTE_CLEAR_LENGTH,
                 lateral_tol: float = ROUTE_LATERAL_TOL) -> RouteParams:
    """The hatch route of ``station`` (:func:`~cobot_envs.tasks.frame_kernels.route_into`)
    with the given margin, clear length and lateral tolerance (default: a robot's)."""
    c = station.config
    return RouteParams(float(c.hatch_x), float(c.hatch_width), float(c.hatch_height),
                       float(margin), float(clear_length), float(lateral_tol))


#: A carried load's route: margin from the bulkhead, the formation's half length along
#: the module axis (what must clear the bulkhead; also the hatch corridor's base) and
#: the lateral tolerance of the hatch axis (m).
LOAD_ROUTE_MARGIN, LOAD_CLEAR_LENGTH, LOAD_ROUTE_LATERAL_TOL = 1.3, 0.85, 0.06


def load_route(station: Station) -> RouteParams:
    """:func:`route_params` of a carried load (transport, unload)."""
    return route_params(station, LOAD_ROUTE_MARGIN, LOAD_CLEAR_LENGTH, LOAD_ROUTE_LATERAL_TOL)


def route_waypoint(position: np.ndarray, goal: np.ndarray, route: np.ndarray) -> np.ndarray:
    """Next waypoint from ``position`` towards ``goal`` through the hatch when the goal is
    across the bulkhead (the rule of :func:`~cobot_envs.tasks.frame_kernels.route_into`;
    ``route``: a :func:`~cobot_envs.tasks.frame_kernels.pack` of :class:`RouteParams`)."""
    out = np.empty(3)
    route_into(np.asarray(position, dtype=float).reshape(3),
               np.asarray(goal, dtype=float).reshape(3), route, out)
    return out


def sample_separated(rng: np.random.Generator, n: int, low: np.ndarray, high: np.ndarray,
                     spacing: float, tries: int = 400) -> np.ndarray:
    """``n`` random points in the box [low, high], pairwise at least ``spacing`` apart.

    Uniform rejection sampling first; when the box is crowded (it gives up
    after ``tries`` rejections) the points are drawn instead from the cubic
    lattice of pitch ``spacing`` (the one :func:`grid_capacity` counts),
    shuffled, with a random offset. Raises if the lattice cannot hold them.
    """
    low, high = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
    pts: list[np.ndarray] = []
    misses = 0
    while len(pts) < n and misses < tries:
        c = rng.uniform(low, high)
        if all(vec_norm(c - q) >= spacing for q in pts):
            pts.append(c)
        else:
            misses += 1
    if len(pts) == n:
        return np.array(pts)
    span = np.maximum(high - low, 0.0)
    counts = np.floor(span / spacing + 1e-9).astype(int) + 1
    if int(np.prod(counts)) < n:
        raise ValueError(f"could not place {n} points {spacing} m apart in the box "
                         f"{np.round(low, 2).tolist()}..{np.round(high, 2).tolist()}")
    slack = span - (counts - 1) * spacing
    origin = low + rng.uniform(0.0, 1.0, 3) * slack
    grid = np.stack(np.meshgrid(*[np.arange(k) for k in counts], indexing="ij"), axis=-1)
    lattice = origin + grid.reshape(-1, 3) * spacing
    return lattice[rng.permutation(len(lattice))[:n]]


def grid_capacity(low: np.ndarray, high: np.ndarray, spacing: float) -> int:
    """Points of a cubic grid of pitch ``spacing`` that fit the box (a packing bound)."""
    span = np.maximum(np.asarray(high) - np.asarray(low), 0.0)
    return int(np.prod(np.floor(span / spacing + 1e-9) + 1))


#: The info keys of the rows of :attr:`cobot_envs.tasks.safety.SafetyMonitor.table`
#: (per robot, each step; the rows of :func:`~cobot_envs.tasks.frame_kernels.safety_step`).
INFO_COLUMNS = ("cost_collision", "cost_separation", "cost_clearance", "cost",
                "agent_collisions", "agent_energy", "energy_step")
