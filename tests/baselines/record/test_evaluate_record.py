"""``cobot evaluate --record``: the traced episodes it flies, as bags and Rerun files."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("mcap_ros2")
pytest.importorskip("rerun")

from baselines.cli import main  # noqa: E402
from baselines.record.ros_read import read_bag  # noqa: E402


def test_evaluate_records_the_traced_episode_in_both_formats(tmp_path) -> None:
    out = tmp_path / "eval"
    assert main(["evaluate", "--policy", "scripted", "--tasks", "navigation-1", "--episodes", "1",
                 "--no-videos", "--no-figures", "--record", "mcap", "rerun", "--out", str(out),
                 "--workers", "1", "--no-progress"]) == 0
    data = json.loads((out / "evaluation.json").read_text())
    assert data["recordings"] == ["recordings/navigation_scripted_seed0.mcap",
                                  "recordings/navigation_scripted_seed0.rrd"]
    assert "--record mcap rerun" in data["command"]
    rec = read_bag(out / data["recordings"][0])
    assert rec.metadata["policy"] == "scripted" and rec.metadata["seed"] == "0"
    assert rec.spec.n_robots == 1 and len(rec.states) > 10
    # the episode is the one scored: same seed, same length
    assert rec.states[-1].time == pytest.approx(data["results"][0]["episodes"][0]["time"])
    assert (out / data["recordings"][1]).stat().st_size > 10_000
