"""Study driver, perfect-tracking callback and the ``cobot estimate`` command."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from agents.estimation.estimator import EstimatorConfig
from agents.estimation.study import PerfectTracking, run_estimation_study, summarise
from baselines.paper.fig8_estimate import TRACKERS, main
from cobot_envs.robots.cobot import CobotModel


def test_perfect_tracking_callback_contract(trajectory, load) -> None:  # noqa: ANN001
    track = PerfectTracking(cycles=3, sample_hz=10.0)
    t, pose, wrench, sat = track(trajectory, CobotModel(), load, 0)
    assert t.shape == (600,) and pose.shape == (600, 6) and wrench.shape == (600, 6)
    assert 0.0 <= sat <= 1.0
    t2, pose2, _, _ = track(trajectory, CobotModel(), load, 0)
    assert np.array_equal(pose, pose2)  # seeded


def test_noise_free_study_recovers_every_load(trajectory, load) -> None:  # noqa: ANN001
    loads = [load, load.__class__(mass=12.0, com_offset=[0.0, 0.1, -0.05],
                                  inertia_com=load.inertia_com * 1.3)]
    track = PerfectTracking(cycles=2, sample_hz=10.0, pose_noise_std=(0.0,) * 6)
    seen: list[dict] = []
    recs = run_estimation_study(loads, [trajectory], track, config=EstimatorConfig(n_end=4),
                                on_done=seen.append)
    assert len(recs) == 2
    assert seen == recs  # the progress callback sees every record, in order
    for r in recs:
        assert r["errors"]["mass_pct"] < 1e-6 and r["errors"]["inertia_pct"] < 1e-6
        assert r["n_selected"] == 3
    s = summarise(recs)
    assert s["with_numbers"] == 2 and s["median"]["com_offset_pct"] < 1e-6


@pytest.mark.slow
def test_cli_writes_results_and_figure(tmp_path: Path) -> None:
    assert TRACKERS == ("perfect", "pd", "nmpc")
    out = tmp_path / "fig8"
    status = main(["estimate", "--loads", "2", "--trajectories", "1", "--seed", "3",
                    "--out", str(out), "--restarts", "1", "--cycles", "3", "--period", "10",
                    "--sample-hz", "10", "--harmonics", "2", "--n-end", "4"])
    data = json.loads((out / "results.json").read_text())
    assert status == 0
    assert len(data["estimates"]) == 2 and "j1" in data["summary"]
    est = data["estimates"][0]
    for key in ("truth", "params", "errors", "cond_w", "n_selected", "wall_time_s"):
        assert key in est
    for key in ("mass_pct", "inertia_pct", "com_offset_pct", "mass_abs", "inertia_abs",
                "com_offset_abs"):
        assert key in est["errors"]
    assert 0.0 < data["load_acceptance_rate"] <= 1.0
    assert (out / "fig8.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
