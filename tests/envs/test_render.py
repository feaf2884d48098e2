"""rgb_array frames: goals, targets and labels drawn as pixels; drawing never changes a rollout."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

import cobot_envs
from cobot_envs.envs.render_view import scene_markers
from cobot_envs.world import render as rd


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
    assert frame.shape == (240, 320, 3)
    flat = frame.reshape(-1, 3)
    for i in range(2):  # label digits and goal rings are drawn in the robot's palette colour
        assert (flat == np.array(rd.PALETTE[i], dtype=np.uint8)).all(axis=1).sum() > 20


def test_projection_puts_the_target_at_the_centre_and_behind_points_behind() -> None:
    view, proj = rd.camera_matrices((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0), 60.0, 4 / 3)
    pix, depth = rd.project(view, proj, 320, 240, np.array([[2.0, 0.0, 0.0], [-1.0, 0.0, 0.0],
                                                            [2.0, 0.0, 2.0 * np.tan(np.pi / 6)]]))
    assert pix[0] == pytest.approx([160.0, 120.0])
    assert depth[0] == pytest.approx(2.0) and depth[1] < 0.0
    # the top edge of a 60 deg field of view (pybullet matrices are float32)
    assert pix[2][1] == pytest.approx(0.0, abs=1e-3)


def test_follow_camera_frames_the_robots_from_inside_the_station() -> None:
    lo, hi = (0.15, -0.85, -0.85), (11.85, 0.85, 0.85)
    eye, target, fov = rd.follow_camera(np.array([[3.0, 0.5, 0.0], [5.0, -0.5, 0.2]]), lo, hi)
    assert all(a <= e <= b for a, e, b in zip(lo, eye, hi, strict=True))
    assert eye[0] < 3.0 and target[0] == pytest.approx(4.0) and fov == 75.0  # room behind
    eye, target, fov = rd.follow_camera(np.array([[0.3, 0.0, 0.0]]), lo, hi, direction=-1)
    assert eye[0] > 0.3 and target[0] <= eye[0] - 1.0
    # against the wall: the camera cannot back off, so the view widens to frame the robots
    eye, target, fov = rd.follow_camera(np.array([[0.4, 0.8, 0.0], [0.6, -0.8, 0.0]]), lo, hi)
    assert eye[0] == lo[0] and 75.0 < fov <= 110.0
    with pytest.raises(ValueError, match="direction"):
        rd.follow_camera(np.zeros((1, 3)), lo, hi, direction=0)


def test_draw_text_draws_digits_and_refuses_other_text() -> None:
    img = np.zeros((20, 30, 3), np.uint8)
    rd.draw_text(img, 1, 1, "10", (255, 0, 0), scale=2)
    ink = (img == np.array([255, 0, 0], np.uint8)).all(axis=2)
    assert ink.sum() == 4 * (8 + 12)  # "1" has 8 ink pixels, "0" 12, each 2 x 2
    rd.draw_text(img, 25, 15, "7", (0, 255, 0))  # clipped at the edges, no error
    with pytest.raises(ValueError, match="digits"):
        rd.draw_text(img, 0, 0, "a", (0, 0, 0))
