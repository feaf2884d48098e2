"""``unload`` with ``load_detector="markers"``: goals on each robot's own track of its load."""

from __future__ import annotations

import numpy as np
import pytest

from cobot_envs.envs.conformance import make
from cobot_envs.robots.state import BodyState
from cobot_envs.tasks import detectors, mission


def _goal(env, i: int, load: BodyState, offset: float) -> np.ndarray:
    """The observed ``goal_position`` of robot ``i`` were its goal on ``load``."""
    task = env.task
    p, _ = mission.face_pose(load, task._face_points[0], task.face_normal, offset)
    return p - env.world.robot_state(task.robot_ids[i]).position


def test_unload_goals_come_from_the_prior_until_the_marker_track() -> None:
    pytest.importorskip("cv2")
    env = make("unload", n_loads=1, pick_error=0.05, load_detector="markers", action_mode="wrench")
    obs, _ = env.reset(seed=3)
    task, sl = env.task, env.observation_slices
    det = task.load_detector
    assert det.targets == [0, -1, -1, -1]  # only the approaching robot looks
    truth = env.world.load_state(task.load_ids[0])
    job = task.jobs[0]
    off = float(np.linalg.norm(truth.position - job.pick))
    assert 0.005 < off <= 0.05 * np.sqrt(3) + 1e-9  # the load is off its slot
    offset = task.config.d1 + task.model.radius
    prior = BodyState(job.pick, job.pick_quaternion, np.zeros(3), np.zeros(3))
    o = obs["robot_0"][sl["goal_position"]]
    # not seen yet (parked, looking away): the goal is on the plan's slot pose, not the truth
    assert np.allclose(o, _goal(env, 0, prior, offset), atol=1e-5)
    assert np.linalg.norm(o - _goal(env, 0, truth, offset)) > 0.005
    # the robot put in front of its load: its track moves the goal onto the true load
    env.world.set_body_state(task.robot_ids[0], *mission.face_pose(
        truth, task._face_points[0], task.face_normal, offset))
    for _ in range(30):  # 1 s at 30 Hz: 10 camera frames
        obs, *_ = env.step({a: np.zeros(6, np.float32) for a in env.agents})
    assert det.measurements >= 5 and det.statuses[0] == "tracking"
    truth = env.world.load_state(task.load_ids[0])
    assert job.stage == mission.GRASP  # it was at its D1 pose: the goal is the contact pose
    offset = task.model.radius
    o = obs["robot_0"][sl["goal_position"]]
    assert np.linalg.norm(o - _goal(env, 0, truth, offset)) < 0.02
    assert np.linalg.norm(o - _goal(env, 0, prior, offset)) > 0.005
    env.close()


def test_unload_detector_and_pick_error_are_checked() -> None:
    with pytest.raises(ValueError, match="pick_error"):
        make("unload", pick_error=0.2)
    with pytest.raises(ValueError, match="abstract"):
        detectors.make_estimator("abstract", None)
