"""``cobot evaluate``: Wilson intervals, outputs, random policy."""

import argparse
import csv
import json

import pytest

from baselines.evaluate import command as evaluate


def test_wilson_interval_known_values() -> None:
    lo, hi = evaluate.wilson_interval(95, 100)
    assert lo == pytest.approx(0.8883, abs=1e-4) and hi == pytest.approx(0.9785, abs=1e-4)
    assert evaluate.wilson_interval(0, 10)[0] == 0.0
    assert evaluate.wilson_interval(10, 10)[1] == pytest.approx(1.0)
    assert evaluate.wilson_interval(0, 0) == (0.0, 1.0)


@pytest.mark.slow
def test_cli_writes_json_markdown_csv(tmp_path, capsys) -> None:
    parser = argparse.ArgumentParser()
    evaluate.add_parser(parser.add_subparsers())
    args = parser.parse_args(["evaluate", "--policy", "random", "--out", str(tmp_path),
                              "--tasks", "grasp", "placement", "--episodes", "2",
                              "--workers", "1", "--no-videos", "--no-figures", "--no-progress"])
    assert args.func(args) == 0
    data = json.loads((tmp_path / "evaluation.json").read_text())
    rows = [r["summary"] for r in data["results"]]
    assert [r["row"] for r in rows] == ["grasp", "placement"]
    assert all(len(r["episodes"]) == 2 for r in data["results"])
    assert all(0.0 <= r["ci95_low"] <= r["success_rate"] <= r["ci95_high"] <= 1 for r in rows)
    md = (tmp_path / "evaluation.md").read_text()
    assert "| grasp | random |" in md and "success [95 % CI]" in md
    with open(tmp_path / "evaluation.csv") as fh:
        assert [r["row"] for r in csv.DictReader(fh)] == ["grasp", "placement"]
    assert "placement" in capsys.readouterr().out


def test_rows_selection() -> None:
    assert [r[0] for r in evaluate.rows_for(["transport"])] == ["transport-centralised",
                                                              "transport-decentralised"]
    assert [r[0] for r in evaluate.rows_for(["navigation"])] == ["navigation-1", "navigation"]
    assert [r[2] for r in evaluate.rows_for(["navigation-1"])] == [{"n_robots": 1}]
    with pytest.raises(ValueError, match="unknown"):
        evaluate.rows_for(["docking"])


def test_demo_writes_a_gif(tmp_path) -> None:
    from PIL import Image

    from baselines.paper import demo

    frames, info = demo.record("grasp", seed=0, fps=5, width=48, height=32)
    assert info["success"] and frames[0].shape == (32, 48, 3)
    out = demo.write_video(frames, tmp_path / "grasp.gif", fps=5)
    assert Image.open(out).n_frames >= 5  # (Pillow merges identical consecutive frames)
