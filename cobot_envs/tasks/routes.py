"""The hatch route: the next waypoint of a robot or a carried load towards its goal.

A goal across the bulkhead is reached through the hatch: :func:`route_into` (compiled,
the single implementation of the rule; ``tests/tasks/test_shared.py`` and the task
kernel tests check it) gives the next waypoint from the route's parameters
(:class:`RouteParams`, handed to kernels as a pack, :mod:`cobot_envs.tasks.packs`):
the station's hatch and the margin, clear length and lateral tolerance of what is
routed (a robot's by default, a carried load's with :func:`load_route`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from cobot_envs.tasks.packs import indices
from cobot_envs.world.station import Station

#: The robots' route parameters (margin from the bulkhead, half length that must clear
#: it, lateral tolerance of the hatch axis; m).
ROUTE_MARGIN, ROUTE_CLEAR_LENGTH, ROUTE_LATERAL_TOL = 0.7, 0.3, 0.08


class RouteParams(NamedTuple):
    """A hatch route (:func:`route_into`): the bulkhead's hatch (``x``, width, height, m)
    and the route's margin, clear length and lateral tolerance (m)."""

    hatch_x: float
    hatch_width: float
    hatch_height: float
    margin: float
    clear_length: float
    lateral_tol: float


#: Entry names of the route pack.
ROUTE = indices(RouteParams)


def route_params(station: Station, margin: float = ROUTE_MARGIN,
                 clear_length: float = ROUTE_CLEAR_LENGTH,
                 lateral_tol: float = ROUTE_LATERAL_TOL) -> RouteParams:
    """The hatch route of ``station`` (:func:`route_into`)
    with the given margin, clear length and lateral tolerance (default: a robot's)."""
    c = station.config
    return RouteParams(hatch_x=float(c.hatch_x), hatch_width=float(c.hatch_width),
                       hatch_height=float(c.hatch_height), margin=float(margin),
                       clear_length=float(clear_length), lateral_tol=float(lateral_tol))


#: A carried load's route: margin from the bulkhead, the formation's half length along
#: the module axis (what must clear the bulkhead; also the hatch corridor's base) and
#: the lateral tolerance of the hatch axis (m).
LOAD_ROUTE_MARGIN, LOAD_CLEAR_LENGTH, LOAD_ROUTE_LATERAL_TOL = 1.3, 0.85, 0.06


def load_route(station: Station) -> RouteParams:
    """:func:`route_params` of a carried load (transport, unload)."""
    return route_params(station, LOAD_ROUTE_MARGIN, LOAD_CLEAR_LENGTH, LOAD_ROUTE_LATERAL_TOL)


def route_waypoint(position: np.ndarray, goal: np.ndarray, route: np.ndarray) -> np.ndarray:
    """Next waypoint from ``position`` towards ``goal`` through the hatch when the goal is
    across the bulkhead (the rule of :func:`route_into`;
    ``route``: a :func:`~cobot_envs.tasks.packs.pack` of :class:`RouteParams`)."""
    out = np.empty(3)
    route_into(np.asarray(position, dtype=float).reshape(3),
               np.asarray(goal, dtype=float).reshape(3), route, out)
    return out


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
