"""Camera observations: decimated rate, segmentation, markers, dynamics untouched, and an
independent OpenCV detector run on the env's own camera image."""

from __future__ import annotations

import numpy as np
import pytest

from cobot_envs.envs.conformance import make


def _rollout(steps: int, **config) -> list:
    env = make("approach", **config)
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(4)
    out = []
    for _ in range(steps):
        act = {a: rng.uniform(-0.3, 0.3, 6) for a in env.agents}
        obs, rew, term, trunc, infos = env.step(act)
        out.append((obs, rew, infos))
        if not env.agents:
            break
    env.close()
    return out


def test_camera_on_rollout_has_the_camera_off_vector_bitwise() -> None:
    pytest.importorskip("cv2")
    off = _rollout(40)
    on = _rollout(40, camera="all", camera_width=64, camera_height=48, camera_hz=20)
    assert len(on) == len(off)
    for (o_off, r_off, i_off), (o_on, r_on, i_on) in zip(off, on, strict=True):
        for a in o_off:
            assert o_on[a]["vector"].tobytes() == o_off[a].tobytes()
        assert r_on == r_off and i_on == i_off


def test_camera_rate_repeats_the_last_image_between_frames() -> None:
    env = make("approach", camera="depth", camera_hz=20, camera_markers=False,
               velocity_scale=0.5)  # control 60 Hz: a frame every 3 steps
    obs, _ = env.reset(seed=1)
    images = [obs["robot_0"]["camera"]]
    for _ in range(6):
        obs, *_ = env.step({a: np.full(6, 0.5) for a in env.agents})
        images.append(obs["robot_0"]["camera"])
    same = [np.array_equal(images[k], images[k - 1]) for k in range(1, 7)]
    assert same == [True, True, False, True, True, False]
    assert images[1] is not images[0]  # a copy each step, never the same array
    env.close()


def test_segmentation_shows_the_load_and_its_markers_as_the_load() -> None:
    pytest.importorskip("cv2")
    env = make("approach", camera="segmentation", camera_width=64, camera_height=48)
    obs, _ = env.reset(seed=2)
    seg = obs["robot_0"]["camera"]
    assert seg.dtype == np.int32 and seg.shape == (48, 64, 1)
    assert env.observation_space("robot_0")["camera"].contains(seg)
    load = env.task.load_ids[0]
    assert np.count_nonzero(seg == load) > 10  # the load ahead (about 5 x 5 px at 1.2 m)
    assert set(np.unique(seg)) <= {-1, load, *env.task.robot_ids}
    env.close()


@pytest.mark.parametrize("bad", [{"camera_hz": 7}, {"camera_hz": -1}, {"camera": "ir"},
                                 {"camera_markers": 1}])
def test_bad_camera_settings_raise_naming_the_field(bad: dict) -> None:
    field = next(iter(bad))
    with pytest.raises(ValueError, match=field):
        make("approach", **bad)


def test_independent_aruco_detector_finds_the_target_marker_in_the_env_camera() -> None:
    """OpenCV's ArucoDetector directly (not agents.perception) on the env's rgb observation."""
    cv2 = pytest.importorskip("cv2")
    from cobot_envs.markers import LoadManifest
    from cobot_envs.world.markers_visual import box_size

    env = make("approach", n_robots=1, camera="rgb", camera_width=320, camera_height=240,
               camera_fov=60.0)
    obs, _ = env.reset(seed=5)
    rgb = obs["robot_0"]["camera"]
    manifest = LoadManifest([("load_0", box_size(env.world, env.task.load_ids[0]))])
    faced = next(e.marker_id for e in manifest.markers_of("load_0") if e.face == "+x")
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    detector = cv2.aruco.ArucoDetector(dictionary, cv2.aruco.DetectorParameters())
    corners, ids, _ = detector.detectMarkers(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY))
    assert ids is not None and faced in ids.ravel().tolist()
    # its image centre is where the load's +x face centre projects (within a few pixels)
    from cobot_envs.geometry import quat_to_matrix
    from cobot_envs.world.camera import CameraMount, RobotCamera

    model = env.task.model
    cam = RobotCamera(env.world, env.task.robot_ids[0], env.cameras.intrinsics,
                      CameraMount.gripper(model.gripper_point, model.gripper_axis))
    p_wc, r_wc = cam.pose()
    load = env.world.load_state(env.task.load_ids[0])
    size = box_size(env.world, env.task.load_ids[0])
    centre = load.position + np.asarray(quat_to_matrix(load.quaternion)) @ np.array([size[0] / 2, 0, 0])
    expected = cam.intrinsics.project((centre - p_wc) @ r_wc)[0]
    found = corners[ids.ravel().tolist().index(faced)].reshape(4, 2).mean(axis=0)
    assert np.linalg.norm(found - expected) < 3.0, (found, expected)
    env.close()
