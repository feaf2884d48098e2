"""``cobot bench envs`` smoke test (figures are for the benchmark, not asserted here)."""

from cobot_envs.envs.bench import bench_envs, format_rows


def test_bench_envs_reports_env_and_floor_rates() -> None:
    rows = bench_envs(["navigation", "approach"], counts=(1, 4), steps=20, repeats=1)
    assert [(r["task"], r["robots"]) for r in rows] == [("navigation", 1), ("navigation", 4),
                                                       ("approach", 1)]  # approach: 2 at most
    for r in rows:
        assert r["env_steps_per_s"] > 0 and r["floor_steps_per_s"] > 0
        assert r["agent_steps_per_s"] == r["env_steps_per_s"] * r["robots"]
        assert r["interface_steps_per_s"] > 0
        assert r["interface_ratio"] == r["interface_steps_per_s"] / r["floor_steps_per_s"]
    table = format_rows(rows)
    assert "floor_steps_per_s" in table and "step_ratio" in table and "interface_ratio" in table


def test_bench_separates_the_time_spent_in_resets() -> None:
    # random actions end grasp episodes every few dozen steps: resets are counted and
    # timed, and the step path alone is faster than the steps with resets
    (row,) = bench_envs(["grasp"], counts=(1,), steps=200, repeats=1)
    assert row["resets_per_1k_steps"] >= 5.0
    assert row["reset_ms"] > 0.0
    assert row["step_ratio"] > row["ratio"] > 0.0
    (nav,) = bench_envs(["navigation"], counts=(1,), steps=50, repeats=1)
    assert nav["resets_per_1k_steps"] == 0.0 and nav["reset_ms"] == 0.0
    assert nav["step_ratio"] == nav["ratio"]
