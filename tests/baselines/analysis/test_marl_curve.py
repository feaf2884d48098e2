"""``cobot analyse marl-curve``: the windowed rates of a run's training episodes."""

import math

import numpy as np
import pytest

from baselines.analysis import marl_curve

HEADER = ("robot_steps,env_steps,wall_seconds,episodes,return,length,success,arrived,"
          "collision_episodes,step_reward\n")


def _run(tmp_path, rows):
    (tmp_path / "progress.csv").write_text(HEADER + "".join(rows))
    return tmp_path


def test_windows_weight_each_batch_by_its_episodes(tmp_path, capsys):
    run = _run(tmp_path, [
        "400,100,1,0,,,,,,-0.5\n",                        # no episode ended
        "800,200,2,10,1,50,0.5,0.8,0.2,-0.4\n",
        "1200,300,3,30,1,50,0.9,1.0,0.6,-0.3\n",           # window 2 starts after 200
        "1600,400,4,10,1,50,0.1,0.0,1.0,-0.2\n"])
    from baselines.train.records import read_progress

    rows = marl_curve.windowed(read_progress(run), 200)
    assert [(r["start"], r["stop"], r["episodes"]) for r in rows] == [(0, 200, 10), (200, 400, 40)]
    assert rows[0]["success"] == pytest.approx(0.5) and rows[0]["arrived"] == pytest.approx(0.8)
    assert rows[1]["success"] == pytest.approx((0.9 * 30 + 0.1 * 10) / 40)
    assert rows[1]["collision_episodes"] == pytest.approx((0.6 * 30 + 1.0 * 10) / 40)
    marl_curve.main([str(run), "--windows", "200"])
    out = capsys.readouterr().out
    assert "| 0.00-0.00M | 10 | 50.0% | 80.0% | 20.0% |" in out
    assert "| 40 | 70.0% | 75.0% | 70.0% |" in out


def test_a_window_without_episodes_has_no_rate_and_bad_widths_are_refused(tmp_path):
    from baselines.train.records import read_progress

    p = read_progress(_run(tmp_path, ["400,100,1,0,,,,,,-0.5\n"]))
    (row,) = marl_curve.windowed(p, 1000)
    assert row["episodes"] == 0 and all(math.isnan(row[k]) for k in marl_curve.WINDOW_RATES)
    with pytest.raises(ValueError, match="must be > 0"):
        marl_curve.windowed(p, 0)
    with pytest.raises(SystemExit):
        marl_curve.main([str(tmp_path)])  # neither --out nor --windows
    assert np.isnan(p["success"]).all()


def test_a_column_the_run_does_not_log_prints_as_a_dash(tmp_path, capsys):
    run = _run(tmp_path, ["800,200,2,10,1,50,0.5,,0.2,-0.4\n"])  # no arrival column values
    marl_curve.main([str(run), "--windows", "1000"])
    assert "| 10 | 50.0% | - | 20.0% |" in capsys.readouterr().out
