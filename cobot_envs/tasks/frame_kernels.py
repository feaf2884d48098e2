"""Compiled per-frame terms every task shares (numba ``njit``): pairs, walls, own state,
neighbours, the hatch route, the safety step and the numerical guard.

The single implementation of each rule (``tests/test_kernels.py`` and
``tests/tasks/`` compare them with independent numpy references written in the
tests). Observation writers take the offsets of their blocks from the task's
:class:`~cobot_envs.tasks.terms.ObsLayout`, route rules their parameters from a
:class:`RouteParams`. Both are declared as NamedTuples and handed to the kernels
packed in small arrays (a NamedTuple argument costs several microseconds of
dispatch per call, an array a fraction of that): a kernel reads field ``f`` of a
pack of ``T`` as ``pack[indices(T).f]``, the index a compile-time constant. Plain
IEEE arithmetic, compiled once per machine.
"""

from __future__ import annotations

import math
from typing import NamedTuple, TypeVar

import numpy as np
from numba import njit

from cobot_envs.geometry import pair_geometry_into, wall_nearest_into

_T = TypeVar("_T")

#: The robots' route parameters (margin from the bulkhead, half length that must clear
#: it, lateral tolerance of the hatch axis; m).
ROUTE_MARGIN, ROUTE_CLEAR_LENGTH, ROUTE_LATERAL_TOL = 0.7, 0.3, 0.08
#: Entries per neighbour in a ``neighbors`` block: rel. position (3), rel. velocity (3), valid.
NEIGHBOUR_SIZE = 7
#: Rows of the per-robot safety table of :func:`safety_step` (the info keys of
#: :data:`cobot_envs.tasks.terms.INFO_COLUMNS`, in order).
COLLISION, SEPARATION, CLEARANCE, COST, AGENT_COLLISIONS, AGENT_ENERGY, ENERGY_STEP = range(7)
SAFETY_ROWS = 7


def indices(cls: type[_T]) -> _T:
    """The NamedTuple class ``cls`` filled with its fields' positions: how a kernel names
    the entries of a pack of ``cls`` (``pack[indices(cls).field]``)."""
    return cls(*range(len(cls._fields)))  # type: ignore[attr-defined]


def pack(values: tuple[float, ...]) -> np.ndarray:
    """A NamedTuple of floats (parameters) as the float64 array a kernel reads."""
    return np.array(values, dtype=float)


class RouteParams(NamedTuple):
    """A hatch route (:func:`route_into`): the bulkhead's hatch (``x``, width, height, m)
    and the route's margin, clear length and lateral tolerance (m)."""

    hatch_x: float
    hatch_width: float
    hatch_height: float
    margin: float
    clear_length: float
    lateral_tol: float


class OwnStateAt(NamedTuple):
    """Starts of the own-state blocks (:data:`cobot_envs.tasks.terms.OWN_STATE_BLOCKS`)."""

    position: int
    velocity: int
    attitude: int
    angular_velocity: int
    wall: int


#: Entry names of the packs the kernels here read.
ROUTE, OWN = indices(RouteParams), indices(OwnStateAt)


@njit(cache=True)
def neighbours_into(rel: np.ndarray, dist: np.ndarray, vel: np.ndarray, k: int, i: int,
                     out: np.ndarray) -> None:
    """Robot ``i``'s block of :func:`nearest_neighbours` into ``out`` (7 k, zeroed)."""
    order = np.argsort(dist[i], kind="mergesort")  # stable; self (inf) sorts last
    for s in range(min(k, dist.shape[0] - 1)):
        j = order[s]
        b = NEIGHBOUR_SIZE * s
        for a in range(3):
            out[b + a] = rel[i, j, a]
            out[b + 3 + a] = vel[j, a] - vel[i, a]
        out[b + 6] = 1.0


@njit(cache=True)
def nearest_neighbours(rel: np.ndarray, dist: np.ndarray, vel: np.ndarray, k: int) -> np.ndarray:
    """The ``k`` nearest other robots of each robot, nearest first (ties by index):
    ``[rel position (3), rel velocity (3), 1]`` each, zero-padded; shape (n, 7 k)."""
    n = dist.shape[0]
    out = np.zeros((n, NEIGHBOUR_SIZE * k))
    for i in range(n):
        neighbours_into(rel, dist, vel, k, i, out[i])
    return out


@njit(cache=True)
def own_state_rows(pos: np.ndarray, vel: np.ndarray, rot: np.ndarray, rate: np.ndarray,
                   wall_vec: np.ndarray, wall_dist: np.ndarray, at: np.ndarray,
                   out: np.ndarray) -> None:
    """The own-state blocks of each robot into ``out`` at the starts ``at`` (a pack of
    :class:`OwnStateAt`, or of a layout NamedTuple that begins with its fields):
    position, velocity, the first two columns of R, body rates, vector and distance to
    the nearest wall."""
    p, v, r, w, d = (at[OWN.position], at[OWN.velocity], at[OWN.attitude],
                     at[OWN.angular_velocity], at[OWN.wall])
    for i in range(pos.shape[0]):
        for a in range(3):
            out[i, p + a] = pos[i, a]
            out[i, v + a] = vel[i, a]
            out[i, r + a] = rot[i, a, 0]
            out[i, r + 3 + a] = rot[i, a, 1]
            out[i, w + a] = rate[i, a]
            out[i, d + a] = wall_vec[i, a]
        out[i, d + 3] = wall_dist[i]


@njit(cache=True)
def route_into(p: np.ndarray, g: np.ndarray, route: np.ndarray, out: np.ndarray) -> None:
    """Next waypoint from ``p`` towards goal ``g`` into ``out`` (3), through the hatch when
    the goal is across the bulkhead (``route``: a pack of :class:`RouteParams`).

    From the wrong side of the bulkhead, farther than ``margin`` from it: the entry
    point (on the module axis, just inside ``margin`` of the bulkhead). Within
    ``margin``: straight through along the axis to ``clear_length`` past the bulkhead
    once within ``lateral_tol`` of the axis (else back to the entry point to line up).
    On the goal side, closer than ``clear_length`` and in line with the opening:
    straight on, so the whole body (half length ``clear_length``) clears the bulkhead
    before turning. Otherwise the goal.
    """
    hatch_x, hatch_width = route[ROUTE.hatch_x], route[ROUTE.hatch_width]
    hatch_height, margin = route[ROUTE.hatch_height], route[ROUTE.margin]
    clear_length, lateral_tol = route[ROUTE.clear_length], route[ROUTE.lateral_tol]
    px, py, pz = p[0], p[1], p[2]
    through = clear_length + 0.25
    side = 1.0 if g[0] > hatch_x else -1.0
    gap = (px - hatch_x) * side  # > 0 on the goal side
    if gap >= 0.0:
        if gap < clear_length and abs(py) < hatch_width / 2 and abs(pz) < hatch_height / 2:
            out[0], out[1], out[2] = hatch_x + side * through, py, pz
        else:
            out[0], out[1], out[2] = g[0], g[1], g[2]
    elif -gap < margin and math.hypot(py, pz) < lateral_tol:
        out[0], out[1], out[2] = hatch_x + side * through, 0.0, 0.0
    else:  # to the entry point just inside the margin: it then switches
        out[0], out[1], out[2] = hatch_x - side * (margin - 0.15), 0.0, 0.0


@njit(cache=True)
def route_points(positions: np.ndarray, goals: np.ndarray, route: np.ndarray) -> np.ndarray:
    """:func:`route_into` of each row (n, 3) of ``positions`` towards ``goals``."""
    n = positions.shape[0]
    out = np.empty((n, 3))
    for i in range(n):
        route_into(positions[i], goals[i], route, out[i])
    return out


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
def frame_geometry(pos: np.ndarray, vel: np.ndarray, rate: np.ndarray, n: int,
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
def safety_step(dist: np.ndarray, exempt: np.ndarray, wall_distance: np.ndarray,
                radius: float, safe_separation: float, wall_clearance: float,
                energy_total: np.ndarray, energy_step: np.ndarray,
                agent_collisions: np.ndarray, table: np.ndarray) -> tuple[float, float, float]:
    """One control step of the safety bookkeeping, per robot, into the rows of ``table``
    (:data:`SAFETY_ROWS`, n): :data:`COLLISION` onsets (filled by the caller, read here),
    :data:`SEPARATION` and :data:`CLEARANCE` violations as 0/1 (``sep <
    safe_separation``, ``gap < wall_clearance``), :data:`COST` their sum,
    :data:`AGENT_COLLISIONS` (``agent_collisions``), :data:`AGENT_ENERGY`
    (``energy_total`` after adding ``energy_step`` to it in place), :data:`ENERGY_STEP`.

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
        table[SEPARATION, i] = 1.0 if d < safe_separation else 0.0
        table[CLEARANCE, i] = 1.0 if gap < wall_clearance else 0.0
        table[COST, i] = table[COLLISION, i] + table[SEPARATION, i] + table[CLEARANCE, i]
        table[AGENT_COLLISIONS, i] = agent_collisions[i]
        energy_total[i] += energy_step[i]
        table[AGENT_ENERGY, i] = energy_total[i]
        table[ENERGY_STEP, i] = energy_step[i]
        energy += energy_total[i]
    return smin, gmin, energy
