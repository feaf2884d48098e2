"""The compiled navigation passes equal numpy references written here, bitwise."""


import numpy as np
import pytest

from cobot_envs.geometry import quat_to_matrices
from cobot_envs.tasks import frame_geometry, routes, sampling
from cobot_envs.tasks.navigation import NavigationConfig, NavigationTask
from cobot_envs.tasks.navigation_kernels import (
    NavigationObsAt,
    hinge,
    navigation_observation,
    navigation_scores,
)
from cobot_envs.tasks.packs import pack
from tests.tasks.references import neighbours, own_state, route


def _frame(rng: np.random.Generator, n: int) -> frame_geometry.RobotArrays:
    pos = rng.uniform([0.3, -0.9, -0.9], [11.7, 0.9, 0.9], (n, 3))
    if n > 1:  # a pair closer than the safe separation, one robot near the hatch axis
        pos[1] = pos[0] + [0.2, 0.1, 0.0]
    pos[-1] = [5.8, 0.02, -0.03]
    quat = rng.normal(size=(n, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    quat[quat[:, 3] < 0] *= -1
    return frame_geometry.RobotArrays(pos, quat, quat_to_matrices(quat), rng.normal(0, 0.2, (n, 3)),
                             rng.normal(0, 0.5, (n, 3)))


def _numpy_course(nb: np.ndarray, k: int, horizon: float) -> np.ndarray:
    """Closing speed, time and distance of the closest approach per neighbour, in numpy."""
    blocks = nb.reshape(nb.shape[0], k, 7)
    r, v, valid = blocks[..., :3], blocks[..., 3:6], blocks[..., 6:] > 0
    rv, vv = (r * v).sum(-1), (v * v).sum(-1)
    dist = np.sqrt((r * r).sum(-1))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(vv > 0, np.clip(-rv / vv, 0.0, horizon), 0.0)
        closing = np.where(dist > 0, -rv / dist, 0.0)
    miss = np.sqrt(np.square(r + v * t[..., None]).sum(-1))
    return np.where(valid, np.stack([closing, t, miss], -1), 0.0).reshape(nb.shape[0], 3 * k)


def _numpy_observation(task: NavigationTask, m: frame_geometry.RobotArrays, time_left: float
                       ) -> np.ndarray:
    """The observation assembled in numpy (the task's Observation Space)."""
    rel = task.goal_position - m.position
    r = routes.route_params(task.station)
    way = np.array([route(p, g, r) for p, g in zip(m.position, task.goal_position)])
    nb = neighbours(m, task.k)
    course = ([_numpy_course(nb, task.k, task.config.course_horizon)]
              if task.config.course_features and task.k else [])
    return np.concatenate([own_state(m, task.walls), rel,
                           frame_geometry.rotvec_between(m.quaternion, task.goal_quaternion),
                           way - m.position, frame_geometry.norms(m.velocity)[:, None],
                           frame_geometry.norms(rel)[:, None], nb,
                           np.full((m.n, 1), time_left)] + course, axis=1)


@pytest.mark.parametrize("n,course", [(1, False), (2, False), (5, False), (1, True), (2, True),
                                      (5, True)])
def test_observation_matches_numpy_terms(n: int, course: bool) -> None:
    rng = np.random.default_rng(n)
    task = NavigationTask(NavigationConfig(n_robots=n, region="both", course_features=course,
                                           course_horizon=2.5))
    assert ("neighbor_course" in task.layout.slices) == (course and n > 1)
    task.goal_position = rng.uniform([6.5, -0.8, -0.8], [11.5, 0.8, 0.8], (n, 3))
    task.goal_quaternion = np.array([sampling.random_quaternion(rng, 1.5) for _ in range(n)])
    for _ in range(20):
        m = _frame(rng, n)
        wall_vec, wall_dist = m.walls(task.walls)
        got = np.zeros((n, task.layout.size))
        navigation_observation(m.position, m.quaternion, m.rotation, m.velocity,
                               m.angular_velocity, wall_vec, wall_dist, *m.pairs(),
                               task.goal_position, task.goal_quaternion,
                               pack(routes.route_params(task.station)), task.k, 0.25,
                               task.config.course_horizon, task.layout.offsets(NavigationObsAt),
                               got)
        want = _numpy_observation(task, m, 0.25)
        assert got.shape == (n, task.layout.size)
        np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("n,approach", [(1, 0.0), (3, 0.0), (3, 5.0)])
def test_scores_match_numpy_terms(n: int, approach: float) -> None:
    rng = np.random.default_rng(10 + n)
    c = NavigationConfig(n_robots=n, approach_weight=approach, approach_distance=1.2)
    task = NavigationTask(c)
    goal_p = rng.uniform([6.5, -0.8, -0.8], [11.5, 0.8, 0.8], (n, 3))
    goal_q = np.array([sampling.random_quaternion(rng, 1.5) for _ in range(n)])
    prev = np.full((n, 3), np.nan)
    for step in range(20):
        r = _frame(rng, n)
        if step == 5:  # robot 0 at its goal, still
            r.position[0], r.quaternion[0], r.velocity[0] = goal_p[0], goal_q[0], 0.0
            r = frame_geometry.RobotArrays(r.position, r.quaternion, quat_to_matrices(r.quaternion),
                                  r.velocity, r.angular_velocity)
        energy, collision = rng.uniform(0, 0.01, n), (rng.uniform(size=n) < 0.3) * 1.0
        wall = r.walls(task.walls)[1]
        p0, p1, p2 = prev[:, 0].copy(), prev[:, 1].copy(), prev[:, 2].copy()
        got = np.empty((n, 4))
        team = navigation_scores(r.position, r.quaternion, r.velocity, wall, r.distances(),
                                 goal_p, goal_q, prev, energy, collision,
                                 c.weights(task.model.radius), got)
        dist = frame_geometry.norms(goal_p - r.position)
        angle = frame_geometry.norms(frame_geometry.rotvec_between(r.quaternion, goal_q))
        nearest = r.distances().min(axis=1)
        near = np.square(np.maximum(0.0, 1.0 - nearest / c.approach_distance))
        if np.isnan(p0[0]):
            p0, p1, p2 = dist, angle, near
        want = ((p0 - dist) + c.attitude_weight * (p1 - angle)
                - c.energy_weight * energy - c.collision_penalty * collision
                - c.separation_weight * np.square(np.maximum(0.0, 1.0 - nearest
                                                             / c.safe_separation))
                - c.wall_weight * np.square(np.maximum(
                    0.0, 1.0 - (wall - task.model.radius) / (2 * c.wall_clearance))))
        if approach:
            want = want + approach * (p2 - near)
        at_goal = (dist < c.goal_tolerance) & (angle < c.attitude_tolerance) & \
            (frame_geometry.norms(r.velocity) < c.speed_tolerance)
        np.testing.assert_array_equal(got[:, 0], want)
        np.testing.assert_array_equal(got[:, 1], dist)
        np.testing.assert_array_equal(got[:, 2], angle)
        np.testing.assert_array_equal(got[:, 3] > 0.5, at_goal)
        assert team == (bool(at_goal.all()), sum(dist.tolist()), max(dist.tolist()),
                        sum(angle.tolist()), float(at_goal.sum()))
        np.testing.assert_array_equal(prev[:, :2], got[:, 1:3])  # updated for the next step
        np.testing.assert_array_equal(prev[:, 2], near)
        if step == 5:
            assert got[0, 3] == 1.0


def test_course_of_a_head_on_pair_a_passing_pair_and_a_receding_pair() -> None:
    c = NavigationConfig(n_robots=2, course_features=True, course_horizon=4.0)
    task = NavigationTask(c)
    task.goal_position = np.array([[8.0, 0.0, 0.0], [9.0, 0.0, 0.0]])
    task.goal_quaternion = np.tile([0.0, 0.0, 0.0, 1.0], (2, 1))
    sl = task.layout.slices["neighbor_course"]
    for v1, want in [([-0.5, 0.0, 0.0], [0.5, 2.0, 0.0]),   # head on: meet in 2 s
                     ([-0.5, 0.5, 0.0], [0.5, 1.0, np.sqrt(0.5)]),  # passing 0.71 m apart
                     ([0.5, 0.0, 0.0], [-0.5, 0.0, 1.0]),   # receding: now is closest
                     ([-0.1, 0.0, 0.0], [0.1, 4.0, 0.6])]:  # beyond the horizon: 4 s on
        pos = np.array([[7.0, 0.0, 0.0], [8.0, 0.0, 0.0]])
        quat = np.tile([0.0, 0.0, 0.0, 1.0], (2, 1))
        m = frame_geometry.RobotArrays(pos, quat, quat_to_matrices(quat),
                                       np.array([[0.0, 0.0, 0.0], v1]), np.zeros((2, 3)))
        wall_vec, wall_dist = m.walls(task.walls)
        got = np.zeros((2, task.layout.size))
        navigation_observation(m.position, m.quaternion, m.rotation, m.velocity,
                               m.angular_velocity, wall_vec, wall_dist, *m.pairs(),
                               task.goal_position, task.goal_quaternion,
                               pack(routes.route_params(task.station)), task.k, 1.0,
                               c.course_horizon, task.layout.offsets(NavigationObsAt), got)
        np.testing.assert_allclose(got[0, sl], want, atol=1e-12)
        np.testing.assert_allclose(got[1, sl], want, atol=1e-12)  # the pair's other view
    with pytest.raises(ValueError, match="course_features must be a bool"):
        NavigationConfig(course_features="yes")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="course_horizon"):
        NavigationConfig(course_horizon=-1.0)


def test_hinge_is_a_square_ramp_and_off_at_a_zero_threshold() -> None:
    assert hinge(0.0, 0.6) == 1.0 and hinge(0.6, 0.6) == 0.0 and hinge(0.9, 0.6) == 0.0
    assert hinge(0.3, 0.6) == 0.25
    assert hinge(0.0, 0.0) == 0.0 and hinge(-1.0, 0.0) == 0.0  # no division by zero
    task = NavigationTask(NavigationConfig(n_robots=2, safe_separation=0.0, wall_clearance=0.0,
                                           spacing=0.75))
    r = _frame(np.random.default_rng(0), 2)
    out = np.empty((2, 4))
    navigation_scores(r.position, r.quaternion, r.velocity, r.walls(task.walls)[1],
                      r.distances(), r.position.copy(), r.quaternion.copy(),
                      np.full((2, 3), np.nan), np.zeros(2), np.zeros(2),
                      task.config.weights(task.model.radius), out)
    np.testing.assert_array_equal(out[:, 0], 0.0)  # at the goals, no penalty of any kind
    with pytest.raises(ValueError, match="prev must be"):
        navigation_scores(r.position, r.quaternion, r.velocity, r.walls(task.walls)[1],
                          r.distances(), r.position.copy(), r.quaternion.copy(),
                          np.full((2, 2), np.nan), np.zeros(2), np.zeros(2),
                          task.config.weights(task.model.radius), out)
