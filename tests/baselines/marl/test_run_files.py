"""`--marl init_from=RUN` (a curriculum stage starts from another run's networks and
normaliser), `--marl normalize_advantage`, and a stopped BenchMARL run."""

from __future__ import annotations

import importlib.util
import json
import os
import signal

import numpy as np
import pytest

needs_benchmarl = pytest.mark.skipif(importlib.util.find_spec("benchmarl") is None,
                                     reason="needs the marl extra")
NAV = {"n_robots": 3, "action_mode": "velocity", "control_hz": 20, "tracker_hz": 20,
       "max_seconds": 2.0, "finish_at_goal": True}


def _cfg(out, **kw):
    from baselines.marl.config import MarlConfig

    base = dict(task="navigation", env_config=NAV, frames=100, n_envs=2, out=str(out),
                frames_per_batch=100, minibatch_size=50, minibatch_iters=2, hidden=[16, 16],
                checkpoint_every=100, obs_norm=True, seed=4)
    return MarlConfig(**{**base, **kw})


@pytest.mark.slow
@needs_benchmarl
def test_a_stage_starts_from_the_source_networks_and_normaliser(tmp_path):
    from safetensors.numpy import load_file

    from baselines.marl import obs_norm
    from baselines.marl.benchmarl import actor_layers, build_experiment, train_benchmarl
    from baselines.marl.run_files import load_networks, newest_checkpoint, stage_source

    first = tmp_path / "first"
    train_benchmarl(_cfg(first), argv=["train"])
    # stage 2: the paper's termination, another reward, another seed
    stage = _cfg(tmp_path / "second", env_config={**NAV, "finish_at_goal": False,
                                                 "goal_bonus": 0.1}, init_from=str(first), seed=5)
    source = stage_source(stage)
    assert source["frames"] == 100 and source["checkpoint"] == "checkpoint_100.pt"
    stats = obs_norm.load_statistics(first)
    exp = build_experiment(stage, tmp_path / "probe", [], None, stats)
    fresh = [layer.weight.detach().numpy().copy() for layer in actor_layers(exp)]
    load_networks(exp, newest_checkpoint(first))
    exported = load_file(str(first / "policy.safetensors"))
    loaded = [layer.weight.detach().numpy() for layer in actor_layers(exp)]
    np.testing.assert_array_equal(loaded[0], exported["pi.0.weight"])
    np.testing.assert_array_equal(loaded[-1][:6], exported["action.weight"])  # loc rows
    assert not np.array_equal(fresh[0], loaded[0])  # seed 5's own init was replaced

    manifest = train_benchmarl(stage, argv=["train"])
    assert manifest["init_from"] == {"run": str(first), "checkpoint": "checkpoint_100.pt",
                                     "frames": 100, "env_config": NAV}
    kept = obs_norm.load_statistics(tmp_path / "second")
    for key in obs_norm.KEYS:
        np.testing.assert_array_equal(kept[key], stats[key])
    on_disk = json.loads((tmp_path / "second" / "manifest.json").read_text())
    assert on_disk["init_from"]["run"] == str(first)


@needs_benchmarl
def test_a_stage_names_what_does_not_fit(tmp_path):
    from baselines.marl.run_files import stage_source

    with pytest.raises(ValueError, match="no readable BenchMARL manifest.json"):
        stage_source(_cfg(tmp_path / "b", init_from=str(tmp_path / "missing")))
    src = tmp_path / "a"
    (src / "benchmarl").mkdir(parents=True)
    (src / "manifest.json").write_text(json.dumps({"config": _cfg(src).__dict__}))
    with pytest.raises(ValueError, match="holds no readable BenchMARL checkpoint"):
        stage_source(_cfg(tmp_path / "b", init_from=str(src)))
    ck = src / "benchmarl" / "x" / "checkpoints"
    ck.mkdir(parents=True)
    import torch

    torch.save({"state": {}}, ck / "checkpoint_100.pt")
    with pytest.raises(ValueError, match="its env n_robots is 3, this run's 4"):
        stage_source(_cfg(tmp_path / "b", init_from=str(src),
                          env_config={**NAV, "n_robots": 4}))
    with pytest.raises(ValueError, match="its hidden is \\[16, 16\\], this run's \\[32, 32\\]"):
        stage_source(_cfg(tmp_path / "b", init_from=str(src), hidden=[32, 32]))
    with pytest.raises(ValueError, match=r"observation blocks \(name, size\) \[\] and this run's "
                       r"\[\('neighbor_course', 6\)\] differ"):
        stage_source(_cfg(tmp_path / "b", init_from=str(src),
                          env_config={**NAV, "course_features": True}))
    stage_source(_cfg(tmp_path / "b", init_from=str(src), env_config={**NAV, "goal_bonus": 2.0}))


@needs_benchmarl
def test_normalize_advantage_reaches_the_ppo_loss(tmp_path):
    from baselines.marl.benchmarl import build_experiment
    from baselines.marl.config import MarlConfig

    on = build_experiment(_cfg(tmp_path / "on", normalize_advantage=True), tmp_path / "on", [])
    off = build_experiment(_cfg(tmp_path / "off"), tmp_path / "off", [])
    assert on.losses["robot"].normalize_advantage is True
    assert off.losses["robot"].normalize_advantage is False  # BenchMARL's own default
    with pytest.raises(ValueError, match="normalize_advantage is a MAPPO/IPPO option"):
        MarlConfig(task="navigation", algorithm="masac", normalize_advantage=True)


@pytest.mark.slow
@needs_benchmarl
def test_a_stopped_run_closes_its_leg_at_the_last_checkpoint_and_resumes(tmp_path, monkeypatch):
    from baselines.marl import benchmarl as bm
    from baselines.marl.run_files import newest_checkpoint
    from baselines.train.legs import read_legs

    original = bm.RunRecorder.on_batch_collected

    def sigterm_on_the_third_batch(self, batch):
        if int(self.experiment.total_frames) >= 300:
            os.kill(os.getpid(), signal.SIGTERM)  # asks for the stop; the recorder takes it
        original(self, batch)

    monkeypatch.setattr(bm.RunRecorder, "on_batch_collected", sigterm_on_the_third_batch)
    cfg = _cfg(tmp_path / "run", frames=500)
    manifest = bm.train_benchmarl(cfg, argv=["train"])
    leg = read_legs(tmp_path / "run")[-1]
    # the third batch was collected, not trained on: the newest whole checkpoint is at 200
    assert leg["status"] == "stopped" and leg["to_timesteps"] == 200 * 3
    assert manifest["stopped"] is True
    assert json.loads((tmp_path / "run" / "manifest.json").read_text())["stopped"] is True
    assert newest_checkpoint(tmp_path / "run").name == "checkpoint_200.pt"
    monkeypatch.setattr(bm.RunRecorder, "on_batch_collected", original)
    again = bm.train_benchmarl(cfg, resume=True, argv=["train", "--resume"])
    legs = read_legs(tmp_path / "run")
    assert [x["status"] for x in legs] == ["stopped", "finished"]
    assert legs[1]["from_timesteps"] == 600 and again["stopped"] is False
