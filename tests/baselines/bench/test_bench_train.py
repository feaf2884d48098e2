"""``cobot bench train``: one row per task, a rate per backend (or 'not installed')."""

from __future__ import annotations

import importlib.util

import pytest

pytest.importorskip("stable_baselines3")

from baselines.bench.train import bench_training  # noqa: E402


@pytest.mark.slow
def test_bench_training_reports_every_backend() -> None:
    rows = bench_training(tasks=["grasp"], batch=64, iterations=1, n_envs=2, runners=(0,))
    assert [r["task"] for r in rows] == ["grasp"] and rows[0]["robots"] == 1
    row = rows[0]
    for key in ("sb3-dummy", "sb3-subproc"):
        assert isinstance(row[key], float) and row[key] > 0.0
    if importlib.util.find_spec("ray") is None:
        assert row["rllib-0"] == "not installed"
    else:
        assert isinstance(row["rllib-0"], float) and row["rllib-0"] > 0.0
