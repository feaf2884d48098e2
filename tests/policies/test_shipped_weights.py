"""Every shipped weights file loads, fits its task's spaces and carries its manifest."""

import json

import numpy as np
import pytest

from agents.policies.learned import WEIGHTS_DIR, LearnedPolicy
from cobot_envs import registry

SHIPPED = sorted(WEIGHTS_DIR.glob("*.safetensors"))


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_shipped_weights_match_their_env(path) -> None:
    manifest = json.loads(path.with_suffix(".json").read_text())
    for key in ("command", "config", "seed", "timesteps", "wall_time_s", "success_rate"):
        assert key in manifest
    assert manifest["command"].startswith("cobot train ")
    env = registry.parallel_env(manifest["task"], **manifest["config"]["env_config"])
    agent = env.possible_agents[0]
    pol = LearnedPolicy(path, observation_dim=env.observation_space(agent).shape[0],
                        action_dim=env.action_space(agent).shape[0])
    obs, _ = env.reset(seed=0)
    act, _ = pol.predict(obs)
    assert set(act) == set(obs)
    assert all(np.all(np.abs(a) <= 1) and np.all(np.isfinite(a)) for a in act.values())
    env.close()
