"""Compiled observation and scoring of :class:`~cobot_envs.tasks.navigation.NavigationTask`.

The navigation step is the suite's throughput benchmark (``cobot bench envs``),
so its per-frame terms are computed in two compiled passes instead of a few
dozen small numpy operations. They are compositions of the shared row kernels
of :mod:`cobot_envs.tasks.layout` (own state, neighbours) and
:mod:`cobot_envs.tasks.routes` (the route) and take
the frame's geometry (wall distances, pairwise distances of
:class:`~cobot_envs.tasks.frame_geometry.RobotArrays`) as inputs, so nothing is computed
twice. The observation takes its block starts from the task's layout
(:class:`NavigationObsAt`), the scores their weights from the config
(:class:`NavigationWeights`), both packed in arrays
(:mod:`cobot_envs.tasks.packs`); ``tests/tasks/test_navigation_kernels.py``
checks both passes against numpy references written in the test.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from cobot_envs.geometry import norm3, rotvec_into
from cobot_envs.tasks.layout import (
    COURSE_SIZE,
    NEIGHBOUR_SIZE,
    OwnStateAt,
    course_into,
    neighbours_into,
    own_state_rows,
)
from cobot_envs.tasks.packs import indices
from cobot_envs.tasks.phases import Tolerance, within_jit
from cobot_envs.tasks.routes import route_into


class NavigationObsAt(NamedTuple):
    """Block starts of the navigation observation (``NavigationTask.observation_layout``)."""

    position: int
    velocity: int
    attitude: int
    angular_velocity: int
    wall: int
    goal_position: int
    goal_attitude: int
    waypoint: int
    goal_speed: int
    neighbors: int
    time_left: int
    neighbor_course: int = -1  # opt-in (``NavigationConfig.course_features``); -1: absent


class NavigationWeights(NamedTuple):
    """The navigation score's constants: each field the ``NavigationConfig`` field of the
    same name, ``radius`` the robots' bounding radius (``NavigationConfig.weights``)."""

    radius: float
    goal_tolerance: float
    attitude_tolerance: float
    speed_tolerance: float
    attitude_weight: float
    energy_weight: float
    collision_penalty: float
    separation_weight: float
    safe_separation: float
    wall_weight: float
    wall_clearance: float
    approach_weight: float
    approach_distance: float


AT, W = indices(NavigationObsAt), indices(NavigationWeights)
assert NavigationObsAt._fields[:5] == OwnStateAt._fields  # own_state_rows reads the pack


@njit(cache=True)
def navigation_observation(pos: np.ndarray, quat: np.ndarray, rot: np.ndarray,
                           vel: np.ndarray, rate: np.ndarray, wall_vec: np.ndarray,
                           wall_dist: np.ndarray, rel: np.ndarray, dist: np.ndarray,
                           goal_p: np.ndarray, goal_q: np.ndarray, route: np.ndarray, k: int,
                           time_left: float, horizon: float, at: np.ndarray, out: np.ndarray
                           ) -> None:
    """Observations into ``out`` (n, layout size, zeroed) at the block starts ``at`` (a
    pack of :class:`NavigationObsAt`): own
    state, goal minus position, rotation vector to the goal attitude, next route waypoint
    (``route``) minus position, speed and goal distance, ``k`` neighbours, time left and,
    where the layout has the block, the neighbours' collision course
    (:func:`~cobot_envs.tasks.layout.course_into`, closest approach within ``horizon`` s)."""
    n = pos.shape[0]
    own_state_rows(pos, vel, rot, rate, wall_vec, wall_dist, at, out)
    conj, e, way = np.empty(4), np.empty(4), np.empty(3)
    gp, ga, nb = at[AT.goal_position], at[AT.goal_attitude], at[AT.neighbors]
    wp, gs, tl = at[AT.waypoint], at[AT.goal_speed], at[AT.time_left]
    cs = at[AT.neighbor_course]
    for i in range(n):
        row = out[i]
        for a in range(3):
            row[gp + a] = goal_p[i, a] - pos[i, a]
        rotvec_into(quat[i], goal_q[i], conj, e, row[ga:ga + 3])
        route_into(pos[i], goal_p[i], route, way)
        for a in range(3):
            row[wp + a] = way[a] - pos[i, a]
        row[gs] = norm3(vel[i])
        row[gs + 1] = norm3(row[gp:gp + 3])
        if k > 0:
            neighbours_into(rel, dist, vel, k, i, row[nb:nb + NEIGHBOUR_SIZE * k])
            if cs >= 0:
                course_into(row[nb:nb + NEIGHBOUR_SIZE * k], k, horizon,
                            row[cs:cs + COURSE_SIZE * k])
        row[tl] = time_left


@njit(cache=True)
def hinge(x: float, threshold: float) -> float:
    """``max(0, 1 - x / threshold)^2``: 0 beyond ``threshold``, 1 at 0 (a penalty
    shape); a threshold of 0 (or less) is no penalty at all."""
    if threshold <= 0.0:
        return 0.0
    y = max(0.0, 1.0 - x / threshold)
    return y * y


@njit(cache=True)
def navigation_scores(pos: np.ndarray, quat: np.ndarray, vel: np.ndarray,
                      wall_dist: np.ndarray, dist: np.ndarray, goal_p: np.ndarray,
                      goal_q: np.ndarray, prev: np.ndarray, energy: np.ndarray,
                      collision: np.ndarray, w: np.ndarray, out: np.ndarray
                      ) -> tuple[bool, float, float, float, float]:
    """Per robot ``[reward, goal distance, attitude error, at goal (0/1)]`` into ``out``
    (n, 4), the rewards without the team success bonus (the task's Rewards section).

    ``prev`` (n, 3) holds last step's goal distance, attitude error and approach hinge
    ``hinge(nearest distance, approach_distance)`` (NaN on the first step of an episode: no
    progress then) and is updated to this step's;
    ``dist`` is the (n, n) centre distance matrix (inf on the diagonal); ``w`` is the
    pack of the task's :class:`NavigationWeights` (``NavigationConfig.weights``).

    Returns:
        Whether every robot is at its goal, and the sums (in robot order) of the goal
        distances, their maximum, the sum of the attitude errors and the number of
        robots at their goals.
    """
    n = pos.shape[0]
    if prev.shape[0] != n or prev.shape[1] != 3:
        raise ValueError("navigation_scores: prev must be (n, 3): goal distance, attitude "
                         "error, approach hinge")
    at_goal = Tolerance(w[W.goal_tolerance], w[W.attitude_tolerance], w[W.speed_tolerance],
                        np.inf)
    radius, safe, clearance = w[W.radius], w[W.safe_separation], w[W.wall_clearance]
    team, sum_d, max_d, sum_a, count = True, 0.0, -np.inf, 0.0, 0.0
    conj, e, rv, rg = np.empty(4), np.empty(4), np.empty(3), np.empty(3)
    for i in range(n):
        for a in range(3):
            rg[a] = goal_p[i, a] - pos[i, a]
        d = norm3(rg)
        rotvec_into(quat[i], goal_q[i], conj, e, rv)
        angle = norm3(rv)
        speed = norm3(vel[i])
        sep = np.inf
        for j in range(n):
            if dist[i, j] < sep:
                sep = dist[i, j]
        near = hinge(sep, w[W.approach_distance])
        first = prev[i, 0] != prev[i, 0]
        p_d, p_a, p_h = (d, angle, near) if first else (prev[i, 0], prev[i, 1], prev[i, 2])
        out[i, 0] = ((p_d - d) + w[W.attitude_weight] * (p_a - angle)
                     - w[W.energy_weight] * energy[i] - w[W.collision_penalty] * collision[i]
                     - w[W.separation_weight] * hinge(sep, safe)
                     - w[W.wall_weight] * hinge(wall_dist[i] - radius, 2 * clearance))
        if w[W.approach_weight] != 0.0:  # off by default: the rewards above, bit for bit
            out[i, 0] += w[W.approach_weight] * (p_h - near)
        out[i, 1], out[i, 2] = d, angle
        ok = within_jit(d, angle, speed, 0.0, at_goal)
        out[i, 3] = 1.0 if ok else 0.0
        prev[i, 0], prev[i, 1], prev[i, 2] = d, angle, near
        team = team and ok
        sum_d, max_d, sum_a, count = sum_d + d, max(max_d, d), sum_a + angle, count + out[i, 3]
    return team, sum_d, max_d, sum_a, count
