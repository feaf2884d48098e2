"""The compiled navigation passes equal the numpy terms they replace, bitwise."""

import numpy as np
import pytest

from cobot_envs.robots.rotations import quat_to_matrices
from cobot_envs.tasks import terms
from cobot_envs.tasks.navigation import NavigationConfig, NavigationTask
from cobot_envs.tasks.navigation_kernels import (
    navigation_observation,
    navigation_scores,
    score_params,
)


def _frame(rng: np.random.Generator, n: int) -> terms.RobotArrays:
    pos = rng.uniform([0.3, -0.9, -0.9], [11.7, 0.9, 0.9], (n, 3))
    if n > 1:  # a pair closer than the safe separation, one robot near the hatch axis
        pos[1] = pos[0] + [0.2, 0.1, 0.0]
    pos[-1] = [5.8, 0.02, -0.03]
    quat = rng.normal(size=(n, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    quat[quat[:, 3] < 0] *= -1
    return terms.RobotArrays(pos, quat, quat_to_matrices(quat), rng.normal(0, 0.2, (n, 3)),
                             rng.normal(0, 0.5, (n, 3)))


def _numpy_observation(task: NavigationTask, m: terms.RobotArrays, time_left: float
                       ) -> np.ndarray:
    """The observation assembled from the numpy terms (the pre-kernel implementation)."""
    k = min(task.config.k_neighbors, task.n - 1)
    rel = task.goal_position - m.position
    att = m.rotation[:, :, :2].transpose(0, 2, 1).reshape(m.n, 6)
    vec, wd = task.walls.nearest(m.position)
    way = terms.route_waypoints(m.position, task.goal_position, task.station) - m.position
    return np.concatenate([m.position, m.velocity, att, m.angular_velocity, vec, wd[:, None],
                           rel, terms.rotvec_between(m.quaternion, task.goal_quaternion), way,
                           terms.norms(m.velocity)[:, None], terms.norms(rel)[:, None],
                           terms.neighbours(m, k), np.full((m.n, 1), time_left)], axis=1)


@pytest.mark.parametrize("n", [1, 2, 5])
def test_observation_matches_numpy_terms(n: int) -> None:
    rng = np.random.default_rng(n)
    task = NavigationTask(NavigationConfig(n_robots=n, region="both"))
    task.goal_position = rng.uniform([6.5, -0.8, -0.8], [11.5, 0.8, 0.8], (n, 3))
    task.goal_quaternion = np.array([terms.random_quaternion(rng, 1.5) for _ in range(n)])
    for _ in range(20):
        m = _frame(rng, n)
        h = task.station.config
        wall_vec, wall_dist = m.walls(task.walls)
        got = np.zeros((n, task.layout.size))
        navigation_observation(m.position, m.quaternion, m.rotation, m.velocity,
                               m.angular_velocity, wall_vec, wall_dist, *_pairs(m),
                               task.goal_position, task.goal_quaternion, h.hatch_x,
                               h.hatch_width, h.hatch_height,
                               min(task.config.k_neighbors, n - 1), 0.25, got)
        want = _numpy_observation(task, m, 0.25)
        assert got.shape == (n, task.layout.size)
        np.testing.assert_array_equal(got, want)


def _pairs(m: terms.RobotArrays) -> tuple[np.ndarray, np.ndarray]:
    dist = m.distances()
    return m.cache["rel"], dist


@pytest.mark.parametrize("n", [1, 3])
def test_scores_match_numpy_terms(n: int) -> None:
    rng = np.random.default_rng(10 + n)
    c = NavigationConfig(n_robots=n)
    task = NavigationTask(c)
    goal_p = rng.uniform([6.5, -0.8, -0.8], [11.5, 0.8, 0.8], (n, 3))
    goal_q = np.array([terms.random_quaternion(rng, 1.5) for _ in range(n)])
    prev = np.full((n, 2), np.nan)
    for step in range(20):
        r = _frame(rng, n)
        if step == 5:  # robot 0 at its goal, still
            r.position[0], r.quaternion[0], r.velocity[0] = goal_p[0], goal_q[0], 0.0
            r.cache.clear()
        energy, collision = rng.uniform(0, 0.01, n), (rng.uniform(size=n) < 0.3) * 1.0
        wall = r.walls(task.walls)[1]
        p0, p1 = prev[:, 0].copy(), prev[:, 1].copy()
        got = np.empty((n, 4))
        team = navigation_scores(r.position, r.quaternion, r.velocity, wall, r.distances(),
                                 goal_p, goal_q, prev, energy, collision,
                                 score_params(c, task.model.radius), got)
        dist = terms.norms(goal_p - r.position)
        angle = terms.norms(terms.rotvec_between(r.quaternion, goal_q))
        if np.isnan(p0[0]):
            p0, p1 = dist, angle
        want = (terms.progress(p0, dist) + c.attitude_weight * terms.progress(p1, angle)
                - c.energy_weight * energy - c.collision_penalty * collision
                - c.separation_weight * terms.smooth_hinge(r.nearest_distance(),
                                                           c.safe_separation)
                - 0.1 * terms.smooth_hinge(wall - task.model.radius, 2 * c.wall_clearance))
        at_goal = (dist < c.goal_tolerance) & (angle < c.attitude_tolerance) & \
            (terms.norms(r.velocity) < c.speed_tolerance)
        np.testing.assert_array_equal(got[:, 0], want)
        np.testing.assert_array_equal(got[:, 1], dist)
        np.testing.assert_array_equal(got[:, 2], angle)
        np.testing.assert_array_equal(got[:, 3] > 0.5, at_goal)
        assert team == (bool(at_goal.all()), sum(dist.tolist()), max(dist.tolist()),
                        sum(angle.tolist()), float(at_goal.sum()))
        np.testing.assert_array_equal(prev, got[:, 1:3])  # updated for the next step
        if step == 5:
            assert got[0, 3] == 1.0
