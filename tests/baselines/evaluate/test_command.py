"""``cobot evaluate`` over rows x {scripted, learned, random}: plan, learned lookup, outputs."""

import argparse
import csv
import json
import shutil

import numpy as np
import pytest

from agents.policies import learned
from baselines.evaluate import command as evaluate
from baselines.evaluate import plan as eval_plan

NAV1 = learned.WEIGHTS_DIR / "navigation-1.safetensors"


def _args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    evaluate.add_parser(parser.add_subparsers())
    return parser.parse_args(["evaluate", *argv])


def _cells(data: dict) -> dict:
    return {(r["summary"]["row"], r["summary"]["policy"]): r for r in data["results"]}


@pytest.mark.slow
def test_quick_run_writes_table_files_figures_and_videos(tmp_path, capsys, monkeypatch) -> None:
    # only the navigation-1 weights are "shipped" here, so grasp shows the no-weights path
    weights = tmp_path / "weights"
    weights.mkdir()
    for suffix in (".safetensors", ".json"):
        shutil.copy(NAV1.with_suffix(suffix), weights / f"navigation-1{suffix}")
    shutil.copy(learned.WEIGHTS_DIR / "navigation-1_progress.csv", weights)
    monkeypatch.setattr(learned, "WEIGHTS_DIR", weights)
    out_dir = tmp_path / "out"
    args = _args("--quick", "--tasks", "navigation-1", "grasp", "--out", str(out_dir),
                 "--workers", "1", "--no-progress")
    assert args.func(args) == 0
    data = json.loads((out_dir / "evaluation.json").read_text())
    assert data["policies"] == ["scripted", "learned", "random"]
    cells = _cells(data)
    assert set(cells) == {(r, p) for r in ("navigation-1", "grasp")
                          for p in ("scripted", "learned", "random")}
    nav = {p: cells["navigation-1", p]["summary"] for p in ("scripted", "learned", "random")}
    assert nav["scripted"]["success_rate"] == 1.0 > nav["random"]["success_rate"]
    assert nav["scripted"]["episodes"] == 3 and len(cells["navigation-1", "random"]["episodes"]) == 3
    # the learned row flies in its manifest's interface, with the row's robots
    assert nav["learned"]["status"] == "ok"
    assert nav["learned"]["interface_config"]["action_mode"] == "setpoint"
    assert nav["learned"]["interface_config"]["control_hz"] == 10
    assert cells["navigation-1", "learned"]["config"]["n_robots"] == 1
    assert "energy_weight" not in cells["navigation-1", "learned"]["config"]
    assert nav["scripted"]["interface"] == "wrench 60 Hz" == nav["random"]["interface"]
    grasp = cells["grasp", "learned"]["summary"]
    assert grasp["status"].startswith("no weights") and grasp["episodes"] == 0
    assert grasp["success_rate"] is None  # NaN -> null
    md = (out_dir / "evaluation.md").read_text()
    assert "| grasp | learned | - | 0 | no weights (grasp.safetensors)" in md
    assert "| navigation-1 | scripted | wrench 60 Hz | 3 | 100.0 %" in md
    with open(out_dir / "evaluation.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["row"], r["policy"]) for r in rows][:3] == [
        ("navigation-1", "scripted"), ("navigation-1", "learned"), ("navigation-1", "random")]
    assert float(rows[0]["success_rate"]) == 1.0 and rows[4]["success_rate"] == ""
    for name in ("bars_success_rate", "bars_time_to_goal", "bars_collisions", "bars_energy",
                 "learning_curves", "trajectory_navigation", "trajectory_grasp"):
        assert (out_dir / f"{name}.png").stat().st_size > 5000, name
    from PIL import Image

    gif = Image.open(out_dir / "videos" / "navigation.gif")
    assert gif.size == (480, 270) and 2 <= gif.n_frames <= 15  # readable: at least 480 x 270
    assert data["videos"]["navigation"]["speedup"] > 0
    assert data["videos"]["navigation"]["policy"] == "scripted"
    out = capsys.readouterr().out
    assert "no weights" in out and "wrote" in out


def test_plan_marks_mismatched_weights_and_shares_identical_cells() -> None:
    rows = evaluate.rows_for(["navigation", "transport"])
    eps = eval_plan.episodes_per_row(rows, quick=True, episodes=None)
    plan = {e.key: e for e in eval_plan.build_plan(rows, ["learned", "random", "scripted"], eps, 0)}
    nav = plan["navigation/learned"]
    if (learned.WEIGHTS_DIR / "navigation.safetensors").exists():
        manifest = json.loads((learned.WEIGHTS_DIR / "navigation.json").read_text())
        if manifest["config"]["env_config"].get("n_robots", 1) != 4:
            assert nav.status.startswith("weights mismatch") and "n_robots=4" in nav.status
    else:
        assert nav.status == "no weights (navigation.safetensors)"
    assert plan["transport-decentralised/random"].same_as == "transport-centralised"
    assert plan["transport-decentralised/scripted"].same_as is None  # other variant
    assert plan["transport-centralised/random"].config == {"n_robots": 2, "action_mode": "wrench"}


def test_learned_env_takes_only_the_interface_fields(tmp_path, monkeypatch) -> None:
    shutil.copy(NAV1, tmp_path / "navigation-1.safetensors")
    manifest = json.loads(NAV1.with_suffix(".json").read_text())
    manifest["config"]["env_config"] = {"n_robots": 1, "action_mode": "setpoint", "control_hz": 20,
                                        "tracker_hz": 60, "energy_weight": 5.0,
                                        "max_seconds": 3.0, "goal_tolerance": 1.0}
    (tmp_path / "navigation-1.json").write_text(json.dumps(manifest))
    monkeypatch.setattr(learned, "WEIGHTS_DIR", tmp_path)
    e = eval_plan.learned_entry("navigation-1", "navigation", {"n_robots": 1}, None, [0])
    assert e.status == "ok" and e.weights == str(tmp_path / "navigation-1.safetensors")
    assert e.config == {"n_robots": 1, "action_mode": "setpoint", "control_hz": 20,
                        "tracker_hz": 60}
    assert eval_plan.interface_label(eval_plan.interface_of("navigation", e.config)) == \
        "setpoint 20 Hz/tracker 60 Hz"
    # velocity-mode policies bring their scales (interface fields) and are labelled so
    manifest["config"]["env_config"] = {"n_robots": 1, "action_mode": "velocity", "control_hz": 10,
                                        "tracker_hz": 10, "velocity_scale": 0.25,
                                        "precision_weight": 3.0}
    (tmp_path / "navigation-1.json").write_text(json.dumps(manifest))
    e = eval_plan.learned_entry("navigation-1", "navigation", {"n_robots": 1}, None, [0])
    assert e.config == {"n_robots": 1, "action_mode": "velocity", "control_hz": 10,
                        "tracker_hz": 10, "velocity_scale": 0.25}
    assert eval_plan.interface_label(eval_plan.interface_of("navigation", e.config)) == \
        "velocity 10 Hz/tracker 10 Hz"
    # the opt-in observation block of navigation is an input: it comes along, the weights not
    manifest["config"]["env_config"] = {"n_robots": 1, "action_mode": "setpoint",
                                        "course_features": True, "course_horizon": 3.0,
                                        "approach_weight": 5.0}
    (tmp_path / "navigation-1.json").write_text(json.dumps(manifest))
    e = eval_plan.learned_entry("navigation-1", "navigation", {"n_robots": 1}, None, [0])
    assert e.config == {"n_robots": 1, "action_mode": "setpoint", "course_features": True,
                        "course_horizon": 3.0}
    # a row with other robots is refused by name, a missing file is reported
    e4 = eval_plan.learned_entry("navigation-1", "navigation", {"n_robots": 4}, None, [0])
    assert e4.status.startswith("weights mismatch") and "n_robots=1" in e4.status
    assert eval_plan.learned_entry("approach", "approach", {}, None, [0]).status == \
        "no weights (approach.safetensors)"
    # transport rows fall back to the task's file
    names = [p.name for p in eval_plan.weights_candidates("transport-centralised", "transport",
                                                          "centralised")]
    assert names == ["transport-centralised.safetensors", "transport.safetensors"]


def test_episode_counts_and_random_reseeding() -> None:
    rows = evaluate.rows_for(None)
    assert [r[0] for r in rows][:2] == ["navigation-1", "navigation"]
    full = eval_plan.episodes_per_row(rows, quick=False, episodes=None)
    assert full["unload"] == {"scripted": 20, "learned": 20, "random": 20}
    assert full["navigation-1"] == {"scripted": 50, "learned": 50, "random": 20}
    quick = eval_plan.episodes_per_row(rows, quick=True, episodes=None)
    assert quick["unload"]["scripted"] == 1 and quick["grasp"]["random"] == 3
    assert eval_plan.episodes_per_row(rows, True, 7)["unload"]["random"] == 7
    with pytest.raises(ValueError, match="--episodes"):
        eval_plan.episodes_per_row(rows, False, 0)
    pol = evaluate.RandomPolicy(3)
    pol.reset(5)
    a = pol.predict({"robot_0": np.zeros(4)})[0]["robot_0"]
    pol.predict({"robot_0": np.zeros(4)})
    pol.reset(5)
    np.testing.assert_array_equal(pol.predict({"robot_0": np.zeros(4)})[0]["robot_0"], a)


def test_command_line_round_trip() -> None:
    args = _args("--quick", "--policy", "random", "scripted", "--tasks", "grasp", "--no-videos")
    assert evaluate.command_line(args) == ("cobot evaluate --quick --policy random scripted "
                                           "--tasks grasp --no-videos")
    assert evaluate.command_line(_args()) == "cobot evaluate"


def test_bar_charts_take_all_success_and_missing_cells(tmp_path) -> None:
    from baselines.evaluate import figures as eval_figures

    lo, hi = evaluate.wilson_interval(50, 50)
    assert hi == 1.0 and evaluate.wilson_interval(0, 50)[0] == 0.0
    base = {"time_to_goal_mean": 3.0, "collisions_mean": 0.0, "collision_episode_rate": 0.0,
            "energy_mean": 10.0, "status": "ok"}
    cells = [{**base, "row": "a", "policy": "scripted", "success_rate": 1.0 - 1e-16,
              "ci95_low": lo, "ci95_high": 1.0 - 2e-16},
             {**base, "row": "a", "policy": "learned", "status": "no weights (a.safetensors)",
              "success_rate": None, "ci95_low": None, "ci95_high": None},
             {**base, "row": "a", "policy": "random", "success_rate": 0.0, "ci95_low": 0.0,
              "ci95_high": 0.07, "energy_mean": 0.0, "time_to_goal_mean": float("nan")}]
    paths = eval_figures.bar_charts(cells, tmp_path)
    assert [p.name for p in paths] == ["bars_success_rate.png", "bars_time_to_goal.png",
                                       "bars_collisions.png", "bars_collision_episodes.png",
                                       "bars_energy.png"]
    assert all(p.stat().st_size > 5000 for p in paths)


def test_bar_charts_are_titled_labelled_and_show_zero_bars() -> None:
    import matplotlib.pyplot as plt

    from baselines.evaluate import figures as eval_figures

    base = {"time_to_goal_mean": 3.0, "collisions_mean": 0.0, "collision_episode_rate": 0.0,
            "energy_mean": 10.0, "status": "ok"}
    cells = [{**base, "row": "a", "policy": "scripted", "success_rate": 1.0, "ci95_low": 0.9,
              "ci95_high": 1.0},
             {**base, "row": "a", "policy": "random", "success_rate": 0.0, "ci95_low": 0.0,
              "ci95_high": 0.16}]
    fig = eval_figures.bar_figure(cells, "success_rate")
    ax = fig.axes[0]
    assert ax.get_title() == "cobot evaluate: Success rate per row and policy"
    assert ax.get_ylabel() == "success rate (Wilson 95 % CI)"
    assert ax.get_xlabel() == "evaluation row"
    # random's zero bar: a base line in random's colour and a "0" mark
    zero = [ln for ln in ax.lines if list(ln.get_ydata()) == [0.0, 0.0]]
    assert len(zero) == 1 and zero[0].get_color() == "tab:grey"
    assert "0" in [t.get_text() for t in ax.texts]
    plt.close(fig)
    with pytest.raises(ValueError, match="stem"):
        eval_figures.bar_figure(cells, "speed")
