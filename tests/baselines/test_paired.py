"""``python -m baselines.paired``: episodes joined by seed, exact McNemar, mean over seeds."""

import json

import pytest

from baselines import paired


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
