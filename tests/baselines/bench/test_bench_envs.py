"""``cobot bench envs``: rows, fields and their consistency (values, never timing thresholds)."""

import statistics

import pytest

from baselines.bench.envs import COLUMNS, bench_envs, format_rows


@pytest.mark.slow
def test_bench_envs_reports_env_and_floor_rates() -> None:
    rows = bench_envs(["navigation", "approach"], counts=(1, 4), steps=20, repeats=1, runs=3,
                      sustained_steps=30)
    assert [(r["task"], r["robots"]) for r in rows] == [("navigation", 1), ("navigation", 4),
                                                       ("approach", 1)]  # approach: 2 at most
    for r in rows:
        assert r["env_steps_per_s"] > 0 and r["floor_steps_per_s"] > 0
        assert r["agent_steps_per_s"] == r["env_steps_per_s"] * r["robots"]
        assert r["interface_steps_per_s"] > 0
        assert r["interface_ratio"] == r["interface_steps_per_s"] / r["floor_steps_per_s"]
    table = format_rows(rows)
    assert "floor_steps_per_s" in table and "step_ratio" in table and "interface_ratio" in table
    assert table.splitlines()[0].split("|")[4].strip() == "sustained_steps_per_s"  # the headline
    assert len(table.splitlines()) == 1 + len(rows)


def test_sustained_headline_is_the_median_of_whole_episode_runs() -> None:
    # every row carries the sustained headline beside the best burst, and the fields agree
    (row,) = bench_envs(["grasp"], counts=(1,), steps=40, repeats=1, runs=3, sustained_steps=150)
    assert set(COLUMNS) <= set(row)
    runs = row["sustained_runs"]
    assert len(runs) == 3 and all(r > 0.0 for r in runs)
    assert row["sustained_steps_per_s"] == statistics.median(runs)
    assert row["sustained_agent_steps_per_s"] == row["sustained_steps_per_s"] * row["robots"]
    assert row["sustained_ratio"] == pytest.approx(row["sustained_steps_per_s"]
                                                   / row["floor_steps_per_s"], rel=1e-12)
    # whole episodes: at least the asked steps, random grasp episodes end within the run
    assert all(s >= 150 for s in row["sustained_env_steps"])
    assert all(e >= 2 for e in row["sustained_episodes"])


def test_a_sustained_run_plays_whole_time_limited_episodes() -> None:
    # navigation never ends early under random actions (no termination): one sustained
    # run with the default length is exactly one episode of max_steps, reset included
    import numpy as np

    from baselines.bench.envs import sustained_run
    from cobot_envs import registry

    env = registry.parallel_env("navigation", n_robots=1, max_seconds=1.0)
    rate, steps, episodes = sustained_run(env, env.max_steps, np.random.default_rng(0), seed=5)
    assert (steps, episodes) == (env.max_steps, 1) and rate > 0.0
    rate, steps, episodes = sustained_run(env, env.max_steps + 1, np.random.default_rng(0), seed=5)
    assert (steps, episodes) == (2 * env.max_steps, 2)
    with pytest.raises(ValueError, match="min_steps"):
        sustained_run(env, 0, np.random.default_rng(0), seed=5)
    env.close()


def test_bench_separates_the_time_spent_in_resets() -> None:
    # random actions end grasp episodes every few dozen steps: resets are counted and
    # timed, and the step path alone is faster than the steps with resets
    (row,) = bench_envs(["grasp"], counts=(1,), steps=200, repeats=1, runs=1, sustained_steps=1)
    assert row["resets_per_1k_steps"] >= 5.0
    assert row["reset_ms"] > 0.0
    assert row["step_ratio"] > row["ratio"] > 0.0
    (nav,) = bench_envs(["navigation"], counts=(1,), steps=50, repeats=1, runs=1, sustained_steps=1)
    assert nav["resets_per_1k_steps"] == 0.0 and nav["reset_ms"] == 0.0
    assert nav["step_ratio"] == nav["ratio"]
