"""Every shipped weights file loads, fits its task's spaces, carries its manifest and is named
after the ``cobot evaluate`` row it is scored on (``navigation-1``, ``navigation`` ...)."""

import json

import numpy as np
import pytest

from agents.policies.learned import WEIGHTS_DIR, LearnedPolicy
from baselines.evaluate.plan import eval_rows, weights_candidates
from cobot_envs import registry

SHIPPED = sorted(WEIGHTS_DIR.glob("*.safetensors"))
#: Run directories kept beside the rows (docs/rl_results.md), scored with ``--weights``.
STUDIES = sorted(WEIGHTS_DIR.glob("studies/*/policy.safetensors"))


@pytest.mark.parametrize("path", SHIPPED + STUDIES,
                         ids=[p.stem for p in SHIPPED] + [p.parent.name for p in STUDIES])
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


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_shipped_weights_are_named_after_their_row(path) -> None:
    """The evaluator finds the file for a row with the manifest's task and robot count."""
    manifest = json.loads(path.with_suffix(".json").read_text())
    n = manifest["config"]["env_config"].get("n_robots", 1)
    rows = [(name, task, cfg) for name, task, cfg, variant in eval_rows()
            if path in weights_candidates(name, task, variant)]
    assert rows, f"{path.name} is not looked up by any row of {[r[0] for r in eval_rows()]}"
    for name, task, cfg in rows:
        assert manifest["task"] == task, (path.name, name)
        assert registry.make_task(task, **cfg).config.n_robots == n, (path.name, name)


def test_navigation_1_weights_are_shipped() -> None:
    assert (WEIGHTS_DIR / "navigation-1.safetensors").is_file()
    assert (WEIGHTS_DIR / "navigation-1_progress.csv").is_file()
