"""``python -m baselines.analysis.heldout``: every checkpoint exported and scored on held-out seeds."""

import csv
import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from baselines.analysis import curves, heldout  # noqa: E402
from baselines.cli import main as cobot  # noqa: E402

FAST = ["--n-envs", "2", "--eval-episodes", "1", "--env", "control_hz=10", "--env", "max_seconds=5"]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("heldout") / "run"
    assert cobot(["train", "navigation", "--timesteps", "1024", "--checkpoint-every", "512",
                  "--out", str(out), *FAST]) == 0
    return out


@pytest.mark.slow
def test_checkpoint_export_equals_the_runs_own_export(run):
    from safetensors.numpy import load_file

    assert heldout.checkpoint_steps(run) == [512, 1024]
    mine = load_file(heldout.export_checkpoint(run, 1024) / "policy.safetensors")
    final = load_file(run / "policy.safetensors")
    assert sorted(mine) == sorted(final)
    for k in final:
        np.testing.assert_array_equal(mine[k], final[k])
    early = load_file(heldout.export_checkpoint(run, 512) / "policy.safetensors")
    assert not np.array_equal(early["pi.0.weight"], final["pi.0.weight"])  # PPO moved it
    manifest = json.loads((run / "heldout" / "512" / "policy.json").read_text())
    assert manifest["timesteps"] == 512 and manifest["checkpoint_of"] == str(run)
    # where it came from: the leg's command and the training wall time at that checkpoint
    history = json.loads((run / "history.json").read_text())
    assert manifest["command"] == history[0]["command"]
    with open(run / "progress.csv", newline="") as f:
        walls = [float(r["wall_seconds"]) for r in csv.DictReader(f) if int(r["robot_steps"]) <= 512]
    assert manifest["wall_time_s"] == walls[-1] and 0 < walls[-1] < history[0]["wall_time_s"]
    assert (manifest["robot_steps"], manifest["env_steps"]) == (512, 512)


def test_score_writes_one_row_per_checkpoint_and_skips_scored_ones(run):
    rows = heldout.score(run, "navigation-1", 2, 20000, ["max_seconds=5"])
    assert [r["timesteps"] for r in rows] == [512, 1024]
    with open(run / "heldout.csv", newline="") as f:
        table = list(csv.DictReader(f))
    assert [int(r["timesteps"]) for r in table] == [512, 1024]
    for r, cell in zip(table, rows, strict=True):
        ev = json.loads((run / "heldout" / r["timesteps"] / "eval_20000_2" / "evaluation.json")
                        .read_text())
        summary = [c["summary"] for c in ev["results"] if c["summary"]["row"] == "navigation-1"][0]
        assert float(r["success"]) == summary["success_rate"] == cell["success"]
        assert summary["episodes"] == 2 and r["env"] == "max_seconds=5"
    assert heldout.score(run, "navigation-1", 2, 20000, ["max_seconds=5"]) == []  # already there
    with pytest.raises(ValueError, match=r"no checkpoint at \[700\]"):
        heldout.score(run, "navigation-1", 2, 20000, [], steps=[700])
    with pytest.raises(ValueError, match=r"'transport' is not an evaluator row.*'transport-centralised'"):
        heldout.score(run, "transport", 2, 20000, [])  # a task name, not a row: refused at once


def test_heldout_curve_is_the_episode_weighted_mean_over_seed_sets(tmp_path):
    cols = ",".join(heldout.HELDOUT_COLUMNS)
    for k, vals in enumerate(([0.5, 1.0], [0.0, 0.5])):
        d = tmp_path / f"s{k}"
        d.mkdir()
        lines = [cols]
        for steps, v in zip((100, 200), vals, strict=True):
            lines.append(f"{steps},{v},0,1,0,10,5,100,20000,")
            lines.append(f"{steps},{1.0},0,1,0,10,5,300,30000,")  # a second seed set
        (d / "heldout.csv").write_text("\n".join(lines) + "\n")
    c = curves.group_curve("g", [tmp_path / "s0", tmp_path / "s1"], "success", 0,
                           source="heldout")
    assert list(c.steps) == [100, 200]
    # per run: (100 v + 300 * 1) / 400; mean of the two runs
    want = [((0.5 * 100 + 300) / 400 + (0.0 * 100 + 300) / 400) / 2,
            ((1.0 * 100 + 300) / 400 + (0.5 * 100 + 300) / 400) / 2]
    np.testing.assert_allclose(c.mean, want)
    assert c.seeds == 2 and np.all(c.high > c.mean)
    with pytest.raises(ValueError, match="--metric must be one of"):
        curves.heldout_series(tmp_path / "s0", "return")
    with pytest.raises(ValueError, match="score the run with python -m baselines.analysis.heldout"):
        curves.heldout_series(tmp_path, "success")
