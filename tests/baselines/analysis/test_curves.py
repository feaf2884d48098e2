"""Seed-aggregated learning curves (``python -m baselines.analysis.curves``)."""

import math

import numpy as np
import pytest

from baselines.analysis import curves


def write_run(path, rows, header="timesteps,return,length,success,episodes,step_reward,wall_seconds"):
    path.mkdir(parents=True)
    lines = [header] + [",".join("" if v is None else str(v) for v in r) for r in rows]
    (path / "progress.csv").write_text("\n".join(lines) + "\n")
    return path


def sb3_rows(values):
    # success recorded every other row (rows without an ended episode stay empty)
    return [(1000 * (i + 1), 1.0, 10, v if i % 2 else None, 1, -0.1, i) for i, v in enumerate(values)]


def test_three_seeds_mean_and_student_t_interval(tmp_path):
    runs = [write_run(tmp_path / f"s{k}", sb3_rows([0.1 * k] * 10)) for k in range(3)]
    c = curves.group_curve("ppo", runs, "success", window=1500, points=5)
    assert c.seeds == 3
    assert np.allclose(c.mean, 0.1)  # seeds at 0.0, 0.1, 0.2
    half = 4.302652729911275 * 0.1 / math.sqrt(3)  # t(0.975, 2) * s / sqrt(3), s = 0.1
    assert np.allclose(c.high - c.mean, half) and np.allclose(c.mean - c.low, half)
    assert c.steps[0] == 2000 and c.steps[-1] == 10000


def test_grid_stops_at_the_shortest_run_and_smooths_over_the_window(tmp_path):
    a = write_run(tmp_path / "a", sb3_rows([0, 1, 0, 1, 0, 1, 0, 1, 0, 1]))
    b = write_run(tmp_path / "b", sb3_rows([1, 1, 1, 1, 1, 1]))
    c = curves.group_curve("g", [a, b], "success", window=1e9, points=3)
    assert c.steps[-1] == 6000
    # a: rows 2000, 4000, 6000 hold 1 (odd rows) -> mean 1 in any window; b: 1
    assert np.allclose(c.mean, 1.0)


def test_earlier_benchmarl_files_are_read_too_in_env_or_robot_steps(tmp_path):
    run = write_run(tmp_path / "m", [(100 * i, 0.5, -0.2, 0.25) for i in range(1, 5)],
                    header="frames,success_rate,mean_step_reward,collision_episode_rate")
    c = curves.group_curve("mappo", [run], "step_reward", window=100, points=4, x="env_steps")
    assert c.seeds == 1 and np.allclose(c.mean, -0.2) and np.array_equal(c.low, c.mean)
    assert c.steps.tolist() == [100, 200, 300, 400]
    c = curves.group_curve("mappo", [run], "collision_episodes", window=100, points=4,
                           x="env_steps")
    assert np.allclose(c.mean, 0.25)
    with pytest.raises(ValueError, match="robot_steps unknown"):  # no robot count beside it
        curves.group_curve("mappo", [run], "success", window=100)
    (run / "manifest.json").write_text('{"config": {"env_config": {"n_robots": 2}}}')
    c = curves.group_curve("mappo", [run], "success", window=200, points=4)
    assert c.steps.tolist() == [200, 400, 600, 800] and np.allclose(c.mean, 0.5)


def test_every_backends_schema_is_read_by_the_same_names(tmp_path):
    from baselines.train.records import PROGRESS_COLUMNS

    rows = [(1000 * i, 500 * i, i, 4, 1.0, 10, 0.5, 0.75, 0.25, -0.1) for i in range(1, 5)]
    run = write_run(tmp_path / "new", rows, header=",".join(PROGRESS_COLUMNS))
    for metric, want in (("success", 0.5), ("arrived", 0.75), ("collision_episodes", 0.25),
                         ("return", 1.0), ("step_reward", -0.1)):
        c = curves.group_curve("g", [run], metric, window=1000, points=4)
        assert c.steps.tolist() == [1000, 2000, 3000, 4000] and np.allclose(c.mean, want)
    c = curves.group_curve("g", [run], "success", window=1000, points=4, x="env_steps")
    assert c.steps.tolist() == [500, 1000, 1500, 2000]


def test_bad_group_and_metric_name_the_problem(tmp_path):
    with pytest.raises(ValueError, match="expected LABEL=RUN"):
        curves.parse_group("no-runs=")
    run = write_run(tmp_path / "r", sb3_rows([0.5] * 4))
    with pytest.raises(ValueError, match="--metric must be one of"):
        curves.run_series(run, "speed")


def test_cli_prints_the_table_and_writes_the_figure(tmp_path, capsys):
    runs = [write_run(tmp_path / f"s{k}", sb3_rows([0.5 + 0.1 * k] * 6)) for k in range(2)]
    out = tmp_path / "fig.png"
    curves.main(["--group", "ppo=" + ",".join(map(str, runs)), "--out", str(out)])
    text = capsys.readouterr().out
    assert "| ppo | 2 | 6000 | 0.550 |" in text
    assert out.stat().st_size > 1000
