"""Compiled observation and scoring of :class:`~cobot_envs.tasks.navigation.NavigationTask`.

The navigation step is the suite's throughput benchmark (``cobot bench envs``),
so its per-frame terms are computed in two compiled passes instead of a few
dozen small numpy operations. They are compositions of the shared row
kernels of :mod:`cobot_envs.kernels` (own state, rotation vectors, route,
neighbours) and take the frame's cached geometry (wall distances, pairwise
distances of :class:`~cobot_envs.tasks.terms.RobotArrays`) as inputs, so
nothing is computed twice and the task's documented formulas stay the single
definition (the task's docstring; ``tests/tasks/test_navigation_kernels.py``
checks both passes against the numpy terms).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from cobot_envs.kernels import (
    ROUTE_CLEAR_LENGTH,
    ROUTE_LATERAL_TOL,
    ROUTE_MARGIN,
    _neighbours_into,
    _rotvec_into,
    _route_into,
    norm3,
    own_state_rows,
)


@njit(cache=True)
def navigation_observation(pos: np.ndarray, quat: np.ndarray, rot: np.ndarray,
                           vel: np.ndarray, rate: np.ndarray, wall_vec: np.ndarray,
                           wall_dist: np.ndarray, rel: np.ndarray, dist: np.ndarray,
                           goal_p: np.ndarray, goal_q: np.ndarray, hatch_x: float,
                           hatch_width: float, hatch_height: float, k: int,
                           time_left: float, out: np.ndarray) -> None:
    """Observations into ``out`` (n, 31 + 7 k, zeroed) in the layout of
    ``NavigationTask.observation_layout``: own state (19), goal minus position, rotation
    vector to the goal attitude, next route waypoint minus position, speed, goal
    distance, ``k`` neighbours, time left."""
    n = pos.shape[0]
    own_state_rows(pos, vel, rot, rate, wall_vec, wall_dist, out)
    conj, e, way = np.empty(4), np.empty(4), np.empty(3)
    for i in range(n):
        row = out[i]
        for a in range(3):
            row[19 + a] = goal_p[i, a] - pos[i, a]
        _rotvec_into(quat[i], goal_q[i], conj, e, row[22:25])
        _route_into(pos[i], goal_p[i], hatch_x, hatch_width, hatch_height, ROUTE_MARGIN,
                    ROUTE_CLEAR_LENGTH, ROUTE_LATERAL_TOL, way)
        for a in range(3):
            row[25 + a] = way[a] - pos[i, a]
        row[28] = norm3(vel[i])
        row[29] = norm3(row[19:22])
        if k > 0:
            _neighbours_into(rel, dist, vel, k, i, row[30:30 + 7 * k])
        row[30 + 7 * k] = time_left


def score_params(config: Any, radius: float) -> np.ndarray:
    """The constants of :func:`navigation_scores` from a ``NavigationConfig``, packed."""
    c = config
    return np.array([radius, c.goal_tolerance, c.attitude_tolerance, c.speed_tolerance,
                     c.attitude_weight, c.energy_weight, c.collision_penalty,
                     c.separation_weight, c.safe_separation, c.wall_clearance], dtype=float)


@njit(cache=True)
def _hinge(x: float, threshold: float) -> float:
    """``max(0, 1 - x / threshold)^2`` (:func:`cobot_envs.tasks.terms.smooth_hinge`); 0 for a
    zero threshold (no margin asked: no penalty)."""
    if threshold <= 0.0:
        return 0.0
    y = max(0.0, 1.0 - x / threshold)
    return y * y


@njit(cache=True)
def navigation_scores(pos: np.ndarray, quat: np.ndarray, vel: np.ndarray,
                      wall_dist: np.ndarray, dist: np.ndarray, goal_p: np.ndarray,
                      goal_q: np.ndarray, prev: np.ndarray, energy: np.ndarray,
                      collision: np.ndarray, params: np.ndarray, out: np.ndarray
                      ) -> tuple[bool, float, float, float, float]:
    """Per robot ``[reward, goal distance, attitude error, at goal (0/1)]`` into ``out``
    (n, 4), the rewards without the team success bonus (the task's Rewards section).

    ``prev`` (n, 2) holds last step's goal distance and attitude error (NaN on the
    first step of an episode: no progress then) and is updated to this step's;
    ``dist`` is the (n, n) centre distance matrix (inf on the diagonal); ``params``
    is :func:`score_params` of the task's config and robot radius.

    Returns:
        Whether every robot is at its goal, and the sums (in robot order) of the goal
        distances, their maximum, the sum of the attitude errors and the number of
        robots at their goals.
    """
    n = pos.shape[0]
    (radius, goal_tolerance, attitude_tolerance, speed_tolerance, attitude_weight, energy_weight,
     collision_penalty, separation_weight, safe_separation, wall_clearance) = (
        params[0], params[1], params[2], params[3], params[4], params[5], params[6], params[7],
        params[8], params[9])
    team, sum_d, max_d, sum_a, count = True, 0.0, -np.inf, 0.0, 0.0
    conj, e, rv, rg = np.empty(4), np.empty(4), np.empty(3), np.empty(3)
    for i in range(n):
        for a in range(3):
            rg[a] = goal_p[i, a] - pos[i, a]
        d = norm3(rg)
        _rotvec_into(quat[i], goal_q[i], conj, e, rv)
        angle = norm3(rv)
        speed = norm3(vel[i])
        sep = np.inf
        for j in range(n):
            if dist[i, j] < sep:
                sep = dist[i, j]
        p_d, p_a = (d, angle) if prev[i, 0] != prev[i, 0] else (prev[i, 0], prev[i, 1])
        out[i, 0] = ((p_d - d) + attitude_weight * (p_a - angle)
                     - energy_weight * energy[i] - collision_penalty * collision[i]
                     - separation_weight * _hinge(sep, safe_separation)
                     - 0.1 * _hinge(wall_dist[i] - radius, 2 * wall_clearance))
        out[i, 1], out[i, 2] = d, angle
        ok = d < goal_tolerance and angle < attitude_tolerance and speed < speed_tolerance
        out[i, 3] = 1.0 if ok else 0.0
        prev[i, 0], prev[i, 1] = d, angle
        team = team and ok
        sum_d, max_d, sum_a, count = sum_d + d, max(max_d, d), sum_a + angle, count + out[i, 3]
    return team, sum_d, max_d, sum_a, count
