"""`--marl cost=KEY`: the Lagrangian's update, its file across `--resume`, and the rewards
BenchMARL trains on."""

from __future__ import annotations

import csv
import importlib.util
import math

import numpy as np
import pytest

from baselines.marl.lagrangian import MIN_MULTIPLIER, Lagrangian

needs_benchmarl = pytest.mark.skipif(importlib.util.find_spec("benchmarl") is None,
                                     reason="needs the marl extra")


def test_the_multiplier_follows_the_cost_rate_in_log_space():
    lag = Lagrangian("cost", limit=0.01, multiplier=2.0, step=0.1)
    assert lag.next_multiplier(0.01) == pytest.approx(2.0)  # at the bound: unchanged
    assert lag.next_multiplier(0.015) == pytest.approx(2.0 * math.exp(0.05))  # half over
    assert lag.next_multiplier(0.02) == pytest.approx(2.0 * math.exp(0.1))
    assert lag.next_multiplier(0.5) == pytest.approx(2.0 * math.exp(0.1))  # at most exp(step)
    assert lag.next_multiplier(0.0) == pytest.approx(2.0 * math.exp(-0.1))  # slack: it falls
    capped = Lagrangian("cost", limit=0.01, multiplier=99.0, step=0.1, max_multiplier=100.0)
    assert capped.next_multiplier(1.0) == 100.0
    floor = Lagrangian("cost", limit=0.01, multiplier=MIN_MULTIPLIER, step=0.1)
    assert floor.next_multiplier(0.0) == MIN_MULTIPLIER
    with pytest.raises(ValueError, match="cost rate must be finite"):
        lag.next_multiplier(float("nan"))


def test_before_start_the_multiplier_waits():
    lag = Lagrangian("cost", limit=0.01, multiplier=1.0, step=0.1, start=200)
    assert not lag.active(200) and lag.active(300)
    assert lag.row(200, 0.5) == {"env_steps": 200, "cost_rate": 0.5, "multiplier": 1.0,
                                 "next_multiplier": 1.0}
    row = lag.row(300, 0.5)
    assert row["multiplier"] == 1.0 and row["next_multiplier"] == pytest.approx(math.exp(0.1))
    assert lag.multiplier == pytest.approx(math.exp(0.1))


@pytest.mark.parametrize("field,value,match", [
    ("limit", 0.0, "cost_limit"), ("multiplier", 0.0, "cost_multiplier"),
    ("step", 2.0, "cost_step"), ("start", -1, "cost_start")])
def test_bad_settings_name_their_option(field, value, match):
    kw = {"limit": 0.01, "multiplier": 1.0, "step": 0.1, "start": 0, field: value}
    with pytest.raises(ValueError, match=match):
        Lagrangian("cost", **kw)


def test_a_resumed_run_takes_the_multiplier_of_its_checkpoint(tmp_path):
    lag = Lagrangian("cost", limit=0.01, multiplier=1.0, step=0.1)
    for frames, rate in ((100, 0.5), (200, 0.5), (300, 0.5)):
        lag.append(tmp_path, lag.row(frames, rate))
    assert lag.multiplier == pytest.approx(math.exp(0.3))
    again = Lagrangian("cost", limit=0.01, multiplier=1.0, step=0.1)
    again.restore(tmp_path, 200)  # the checkpoint at 200: the third row is trained again
    assert again.multiplier == math.exp(0.1) * math.exp(0.1)  # exactly: written in full
    with (tmp_path / "lagrangian.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["env_steps"]) for r in rows] == [100, 200]
    fresh = Lagrangian("cost", limit=0.01, multiplier=3.0, step=0.1)
    fresh.restore(tmp_path / "nowhere", 200)
    assert fresh.multiplier == 3.0


def test_the_option_names_the_costs_the_task_has():
    from baselines.marl.config import MarlConfig

    assert MarlConfig(task="navigation", cost="cost").lagrangian().key == "cost"
    assert MarlConfig(task="navigation").lagrangian() is None
    with pytest.raises(ValueError, match=r"one of \('cost',\), got 'cost_separation'"):
        MarlConfig(task="navigation", cost="cost_separation")
    with pytest.raises(ValueError, match="a MAPPO/IPPO option"):
        MarlConfig(task="navigation", algorithm="masac", cost="cost")
    with pytest.raises(ValueError, match="cost_limit"):
        MarlConfig(task="navigation", cost="cost", cost_limit=-1.0)


@pytest.mark.slow
@needs_benchmarl
def test_benchmarl_trains_on_the_penalised_rewards(tmp_path, monkeypatch):
    """A run whose every robot step costs 1 (``wall_clearance`` 1 m: always near a wall):
    each batch's rewards drop by the multiplier it was trained with, which then grows."""
    import torch

    from baselines.marl import benchmarl as bm
    from baselines.marl.config import MarlConfig

    seen = []
    original = bm.RunRecorder.penalise

    def record(self, batch, frames):
        before = batch.get(("next", "robot", "reward")).clone()
        cost = batch.get(("next", "robot", "info", "cost")).clone()
        used = self.lagrangian.multiplier
        original(self, batch, frames)
        seen.append((frames, used, before, cost, batch.get(("next", "robot", "reward")).clone()))

    monkeypatch.setattr(bm.RunRecorder, "penalise", record)
    nav = {"n_robots": 3, "action_mode": "velocity", "control_hz": 20, "tracker_hz": 20,
           "max_seconds": 2.0, "wall_clearance": 1.0}
    cfg = MarlConfig(task="navigation", env_config=nav, frames=300, n_envs=2,
                     out=str(tmp_path / "run"), frames_per_batch=100, minibatch_size=50,
                     minibatch_iters=1, hidden=[16, 16], checkpoint_every=100, seed=1,
                     cost="cost", cost_limit=0.5, cost_multiplier=2.0, cost_step=0.2,
                     cost_start=100)
    bm.train_benchmarl(cfg, argv=["train"])
    assert [s[0] for s in seen] == [100, 200, 300]
    for frames, used, before, cost, after in seen:
        assert float(cost.min()) >= 1.0  # every robot near a wall on every step
        expected = before if frames <= 100 else before - used * cost.unsqueeze(-1)
        torch.testing.assert_close(after, expected)
    assert [s[1] for s in seen] == pytest.approx([2.0, 2.0, 2.0 * math.exp(0.2)])
    with (tmp_path / "run" / "lagrangian.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert np.allclose([float(r["next_multiplier"]) for r in rows],
                       [2.0, 2.0 * math.exp(0.2), 2.0 * math.exp(0.4)], rtol=1e-5)
    assert all(float(r["cost_rate"]) >= 1.0 for r in rows)
