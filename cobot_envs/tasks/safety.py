"""The fleet's safety and effort bookkeeping (collisions, separation, clearance, energy).

The per-robot columns of a step (its ``info`` keys, :class:`SafetyColumns`) are declared
once here: the compiled :func:`safety_step` writes its rows at the indices :data:`ROW`
of that declaration, :class:`SafetyMonitor` hands them out by name
(:meth:`SafetyMonitor.columns`), and the environment's ``info`` and its numeric schema
(:mod:`cobot_envs.envs.info_schema`) take their keys from :data:`INFO_COLUMNS`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple, get_type_hints

import numpy as np
from numba import njit

from cobot_envs.tasks.frame_geometry import RobotArrays, WallGeometry
from cobot_envs.tasks.packs import indices


class SafetyColumns(NamedTuple):
    """The per-robot columns of one step's safety table, in row order: each field's name
    is its ``info`` key, its annotation the type of the ``info`` value."""

    cost_collision: float  # 1 on a contact onset of the robot
    cost_separation: float  # 1 closer than safe_separation to another robot
    cost_clearance: float  # 1 nearer than wall_clearance to a wall
    cost: float  # the sum of the cost components above
    agent_collisions: int  # the robot's contact onsets so far
    agent_energy: float  # the robot's energy so far (J)
    energy_step: float  # the robot's energy over the step (J)


#: The column names in row order (the per-robot ``info`` keys of a step).
INFO_COLUMNS: tuple[str, ...] = SafetyColumns._fields
#: Each column's row in the table (``ROW.cost`` ...), as the compiled step reads them.
ROW = indices(SafetyColumns)
#: Each column's name by field (``KEY.agent_collisions == "agent_collisions"``).
KEY = SafetyColumns(*INFO_COLUMNS)
#: Rows of the table.
SAFETY_ROWS = len(INFO_COLUMNS)
#: The cost components (the columns before ``cost``, which is their sum).
COST_COMPONENTS: tuple[str, ...] = INFO_COLUMNS[:ROW.cost]
#: The columns whose ``info`` value is an int.
INT_COLUMNS: tuple[str, ...] = tuple(k for k, t in get_type_hints(SafetyColumns).items() if t is int)
_INT_ROWS = tuple(INFO_COLUMNS.index(k) for k in INT_COLUMNS)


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
        self.table = np.zeros((SAFETY_ROWS, self.n))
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
        table = np.zeros((SAFETY_ROWS, self.n))  # the rows of safety_step
        collision = table[ROW.cost_collision]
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
        #: This step's per-robot columns (rows in :data:`INFO_COLUMNS` order) and cost dict.
        self.table = table
        self.costs = dict(zip(COST_COMPONENTS, table))  # its first rows
        return self.costs

    def columns(self) -> list[dict[str, Any]]:
        """The last step's columns of each robot, keyed by :data:`INFO_COLUMNS` (the
        :data:`INT_COLUMNS` as ints, the others as floats)."""
        rows = self.table.tolist()
        for r in _INT_ROWS:
            rows[r] = [int(v) for v in rows[r]]
        return [dict(zip(INFO_COLUMNS, values)) for values in zip(*rows)]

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


#: Contact kinds summed into ``collisions`` (in this order).
_COLLISION_SUM = ("robot-robot", "robot-wall", "load-wall", "load-load", "robot-load")
#: (kind, impulse key, peak-impulse key) of :meth:`SafetyMonitor.summary`, in its order.
_IMPULSE_KEYS = tuple((k, f"impulse_{k.replace('-', '_')}", f"peak_impulse_{k.replace('-', '_')}")
                      for k in ("robot-robot", "robot-wall", "robot-load", "load-wall",
                                "load-load"))


_CAP = 1e3  # what an infinite distance (no neighbour) reads as in info


@njit(cache=True)
def safety_step(dist: np.ndarray, exempt: np.ndarray, wall_distance: np.ndarray,
                radius: float, safe_separation: float, wall_clearance: float,
                energy_total: np.ndarray, energy_step: np.ndarray,
                agent_collisions: np.ndarray, table: np.ndarray) -> tuple[float, float, float]:
    """One control step of the safety bookkeeping, per robot, into the rows of ``table``
    (:class:`SafetyColumns`, n; rows named by :data:`ROW`): ``cost_collision`` onsets
    (filled by the caller, read here), ``cost_separation`` and ``cost_clearance``
    violations as 0/1 (``sep < safe_separation``, ``gap < wall_clearance``), ``cost``
    their sum, ``agent_collisions`` (``agent_collisions``), ``agent_energy``
    (``energy_total`` after adding ``energy_step`` to it in place), ``energy_step``.

    ``sep`` is the distance to the nearest robot not ``exempt`` from the pair (inf when
    none), ``gap`` the bounding sphere's gap to the nearest wall. Returns the fleet's
    smallest ``sep`` and ``gap`` and its total energy (summed in robot order).
    """
    n = dist.shape[0]
    smin, gmin, energy = np.inf, np.inf, 0.0
    for i in range(n):
        d = np.inf
        for j in range(n):
            if j != i and not exempt[i, j] and dist[i, j] < d:
                d = dist[i, j]
        gap = wall_distance[i] - radius
        smin, gmin = min(smin, d), min(gmin, gap)
        table[ROW.cost_separation, i] = 1.0 if d < safe_separation else 0.0
        table[ROW.cost_clearance, i] = 1.0 if gap < wall_clearance else 0.0
        table[ROW.cost, i] = (table[ROW.cost_collision, i] + table[ROW.cost_separation, i]
                              + table[ROW.cost_clearance, i])
        table[ROW.agent_collisions, i] = agent_collisions[i]
        energy_total[i] += energy_step[i]
        table[ROW.agent_energy, i] = energy_total[i]
        table[ROW.energy_step, i] = energy_step[i]
        energy += energy_total[i]
    return smin, gmin, energy
