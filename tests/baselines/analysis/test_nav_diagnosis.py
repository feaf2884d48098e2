"""``python -m baselines.analysis.nav_diagnosis``: arrivals, final errors and collision kinds."""

import pytest

pytest.importorskip("safetensors")

from agents.policies.learned import WEIGHTS_DIR  # noqa: E402
from baselines.analysis import nav_diagnosis  # noqa: E402


def test_single_robot_policy_arrives_and_is_parked_at_its_goal():
    d = nav_diagnosis.diagnose(WEIGHTS_DIR / "navigation-1.safetensors", 2, 20000, True)
    assert [e["finished"] for e in d.episodes] == [1, 1]
    for e in d.episodes:
        assert e["distance"][0] < 0.1 and e["robot_collisions"] == 0.0 and e["time"] < 40.0
    assert d.moving_moving == d.moving_parked == 0 and d.onset_times == []


def test_other_tasks_are_refused():
    with pytest.raises(ValueError, match="this diagnoses navigation"):
        nav_diagnosis.diagnose(WEIGHTS_DIR / "grasp.safetensors", 1, 0, False)


def test_sensitivity_reads_what_a_linear_policy_acts_on():
    import numpy as np

    from cobot_envs.registry import make_task

    layout = make_task("navigation", n_robots=4).layout
    goal = layout.slices["goal_position"].start
    vel = layout.slices["velocity"].start

    class Linear:  # a = goal vector - 2 * own velocity; blind to the neighbours
        def predict(self, obs):
            a = np.zeros((len(obs), 6))
            a[:, :3] = obs[:, goal:goal + 3] - 2.0 * obs[:, vel:vel + 3]
            return a, None

    obs = np.random.default_rng(1).normal(size=(50, layout.size))
    s = nav_diagnosis.input_sensitivity(Linear(), obs, layout)
    assert s["goal_position"] == pytest.approx(1.0)
    assert s["own_velocity"] == pytest.approx(2.0)
    assert s["nearest_robot_position"] == s["nearest_robot_velocity"] == s["own_position"] == 0.0
    with pytest.raises(ValueError, match="non-empty"):
        nav_diagnosis.input_sensitivity(Linear(), np.zeros((0, layout.size)), layout)


def test_the_shipped_fleet_policy_turns_when_its_nearest_robot_moves():
    obs, policy, task = nav_diagnosis.near_observations(
        WEIGHTS_DIR / "navigation.safetensors", 1, 20000, 1.0)
    s = nav_diagnosis.input_sensitivity(policy, obs, task.layout)
    assert len(obs) > 10 and s["nearest_robot_position"] > 0.05 and s["goal_position"] > 0.05


def test_sensitivity_recomputes_the_collision_course_of_a_moved_neighbour():
    import numpy as np

    from cobot_envs.registry import make_task
    from cobot_envs.tasks.layout import course_into

    layout = make_task("navigation", n_robots=4, course_features=True).layout
    nb, course = layout.slices["neighbors"], layout.slices["neighbor_course"]

    class CourseOnly:  # acts on the nearest robot's closest-approach distance alone
        def predict(self, obs):
            a = np.zeros((len(obs), 6))
            a[:, 0] = obs[:, course.start + 2]
            return a, None

    rng = np.random.default_rng(2)
    obs = np.zeros((40, layout.size))
    obs[:, nb.start:nb.start + 3] = rng.normal(0, 0.5, (40, 3))  # nearest robot, at rest
    obs[:, nb.start + 6] = 1.0
    with pytest.raises(ValueError, match="course_horizon"):
        nav_diagnosis.input_sensitivity(CourseOnly(), obs, layout)
    for row in obs:  # consistent inputs: the block as the env writes it
        course_into(row[nb], 3, 4.0, row[course])
    s = nav_diagnosis.input_sensitivity(CourseOnly(), obs, layout, course_horizon=4.0)
    # at rest the closest approach is the distance itself: moving the robot moves it
    assert 0.2 < s["nearest_robot_position"] <= 1.0 + 1e-9
    assert s["goal_position"] == s["own_velocity"] == s["own_position"] == 0.0
