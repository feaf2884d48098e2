"""``cobot train --backend rllib --iterations 1`` smoke test (runs where the rllib extra is)."""

import json

import pytest

pytest.importorskip("ray.rllib")

from baselines.cli import main  # noqa: E402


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
