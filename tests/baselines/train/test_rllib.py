"""``cobot train --backend rllib --iterations 1`` smoke test (runs where the rllib extra is)."""

import json
import os

import pytest

pytest.importorskip("ray.rllib")

from baselines.cli import build_parser, main  # noqa: E402
from baselines.train import rllib as train_rllib  # noqa: E402
from baselines.train.command import config_from_args  # noqa: E402


@pytest.mark.parametrize("n_robots", [2])
def test_rllib_one_iteration_shared_policy(tmp_path, n_robots: int) -> None:
    out = tmp_path / "rl"
    assert main(["train", "navigation", "--backend", "rllib", "--iterations", "1",
                 "--n-robots", str(n_robots), "--env", "control_hz=10", "--env", "max_seconds=5",
                 "--out", str(out)]) == 0
    manifest = json.loads((out / "rllib_manifest.json").read_text())
    assert manifest["iterations"] == 1 and manifest["env_steps"] >= 256
    assert manifest["config"]["env_config"]["n_robots"] == n_robots
    assert (out / "rllib_checkpoint").is_dir()
    ray_info = manifest["ray"]  # 0 env runners: the driver's local runner sampled
    assert ray_info["env_runners"] == [{"node_id": ray_info["nodes"][0]["node_id"],
                                        "node_ip": ray_info["env_runners"][0]["node_ip"],
                                        "pid": os.getpid()}]
    assert ray_info["env_runner_nodes"] == 1 and len(ray_info["nodes"]) == 1


def test_address_reaches_ray_init(monkeypatch) -> None:
    """``--address`` joins that cluster (no local Ray with its own CPU count is started);
    without it a local Ray gets one CPU per env runner plus the driver's."""
    import ray

    calls: list[dict] = []
    monkeypatch.setattr(ray, "is_initialized", lambda: False)
    monkeypatch.setattr(ray, "init", lambda **kw: calls.append(kw))
    args = build_parser().parse_args(["train", "navigation", "--backend", "rllib", "--address",
                                      "127.0.0.1:6380", "--num-env-runners", "3"])
    cfg = config_from_args(args)
    assert cfg.address == "127.0.0.1:6380" and cfg.num_env_runners == 3
    train_rllib.init_ray(cfg)
    args = build_parser().parse_args(["train", "navigation", "--backend", "rllib",
                                      "--num-env-runners", "3"])
    train_rllib.init_ray(config_from_args(args))
    assert calls[0] == {"address": "127.0.0.1:6380", "ignore_reinit_error": True}
    assert calls[1]["num_cpus"] == 4 and "address" not in calls[1]
