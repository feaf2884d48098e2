"""Scripted policies: the predict protocol, and success on a small seeded sample.

The 100-episode figures come from ``cobot evaluate --policy scripted`` (README);
here a few seeds per task keep the suite fast while still flying every phase.
"""

import numpy as np
import pytest

import cobot_envs
from agents.policies.registry import SCRIPTED, SCRIPTED_MODE, make_scripted
from baselines.evaluate.command import evaluate_policy, scripted_factory

#: (task, config, variant, seeds) of the seeded sample.
SAMPLE = [
    ("navigation", {"n_robots": 4}, None, 3),
    ("approach", {}, None, 2),
    ("approach", {"n_robots": 2}, None, 1),
    ("grasp", {"n_robots": 2}, None, 2),
    ("transport", {"n_robots": 2}, "centralised", 1),
    ("transport", {"n_robots": 2}, "decentralised", 1),
    ("transport", {"n_robots": 4}, "centralised", 1),
    ("placement", {}, None, 2),
    ("unload", {"n_robots": 2, "n_loads": 1}, None, 1),
]


@pytest.mark.slow
@pytest.mark.parametrize(("task", "config", "variant", "seeds"), SAMPLE)
def test_scripted_policy_succeeds_on_seeded_episodes(task, config, variant, seeds) -> None:
    res = evaluate_policy(task, scripted_factory(task, variant), episodes=seeds, seed=100,
                          config={**config, "action_mode": SCRIPTED_MODE[task]})
    s = res["summary"]
    assert s["success_rate"] == 1.0, res["episodes"]
    assert s["robot_collisions_total"] == 0
    if task == "navigation":
        assert s["min_separation"] >= 0.6


def test_navigation_policy_also_flies_in_setpoint_mode() -> None:
    res = evaluate_policy("navigation", scripted_factory("navigation", None), episodes=1,
                          seed=3, config={"n_robots": 2, "action_mode": "setpoint"})
    assert res["summary"]["success_rate"] == 1.0


def test_predict_accepts_vectors_batches_and_dicts() -> None:
    env = cobot_envs.parallel_env("navigation", n_robots=2)
    obs, _ = env.reset(seed=0)
    pol = make_scripted("navigation", env)
    acts, state = pol.predict(obs)
    assert set(acts) == {"robot_0", "robot_1"} and state is None
    one, _ = pol.predict(obs["robot_0"], episode_start=True)
    batch, _ = pol.predict(np.stack([obs["robot_0"], obs["robot_1"]]))
    assert one.shape == (6,) and batch.shape == (2, 6) and batch.dtype == np.float32
    np.testing.assert_allclose(batch[0], one)
    np.testing.assert_allclose(acts["robot_1"], batch[1])
    assert np.all(np.abs(batch) <= 1.0)
    env.close()


def test_policies_see_only_observations() -> None:
    """A policy built on one env acts identically on a copy of the observation stream."""
    env = cobot_envs.parallel_env("approach")
    obs, _ = env.reset(seed=4)
    a = make_scripted("approach", env)
    b = make_scripted("approach", env)
    for _ in range(30):
        act_a, _ = a.predict(obs)
        act_b, _ = b.predict({k: v.copy() for k, v in obs.items()})
        np.testing.assert_array_equal(act_a["robot_0"], act_b["robot_0"])
        obs, *_ = env.step(act_a)
    env.close()


def test_registry_covers_every_task_and_rejects_unknowns() -> None:
    assert set(SCRIPTED) == set(cobot_envs.TASKS)
    env = cobot_envs.parallel_env("transport")
    with pytest.raises(ValueError, match="variants"):
        make_scripted("transport", env, "telepathic")
    with pytest.raises(ValueError, match="no scripted policy"):
        make_scripted("docking", env)
    env = cobot_envs.parallel_env("transport", action_mode="setpoint")
    with pytest.raises(ValueError, match="action_mode"):
        make_scripted("transport", env)
