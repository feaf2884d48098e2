"""rgb_array frames: the overview from outside, labels, goals, targets and camera panels as pixels;
drawing never changes a rollout."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

import cobot_envs
from cobot_envs.envs.render_view import detections, scene_markers, task_spec, task_state
from cobot_envs.world import overview as ov
from cobot_envs.world import render as rd
from cobot_envs.world import snapshot as sn


def _digest(task: str, steps: int, draw: bool, **config) -> str:
    env = cobot_envs.parallel_env(task, render_mode="rgb_array" if draw else None, **config)
    h = hashlib.sha256()
    obs, _ = env.reset(seed=4)
    rng = np.random.default_rng(5)
    for _ in range(steps):
        if not env.agents:
            break
        if draw:
            frame = env.render()
            assert frame.shape == (env.config.render_height, env.config.render_width, 3)
        obs, rew, term, trunc, _ = env.step({a: rng.uniform(-1, 1, 6) for a in env.agents})
        for a in sorted(obs):
            h.update(obs[a].tobytes())
        h.update(repr([rew, term, trunc]).encode())
    env.close()
    return h.hexdigest()


@pytest.mark.parametrize(("task", "config"), [("navigation", {"n_robots": 2}),
                                              ("transport", {"n_robots": 2}),
                                              ("unload", {"n_robots": 2, "n_loads": 1})])
def test_rendering_every_step_leaves_the_rollout_bitwise_the_same(task: str, config: dict) -> None:
    small = {"render_width": 80, "render_height": 60, **config}
    assert _digest(task, 25, True, **small) == _digest(task, 25, False, **small)


def test_every_task_shows_its_goals_or_targets() -> None:
    kinds = {}
    for task, config in (("navigation", {"n_robots": 3}), ("approach", {}), ("grasp", {}),
                         ("transport", {"n_robots": 2}), ("placement", {}),
                         ("unload", {"n_robots": 2, "n_loads": 2})):
        env = cobot_envs.parallel_env(task, render_mode="rgb_array", **config)
        env.reset(seed=0)
        markers = scene_markers(env.task, env.unwrapped._frame)  # noqa: SLF001 - test reads the frame
        kinds[task] = [m.shape for m in markers]
        env.close()
    assert kinds["navigation"] == ["ring"] * 3          # one goal per robot, in its colour
    assert kinds["transport"] == kinds["placement"] == ["square"]
    assert kinds["unload"] == ["square"] * 2            # every load's slot
    assert kinds["approach"] == kinds["grasp"] == ["square"]  # the load is the target


def test_a_frame_carries_each_robots_label_and_goal_colour() -> None:
    env = cobot_envs.parallel_env("navigation", n_robots=2, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    env.close()
    assert frame.shape == (360, 640, 3)  # the default frame: 640 x 360
    flat = frame.reshape(-1, 3)
    for i in range(2):  # label tags and goal rings are drawn in the robot's palette colour
        assert (flat == np.array(sn.palette(i), dtype=np.uint8)).all(axis=1).sum() > 50


def test_projection_puts_the_target_at_the_centre_and_behind_points_behind() -> None:
    view, proj = rd.camera_matrices((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0), 60.0, 4 / 3)
    pix, depth = rd.project(view, proj, 320, 240, np.array([[2.0, 0.0, 0.0], [-1.0, 0.0, 0.0],
                                                            [2.0, 0.0, 2.0 * np.tan(np.pi / 6)]]))
    assert pix[0] == pytest.approx([160.0, 120.0])
    assert depth[0] == pytest.approx(2.0) and depth[1] < 0.0
    # the top edge of a 60 deg field of view (pybullet matrices are float32)
    assert pix[2][1] == pytest.approx(0.0, abs=1e-3)


def _scene(task: str, **config):
    env = cobot_envs.parallel_env(task, render_mode="rgb_array", **config)
    env.reset(seed=0)
    spec = task_spec(env.task, env.world, env.config, env.cameras)
    return env, spec, task_state(env.task, env.frame, env.cameras)


def test_the_overview_sees_the_station_from_outside_and_frames_every_body() -> None:
    env, spec, state = _scene("unload", n_robots=2, n_loads=2)
    env.close()
    x_range = ov.focus_range(spec, state)
    eye, target, up, fov = ov.overview_camera(spec, x_range, 640, 360, 26)
    (x0, y0, z0), (x1, y1, z1) = spec.interior
    assert eye[1] < y0 and eye[2] > z1  # outside: starboard of the module and above it
    assert {"rack_starboard", "rack_overhead"} == set(ov.CUT_WALLS)  # the walls in between
    assert {w.name for w in spec.walls} >= set(ov.CUT_WALLS)
    view, proj = rd.camera_matrices(eye, target, up, fov, 640 / 360)
    pix, depth = rd.project(view, proj, 640, 360, state.positions)
    assert (depth > 0).all() and (pix[:, 0] > 0).all() and (pix[:, 0] < 640).all()
    assert (pix[:, 1] > 26).all() and (pix[:, 1] < 360).all()  # below the caption bar
    # the framing covers the bodies and the loads' slots, and grows to keep a body in view
    assert x_range[0] <= state.positions[:, 0].min() and x_range[1] >= state.positions[:, 0].max()
    assert all(x_range[0] <= m.position[0] <= x_range[1] for m in state.markers)
    moved = sn.SceneState(0.0, state.positions + [[-20.0, 0, 0]], state.quaternions)
    assert ov.focus_range(spec, moved)[0] == pytest.approx(x0 - 0.1)  # clamped to the station


def test_unload_labels_each_robot_with_its_phase_and_counts_loads_stowed() -> None:
    env, spec, state = _scene("unload", n_robots=2, n_loads=2)
    env.close()
    assert state.labels == ("0 approach", "1 parked")  # load 0's robot starts its approach
    assert state.caption == "unload | loads stowed 0/2"
    assert [b.name for b in spec.bodies] == ["robot_0", "robot_1", "load_0", "load_1"]
    load = spec.bodies[2]
    assert sum(p.name.endswith("_square") for p in load.parts) == 6  # a marker on every face
    assert tuple(p.rgba for p in spec.bodies[0].parts[:1]) == (
        tuple(float(np.float32(c / 255)) for c in sn.palette(0)) + (1.0,),)


def test_a_camera_task_shows_the_robot_camera_with_its_detections() -> None:
    pytest.importorskip("cv2")  # the markers drawn on the loads (the vision extra)
    env, spec, state = _scene("approach", camera="rgb", camera_width=80, camera_height=60,
                              render_width=480, render_height=270)
    frame = env.render()
    env.close()
    assert spec.camera is not None and (spec.camera.width, spec.camera.height) == (80, 60)
    assert len(state.panels) == 1 and state.panels[0].title == "robot 0 camera"
    (det,) = state.panels[0].detections  # the load is in front of the camera
    assert det.label == "load 0" and det.box[2] > det.box[0] and det.box[3] > det.box[1]
    assert frame.shape == (270, 480, 3)
    column = frame[40:, 480 - 480 // 3 + 4:]  # the camera's column: its image is there
    assert (column != np.array([12, 14, 18], np.uint8)).any(axis=2).mean() > 0.2


def test_detections_box_each_load_in_a_segmentation_mask() -> None:
    seg = np.full((10, 12), -1, np.int32)
    seg[2:5, 3:7] = 9
    seg[8:, 0:2] = 4
    dets = detections(seg, [4, 9, 11])
    assert [(d.label, d.box) for d in dets] == [("load 0", (0.0, 8.0, 2.0, 10.0)),
                                                ("load 1", (3.0, 2.0, 7.0, 5.0))]
