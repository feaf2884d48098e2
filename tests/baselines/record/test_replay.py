"""``cobot replay``: a recorded episode drawn from the bag alone is the live render again."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mcap_ros2")

import cobot_envs  # noqa: E402
from agents.policies.registry import make_scripted  # noqa: E402
from baselines.cli import main  # noqa: E402
from baselines.record.replay import draws, frame_steps, replay_frames, video_every  # noqa: E402
from baselines.record.ros_bag import BagWriter  # noqa: E402
from baselines.record.ros_read import read_bag  # noqa: E402
from baselines.record.scene import fly  # noqa: E402
from cobot_envs.envs.render_view import task_spec  # noqa: E402


def test_replay_of_an_unload_bag_matches_the_live_render_pixel_for_pixel(tmp_path) -> None:
    config = {"action_mode": "wrench", "render_width": 320, "render_height": 180}
    env = cobot_envs.parallel_env("unload", render_mode="rgb_array", **config)
    live, every = [], 5

    def draw(e, k):  # the rule of `cobot record --video`: every 5th step and the last
        if draws(k, every, not e.agents or k == 42):
            live.append(e.render())

    path = tmp_path / "unload.mcap"
    fly(env, make_scripted("unload", env), 2, [BagWriter(path)], "scripted", config, 42, draw)
    spec = task_spec(env.task, env.world, env.config)
    env.close()
    assert read_bag(path).spec == spec  # the whole scene is in the bag's messages
    frames, summary = replay_frames(path, 320, 180, every=every)
    assert summary["steps"] == 42 and len(frames) == len(live) == 10  # steps 0, 5, ..., 40, 42
    diff = [int(np.abs(a.astype(int) - b.astype(int)).max()) for a, b in zip(live, frames)]
    assert diff == [0] * len(live)
    assert len({f.tobytes() for f in frames}) > 1  # the robots move between frames


def test_learned_policies_come_from_the_evaluation_lookup() -> None:
    from baselines.record.command import policy_entry

    entry = policy_entry("navigation-1", "learned", 0, {"max_seconds": 2.0})
    assert entry.spec.kind == "learned" and entry.spec.weights.endswith("navigation-1.safetensors")
    assert entry.config["max_seconds"] == 2.0 and "action_mode" in entry.config
    with pytest.raises(ValueError, match="unknown task/row"):
        policy_entry("docking", "scripted", 0, {})


def test_frame_steps_take_every_nth_step_and_the_last() -> None:
    assert frame_steps(list(range(12)), 5) == [0, 5, 10, 11]
    assert frame_steps(list(range(11)), 5) == [0, 5, 10]
    assert video_every(30, 10.0, 900, None) == 3 and video_every(30, 10.0, 900, 60) == 15
    with pytest.raises(ValueError, match="every"):
        frame_steps([0, 1], 0)


def test_cobot_record_and_replay_write_the_files(tmp_path, capsys) -> None:
    base = tmp_path / "nav"
    assert main(["record", "navigation", "--steps", "12", "--out", str(base), "--format", "mcap",
                 "--video", str(tmp_path / "live.gif"), "--width", "160", "--height", "90",
                 "--fps", "20"]) == 0
    rec = read_bag(base.with_suffix(".mcap"))
    assert rec.metadata["task"] == "navigation" and rec.spec.n_robots == 4  # the navigation row
    assert rec.steps == list(range(13))
    assert main(["replay", str(base.with_suffix(".mcap")), "--out", str(tmp_path / "r.gif"),
                 "--width", "160", "--height", "90", "--fps", "20"]) == 0
    assert main(["replay", str(base.with_suffix(".mcap")), "--out", str(tmp_path / "f.png"),
                 "--width", "160", "--height", "90", "--at", "0.1"]) == 0
    out = capsys.readouterr().out
    assert "wrote" in out and (tmp_path / "r.gif").stat().st_size > 1000
    assert "the frame at 0.1 s" in out  # navigation steps at 60 Hz: 6 steps, a frame every 3
    from PIL import Image

    assert Image.open(tmp_path / "f.png").size == (160, 90)
    assert main(["replay", str(tmp_path / "live.gif")]) == 2  # not a bag
    assert main(["record", "navigation", "--policy", str(tmp_path / "none.safetensors")]) == 2
    assert main(["record", "navigation", "--env", "n_robots=99"]) == 2
