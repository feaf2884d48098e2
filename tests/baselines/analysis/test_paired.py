"""``python -m baselines.analysis.paired``: episodes joined by seed, exact McNemar, mean over seeds."""

import json

import pytest

from baselines.analysis import paired


def write_eval(path, row, successes, first_seed=0):
    path.mkdir(parents=True)
    eps = [{"seed": first_seed + i, "success": s} for i, s in enumerate(successes)]
    (path / "evaluation.json").write_text(json.dumps(
        {"results": [{"summary": {"row": "other"}, "episodes": []},
                     {"summary": {"row": row}, "episodes": eps}]}))
    return path / "evaluation.json"


def test_mcnemar_exact_values():
    assert paired.mcnemar_exact(15, 7) == pytest.approx(0.1338, abs=1e-4)  # 2 * P(X <= 7 | 22)
    assert paired.mcnemar_exact(13, 12) == 1.0
    assert paired.mcnemar_exact(0, 0) == 1.0
    assert paired.mcnemar_exact(6, 0) == pytest.approx(2 / 64)


def test_compare_pools_files_and_counts_discordant_pairs(tmp_path):
    base = paired.episode_success([write_eval(tmp_path / "a1", "nav", [1, 1, 0, 0]),
                                   write_eval(tmp_path / "a2", "nav", [1, 0], 100)], "nav")
    other = paired.episode_success([write_eval(tmp_path / "b1", "nav", [1, 0, 1, 1]),
                                    write_eval(tmp_path / "b2", "nav", [1, 1], 100)], "nav")
    r = paired.compare(base, other)
    assert (r["episodes"], r["wins"], r["losses"]) == (6, 3, 1)
    assert r["base"] == pytest.approx(3 / 6) and r["other"] == pytest.approx(5 / 6)
    assert r["p"] == pytest.approx(paired.mcnemar_exact(3, 1))


def test_errors_name_the_file_or_the_seed(tmp_path):
    f = write_eval(tmp_path / "a", "nav", [1])
    with pytest.raises(ValueError, match="no row 'grasp'"):
        paired.episode_success([f], "grasp")
    with pytest.raises(ValueError, match="seed 0 of row 'nav' is already in the pool"):
        paired.episode_success([f, f], "nav")


def test_mean_interval_over_three_seeds():
    m, lo, hi = paired.mean_interval([0.9275, 0.945, 0.935])
    assert m == pytest.approx(0.935833, abs=1e-6)
    assert hi - m == pytest.approx(m - lo) and hi - m == pytest.approx(0.02179, abs=1e-4)


def write_timed(path, rows, first_seed=0):
    """``rows``: (success, time, energy) per episode."""
    path.mkdir(parents=True)
    eps = [{"seed": first_seed + i, "success": s, "time": t, "energy": e}
           for i, (s, t, e) in enumerate(rows)]
    (path / "evaluation.json").write_text(json.dumps(
        {"results": [{"summary": {"row": "nav"}, "episodes": eps}]}))
    return path / "evaluation.json"


def test_compare_metric_uses_only_seeds_both_won(tmp_path):
    from scipy.stats import wilcoxon

    base = paired.episodes([write_timed(tmp_path / "a", [
        (1, 10.0, 5), (1, 12.0, 5), (0, 30.0, 5), (1, 11.0, 5), (1, 13.0, 5), (1, 9.0, 5),
        (1, 14.0, 5)])], "nav")
    other = paired.episodes([write_timed(tmp_path / "b", [
        (1, 9.0, 6), (1, 10.5, 6), (1, 1.0, 6), (0, 1.0, 6), (1, 12.5, 6), (1, 8.0, 6),
        (1, 12.0, 6)])], "nav")
    r = paired.compare_metric(base, other, "time")
    # seeds 2 (base lost) and 3 (other lost) are left out, whatever their times
    assert r["episodes"] == 5
    assert r["base"] == pytest.approx((10 + 12 + 13 + 9 + 14) / 5)
    assert r["diff"] == pytest.approx((-1 - 1.5 - 0.5 - 1 - 2) / 5)
    assert r["p"] == pytest.approx(wilcoxon([9, 10.5, 12.5, 8, 12], [10, 12, 13, 9, 14]).pvalue)
    assert r["p"] < 0.1
    assert paired.compare_metric(base, base, "time")["p"] == 1.0
    with pytest.raises(ValueError, match="metric 'speed': not in the episode records"):
        paired.compare_metric(base, other, "speed")


def test_main_prints_the_metric_table(tmp_path, capsys):
    a = write_timed(tmp_path / "a", [(1, 10.0, 5), (1, 12.0, 5)])
    b = write_timed(tmp_path / "b", [(1, 9.0, 6), (0, 1.0, 6)])
    paired.main(["--row", "nav", "--base", str(a), "--other", str(b)])
    out = capsys.readouterr().out
    assert "| b | time | 1 | 10 | 9 | -1 | 1 |" in out
    assert "| b | energy | 1 | 5 | 6 | +1 | 1 |" in out
