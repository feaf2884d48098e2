"""Shared building blocks of the tasks: observation pieces, geometry, rewards, safety.

Everything here is a small function or a small class that a task composes;
no task-specific logic. Frames: *world* is the station frame of
:mod:`cobot_envs.world.station`; *body* is a robot's body frame (CoM, Fig. 4).
Arrays are stacked over robots in agent order (first axis ``n``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cobot_envs.kernels import (
    ROUTE_CLEAR_LENGTH,
    ROUTE_LATERAL_TOL,
    ROUTE_MARGIN,
    _route_into,
    matrix_rotvecs,
    nearest_neighbours,
    own_state_rows,
    pair_geometry,
    rotvecs_between,
    route_points,
    safety_step,
    wall_nearest,
)
from cobot_envs.robots.rotations import cross, quat_to_matrices  # noqa: F401 - cross re-exported
from cobot_envs.robots.state import BodyState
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


# ====================================================================== state arrays


@dataclass
class RobotArrays:
    """States of ``n`` robots stacked in agent order, with per-frame cached derived values."""

    position: np.ndarray  # (n, 3)
    quaternion: np.ndarray  # (n, 4) xyzw
    rotation: np.ndarray  # (n, 3, 3) world <- body
    velocity: np.ndarray  # (n, 3) world
    angular_velocity: np.ndarray  # (n, 3) body
    cache: dict[str, object] = field(default_factory=dict, repr=False)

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

    @property
    def n(self) -> int:
        """Number of robots."""
        return int(self.position.shape[0])

    def cached(self, key: str, fn: Callable[[], Any]) -> Any:
        """``fn()`` computed once per frame under ``key``."""
        if key not in self.cache:
            self.cache[key] = fn()
        return self.cache[key]

    def walls(self, geometry: WallGeometry) -> tuple[np.ndarray, np.ndarray]:
        """Cached :meth:`WallGeometry.nearest` of the positions."""
        if "walls" not in self.cache:
            self.cache["walls"] = geometry.nearest(self.position)
        return self.cache["walls"]  # type: ignore[return-value]

    def speeds(self) -> np.ndarray:
        """Cached speed of each robot (m/s)."""
        if "speed" not in self.cache:
            self.cache["speed"] = norms(self.velocity)
        return self.cache["speed"]  # type: ignore[return-value]

    def distances(self) -> np.ndarray:
        """Cached (n, n) centre distances, inf on the diagonal."""
        if "dist" not in self.cache:
            self.cache["rel"], self.cache["dist"] = pair_geometry(self.position)
        return self.cache["dist"]  # type: ignore[return-value]

    def nearest_distance(self, exempt: np.ndarray | None = None) -> np.ndarray:
        """Distance of each robot to its nearest neighbour (inf when alone), ignoring the
        pairs marked in the (n, n) boolean ``exempt`` (e.g. robots holding one load);
        cached when nothing is exempt."""
        if self.n < 2:
            return np.full(self.n, np.inf)
        if exempt is not None and exempt.any():
            return np.where(exempt, np.inf, self.distances()).min(axis=1)
        if "nearest" not in self.cache:
            self.cache["nearest"] = self.distances().min(axis=1)
        return self.cache["nearest"]  # type: ignore[return-value]


def own_state(r: RobotArrays, walls: WallGeometry) -> np.ndarray:
    """The :data:`OWN_STATE_BLOCKS` of every robot, shape (n, 19)."""
    vec, dist = r.walls(walls)
    out = np.empty((r.n, 19))
    own_state_rows(r.position, r.velocity, r.rotation, r.angular_velocity, vec, dist, out)
    return out


# ============================================================================ geometry


def _hamilton_tensor() -> np.ndarray:
    """T with ``(a * b)_i = T_ijk a_j b_k`` for (x, y, z, w) quaternions."""
    t = np.zeros((4, 4, 4))
    basis = np.eye(4)
    for j in range(4):
        for k in range(4):
            ax, ay, az, aw = basis[j]
            bx, by, bz, bw = basis[k]
            t[:, j, k] = (aw * bx + ax * bw + ay * bz - az * by,
                          aw * by - ax * bz + ay * bw + az * bx,
                          aw * bz + ax * by - ay * bx + az * bw,
                          aw * bw - ax * bx - ay * by - az * bz)
    return t


_HAMILTON = _hamilton_tensor()


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of (x, y, z, w) quaternions; batched."""
    return np.einsum("ijk,nj,nk->ni", _HAMILTON, np.atleast_2d(a), np.atleast_2d(b))


def rotvec_between(q: np.ndarray, q_goal: np.ndarray) -> np.ndarray:
    """Rotation vector (body frame of ``q``) taking attitude ``q`` to ``q_goal``; batched."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    q_goal = np.atleast_2d(np.asarray(q_goal, dtype=float))
    if q.shape[0] != q_goal.shape[0] and q.shape[0] != 1 and q_goal.shape[0] != 1:
        raise ValueError(f"rotvec_between needs matching rows, got {q.shape} and {q_goal.shape}")
    if q.shape[0] == 1 and q_goal.shape[0] > 1:
        q = np.repeat(q, q_goal.shape[0], axis=0)
    return rotvecs_between(q, q_goal)  # type: ignore[no-any-return]


def matrix_rotvec(matrices: np.ndarray) -> np.ndarray:
    """Rotation vectors (n, 3) of rotation matrices (n, 3, 3 or one 3x3), compiled
    (:func:`cobot_envs.kernels.matrix_rotvecs`; scipy's ``as_rotvec`` to round-off)."""
    m = np.ascontiguousarray(matrices, dtype=float).reshape(-1, 3, 3)
    out = np.empty((m.shape[0], 3))
    matrix_rotvecs(m, out)
    return out


def quat_from_rotvec(v: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of a rotation vector; batched over the first axis."""
    v = np.atleast_2d(v)
    angle = norms(v)
    half = 0.5 * angle
    k = np.where(angle > 1e-12, np.sin(half) / np.maximum(angle, 1e-12), 0.5)
    return np.concatenate([v * k[:, None], np.cos(half)[:, None]], axis=1)


def norms(x: np.ndarray) -> np.ndarray:
    """``np.linalg.norm(x, axis=-1)`` (same arithmetic) without its dispatch overhead."""
    return np.sqrt(np.add.reduce(x * x, axis=-1))


def random_quaternion(rng: np.random.Generator, max_angle: float) -> np.ndarray:
    """A rotation of uniform random axis and angle in [0, max_angle]."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return quat_from_rotvec(axis * rng.uniform(0.0, max_angle))[0]


def unit(v: np.ndarray) -> np.ndarray:
    """``v / |v|`` (zero stays zero)."""
    n = float(np.linalg.norm(v))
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


def route_waypoint(position: np.ndarray, goal: np.ndarray, station: Station,
                   margin: float = ROUTE_MARGIN,
                   clear_length: float = ROUTE_CLEAR_LENGTH,
                   lateral_tol: float = ROUTE_LATERAL_TOL) -> np.ndarray:
    """Next waypoint towards ``goal`` through the hatch when the goal is across it.

    From the wrong side of the bulkhead, farther than ``margin`` from it: the
    entry point (on the module axis, just inside ``margin`` of the bulkhead). Within
    ``margin``: straight through along the axis to ``clear_length`` past the
    bulkhead once within ``lateral_tol`` of the axis (else back to the entry
    point to line up). On the goal side, closer than ``clear_length`` and in
    line with the opening: straight on, so the whole body (half length
    ``clear_length``) clears the bulkhead before turning. Otherwise the goal.
    """
    c = station.config
    out = np.empty(3)  # one row of route_waypoints, the same compiled rule
    _route_into(np.asarray(position, dtype=float).reshape(3), np.asarray(goal, dtype=float).reshape(3),
                float(c.hatch_x), float(c.hatch_width), float(c.hatch_height), float(margin),
                float(clear_length), float(lateral_tol), out)
    return out


def route_waypoints(positions: np.ndarray, goals: np.ndarray, station: Station,
                    margin: float = ROUTE_MARGIN,
                    clear_length: float = ROUTE_CLEAR_LENGTH,
                    lateral_tol: float = ROUTE_LATERAL_TOL) -> np.ndarray:
    """:func:`route_waypoint` of each row (compiled: :func:`cobot_envs.kernels.route_points`)."""
    c = station.config
    return route_points(np.ascontiguousarray(positions, dtype=float),  # type: ignore[no-any-return]
                        np.ascontiguousarray(goals, dtype=float), float(c.hatch_x),
                        float(c.hatch_width), float(c.hatch_height), float(margin),
                        float(clear_length), float(lateral_tol))


def neighbours(r: RobotArrays, k: int) -> np.ndarray:
    """``k`` nearest other robots of each robot: [rel position (3), rel velocity (3),
    valid (1)] each, world frame, nearest first; zero-padded. Shape (n, 7 k)."""
    if k == 0 or r.n < 2:
        return np.zeros((r.n, 7 * k))
    dist = r.distances()
    return nearest_neighbours(r.cache["rel"], dist, r.velocity, k)  # type: ignore[no-any-return]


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
        if all(float(np.linalg.norm(c - q)) >= spacing for q in pts):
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


# ============================================================================= rewards


def progress(prev: np.ndarray, now: np.ndarray) -> np.ndarray:
    """Potential-based shaping term ``prev - now`` (positive when a distance shrinks)."""
    return np.asarray(prev, dtype=float) - np.asarray(now, dtype=float)


def smooth_hinge(x: np.ndarray, threshold: float) -> np.ndarray:
    """``max(0, 1 - x / threshold)^2``: 0 beyond ``threshold``, 1 at 0 (penalty shape); all 0
    for a zero threshold (no margin asked: no penalty)."""
    x = np.asarray(x, dtype=float)
    if x.size == 0 or threshold <= 0.0 or x.min() >= threshold:
        return np.zeros(x.shape)
    return np.square(np.maximum(0.0, 1.0 - x / threshold))


# ======================================================================== safety stats


@dataclass
class SafetyMonitor:
    """Episode safety and effort metrics of a fleet (the evaluator's columns).

    Collisions are contact *onsets* per body pair (a pair touching over several
    control steps counts once). Separation is centre to centre between robots;
    wall gap is the robot's bounding sphere to the nearest wall surface.

    Attributes:
        n: Number of robots.
        safe_separation: Minimum centre-to-centre distance (m).
        wall_clearance: Minimum bounding-sphere gap to walls (m).
        robot_radius: Bounding radius of a robot (m).
    """

    n: int
    safe_separation: float
    wall_clearance: float
    robot_radius: float
    min_separation: float = math.inf
    min_wall_gap: float = math.inf
    collisions: dict[str, int] = field(default_factory=dict)
    impulse: dict[str, float] = field(default_factory=dict)
    peak_impulse: dict[str, float] = field(default_factory=dict)
    agent_collisions: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    energy: np.ndarray = field(default_factory=lambda: np.zeros(0))
    separation_violation_steps: int = 0
    exempt: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), dtype=bool))
    _touching: set[tuple[int, int]] = field(default_factory=set)

    def __post_init__(self) -> None:
        self._contact_summary = self._contact_metrics()
        self.table = np.zeros((7, self.n))
        self.costs: dict[str, np.ndarray] = {}
        self.energy_total = 0.0  # sum of ``energy`` (robot order)
        self.agent_collisions = np.zeros(self.n, dtype=int)
        self.energy = np.zeros(self.n)
        self.exempt = np.zeros((self.n, self.n), dtype=bool)

    def exempt_group(self, members: Sequence[int], exempt: bool = True) -> None:
        """Exclude (or include again) the pairs within ``members`` from the separation
        check: robots rigidly holding the same load are meant to be close."""
        for i in members:
            for j in members:
                if i != j:
                    self.exempt[i, j] = exempt

    def update(self, robots: RobotArrays, walls: WallGeometry, contacts: Sequence[Any],
               robot_index: dict[int, int], energy: np.ndarray) -> dict[str, np.ndarray]:
        """Fold in one control step; returns per-robot step costs (0/1 indicators).

        Args:
            robots: True robot states.
            walls: Wall geometry for the clearance.
            contacts: ``Contact`` records accumulated over the step.
            robot_index: World robot id -> agent index.
            energy: Energy used by each robot over the step (J).
        """
        table = np.zeros((7, self.n))  # the rows of cobot_envs.kernels.safety_step
        collision = table[0]
        if contacts:
            touching: set[tuple[int, int]] = set()
            for c in contacts:
                kind, pair, imp = c.kind, (c.a, c.b), c.impulse
                touching.add(pair)
                self.impulse[kind] = self.impulse.get(kind, 0.0) + imp
                self.peak_impulse[kind] = max(self.peak_impulse.get(kind, 0.0), imp)
                if pair not in self._touching:
                    self.collisions[kind] = self.collisions.get(kind, 0) + 1
                    for wid in pair:
                        i = robot_index.get(wid)
                        if i is not None:
                            collision[i] = 1.0
                            self.agent_collisions[i] += 1
            self._touching = touching
            self._contact_summary = self._contact_metrics()
        elif self._touching:  # every contact ended: the next one is an onset
            self._touching = set()
        smin, gmin, self.energy_total = safety_step(
            robots.distances(), self.exempt, robots.walls(walls)[1], self.robot_radius,
            self.safe_separation, self.wall_clearance, self.energy, energy,
            self.agent_collisions, table)
        if smin < self.min_separation:
            self.min_separation = smin
        if gmin < self.min_wall_gap:
            self.min_wall_gap = gmin
        #: This step's per-robot columns (:data:`INFO_COLUMNS` order) and cost dict.
        self.table = table
        self.costs = {"cost_collision": collision, "cost_separation": table[1],
                      "cost_clearance": table[2]}
        return self.costs

    @property
    def robot_collisions(self) -> int:
        """Robot-robot plus robot-wall collision onsets so far."""
        return self.collisions.get("robot-robot", 0) + self.collisions.get("robot-wall", 0)

    def summary(self) -> dict[str, float]:
        """Episode metrics (JSON-ready floats)."""
        sep, gap = self.min_separation, self.min_wall_gap
        return {"min_separation": float(sep) if sep < math.inf else _CAP,
                "min_wall_gap": float(gap) if gap < math.inf else _CAP,
                "energy": self.energy_total, **self._contact_summary}

    def _contact_metrics(self) -> dict[str, float]:
        """The contact part of :meth:`summary` (recomputed only when contacts change it)."""
        c = self.collisions
        out = {"collisions": float(sum(c.get(k, 0) for k in _COLLISION_SUM)),
               "robot_collisions": float(c.get("robot-robot", 0) + c.get("robot-wall", 0))}
        impulse, peak = self.impulse, self.peak_impulse
        for kind, impulse_key, peak_key in _IMPULSE_KEYS:
            out[impulse_key] = float(impulse.get(kind, 0.0))
            out[peak_key] = float(peak.get(kind, 0.0))
        return out


#: The info keys of the rows of :attr:`SafetyMonitor.table` (per robot, each step).
INFO_COLUMNS = ("cost_collision", "cost_separation", "cost_clearance", "cost",
                "agent_collisions", "agent_energy", "energy_step")
#: Contact kinds summed into ``collisions`` (in this order).
_COLLISION_SUM = ("robot-robot", "robot-wall", "load-wall", "load-load", "robot-load")
#: (kind, impulse key, peak-impulse key) of :meth:`SafetyMonitor.summary`, in its order.
_IMPULSE_KEYS = tuple((k, f"impulse_{k.replace('-', '_')}", f"peak_impulse_{k.replace('-', '_')}")
                      for k in ("robot-robot", "robot-wall", "robot-load", "load-wall",
                                "load-load"))


_CAP = 1e3  # what an infinite distance (no neighbour) reads as in info
