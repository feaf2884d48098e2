"""``load_detector="markers"``: the marker pipeline as the cargo tasks' load observation."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from cobot_envs.envs.conformance import make
from cobot_envs.tasks import detectors


def test_marker_detector_fills_the_abstract_layout_with_the_tracked_pose() -> None:
    pytest.importorskip("cv2")
    from agents.policies.approach import ApproachPolicy

    env = make("approach", n_robots=1, load_detector="markers")
    abstract = make("approach", n_robots=1)
    assert env.observation_space("robot_0") == abstract.observation_space("robot_0")
    assert env.observation_slices == abstract.observation_slices
    obs, _ = env.reset(seed=4)
    policy = ApproachPolicy(env)
    for _ in range(90):  # 1.5 s: 15 camera frames
        obs, *_ = env.step({a: policy.act(o, a) for a, o in obs.items()})
    det = env.task.load_detector
    assert det.statuses == ["tracking"] and det.measurements >= 12
    sl = env.observation_slices
    o = obs["robot_0"]
    assert o[sl["detected"]][0] == 1.0
    # the observed relative load position against the truth (body frame)
    robot, load = env.world.robot_state(env.task.robot_ids[0]), env.world.load_state(env.task.load_ids[0])
    truth = robot.rotation.T @ (load.position - robot.position)
    # head-on at 1.1 m, 160x120: the box centre within 6 cm (docs/vision.md, range table)
    assert np.linalg.norm(o[sl["load_position_body"]] - truth) < 0.06
    est = det.trackers[0]
    assert np.linalg.norm(est.velocity - load.linear_velocity) < 0.08  # after 15 frames
    env.close()
    abstract.close()


def test_marker_env_pickles_and_runs_again() -> None:
    pytest.importorskip("cv2")
    env = make("approach", n_robots=1, load_detector="markers")
    env.reset(seed=1)
    copy = pickle.loads(pickle.dumps(env))
    obs, _ = copy.reset(seed=1)
    first, _ = env.reset(seed=1)
    assert obs["robot_0"].tobytes() == first["robot_0"].tobytes()
    env.close()
    copy.close()


def test_detector_names_are_checked() -> None:
    with pytest.raises(ValueError, match="load_detector must be one of"):
        make("approach", load_detector="sonar")
    with pytest.raises(ValueError, match="load_detector"):
        make("navigation", load_detector="markers")
    with pytest.raises(ValueError, match="module:Class"):
        detectors.register_detector("bad", "no_colon")


def test_a_missing_detector_module_names_the_vision_extra(monkeypatch) -> None:
    monkeypatch.setitem(detectors.DETECTORS, "ghost", "no_such_module_here:Detector")
    with pytest.raises(ImportError, match="vision"):
        make("approach", load_detector="ghost")


class _Blind:
    """A registered detector that never sees the load."""

    needs_markers = False

    def __init__(self, config) -> None:
        self.config = config

    def reset(self, world, robot_ids, load_ids, model, rng) -> None:
        self.n = len(robot_ids)

    def attach_markers(self, markers) -> None:
        assert markers is None

    def rows(self, frame, points_box, normals_box):
        from cobot_envs.tasks.cargo.load_geometry import DETECTION_LAYOUT

        return np.zeros(self.n, bool), np.zeros((self.n, DETECTION_LAYOUT.size))


def test_a_registered_detector_is_used(monkeypatch) -> None:
    monkeypatch.setitem(detectors.DETECTORS, "blind", _Blind)
    env = make("grasp", load_detector="blind")
    obs, _ = env.reset(seed=0)
    sl = env.observation_slices
    assert all(o[sl["detected"]][0] == 0.0 for o in obs.values())
    env.close()


def test_the_near_camera_holds_the_marker_where_the_gripper_camera_loses_it() -> None:
    pytest.importorskip("cv2")
    import functools

    from agents.perception.detector import MarkerLoadDetector
    from cobot_envs.tasks import mission

    detectors.register_detector("markers_near_test", functools.partial(MarkerLoadDetector,
                                                                      near=(0.2, 75.0)))
    seen = {}
    for name in ("markers", "markers_near_test"):
        env = make("approach", n_robots=1, load_detector=name, action_mode="wrench")
        env.reset(seed=4)
        task, world = env.task, env.world
        load = world.load_state(task.load_ids[0])
        # the robot put at D2 (gripper point 0.1 m from the grasp face, facing it)
        world.set_body_state(task.robot_ids[0], *mission.face_pose(
            load, task.scene.points_box[0], task.scene.normals_box[0], task.config.d2 + task.model.radius))
        det = task.load_detector
        before = det.measurements
        for _ in range(60):  # 1 s: 10 camera frames
            env.step({a: np.zeros(6, np.float32) for a in env.agents})
        load = world.load_state(task.load_ids[0])
        seen[name] = (det.measurements - before, det.near_frames,
                      float(np.linalg.norm(det.trackers[0].position - load.position)))
        env.close()
    # at D2 the gripper-point camera (60 deg) no longer holds the face marker: the track coasts
    assert seen["markers"][0] == 0 and seen["markers"][1] == 0
    # the second camera, 0.2 m behind (75 deg), is drawn in each of those frames and finds it
    assert seen["markers_near_test"][0] >= 9 and seen["markers_near_test"][1] >= 9
    assert seen["markers_near_test"][2] < 0.03
