"""``cobot bench envs`` smoke test (figures are for the benchmark, not asserted here)."""

from cobot_envs.envs.bench import bench_envs, format_rows


def test_bench_envs_reports_env_and_floor_rates() -> None:
    rows = bench_envs(["navigation", "approach"], counts=(1, 4), steps=20, repeats=1)
    assert [(r["task"], r["robots"]) for r in rows] == [("navigation", 1), ("navigation", 4),
                                                       ("approach", 1)]  # approach: 2 at most
    for r in rows:
        assert r["env_steps_per_s"] > 0 and r["floor_steps_per_s"] > 0
        assert r["agent_steps_per_s"] == r["env_steps_per_s"] * r["robots"]
    assert "floor_steps_per_s" in format_rows(rows)
