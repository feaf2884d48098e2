"""Golden digests: SHA-256 of seeded rollouts of every task, stored, and compared bitwise.

Any change to the simulator, a task, an action mode, the observations, rewards,
flags or infos changes a digest and fails this test. A refactor keeps them all
equal; a change of behaviour regenerates them on purpose and says why::

    COBOT_UPDATE_GOLDEN=1 .venv/bin/python -m pytest -q tests/test_golden.py

The cases: every task x action mode (random actions), the scripted expert of
each task (and both transport variants), with N = 1 and 4 robots, sensor and
actuator noise, rotor lag, a stuck rotor and ``exact_free_flight``.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import cobot_envs

GOLDEN = Path(__file__).with_name("golden_digests.json")
MODES = ("rotor", "wrench", "setpoint", "velocity")
TASKS = ("navigation", "approach", "grasp", "transport", "placement", "unload")
NOISY = {"position_noise": 0.01, "attitude_noise": 0.01, "velocity_noise": 0.01,
         "rate_noise": 0.01, "actuator_noise": 0.02}


def _cases() -> dict[str, tuple[str, str, dict[str, Any], int]]:
    """name -> (task, driver, config, steps); driver is 'random' or a scripted variant."""
    cases: dict[str, tuple[str, str, dict[str, Any], int]] = {}
    for task in TASKS:
        for mode in MODES:
            cases[f"{task}-{mode}-random"] = (task, "random", {"action_mode": mode}, 60)
    multi = {"navigation": 4, "transport": 4, "placement": 2, "unload": 2, "grasp": 2}
    for task, n in multi.items():
        extra = {"n_loads": 2} if task == "unload" else {}
        cases[f"{task}-n{n}-random-noisy"] = (task, "random", {"n_robots": n, **NOISY, **extra}, 60)
    cases["navigation-lag-stuck"] = ("navigation", "random",
                                     {"n_robots": 4, "rotor_lag": 0.05,
                                      "rotor_failure_probability": 1.0,
                                      "rotor_failure_value": 0.3}, 80)
    cases["transport-exact"] = ("transport", "random", {"n_robots": 2, "exact_free_flight": True}, 60)
    cases["approach-exact-setpoint"] = ("approach", "random",
                                        {"exact_free_flight": True, "action_mode": "setpoint"}, 60)
    scripted = {"navigation": ({"n_robots": 4}, "default"), "approach": ({}, "default"),
                "grasp": ({}, "default"), "placement": ({}, "default"),
                "unload": ({"n_loads": 1}, "default")}
    for task, (cfg, variant) in scripted.items():
        cases[f"{task}-scripted"] = (task, variant, cfg, 240)
    cases["transport-scripted-centralised"] = ("transport", "centralised", {"n_robots": 2}, 240)
    cases["transport-scripted-decentralised"] = ("transport", "decentralised", {"n_robots": 4}, 240)
    cases["navigation-scripted-noisy-setpoint"] = ("navigation", "default",
                                                   {"n_robots": 1, "action_mode": "setpoint", **NOISY},
                                                   240)
    cases["approach-scripted-velocity"] = ("approach", "default", {"action_mode": "velocity"}, 240)
    return cases


CASES = _cases()


def _float(x: Any) -> Any:
    """JSON-able form that keeps every bit of a float (repr of a float is exact)."""
    if isinstance(x, dict):
        return {str(k): _float(v) for k, v in sorted(x.items())}
    if isinstance(x, (list, tuple)):
        return [_float(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tobytes().hex()
    if isinstance(x, (float, np.floating)):
        return "nan" if math.isnan(x) else float(x).hex()
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    return str(x)


def digest(task: str, driver: str, config: dict[str, Any], steps: int, seed: int = 11) -> str:
    """SHA-256 of every observation, state, reward, flag and info of one seeded rollout."""
    env = cobot_envs.parallel_env(task, **config)
    h = hashlib.sha256()
    obs, infos = env.reset(seed=seed)
    if driver == "random":
        rng = np.random.default_rng(seed + 1)
        policy = None
    else:
        from agents.policies.registry import make_scripted

        policy = make_scripted(task, env, None if driver == "default" else driver)
        if hasattr(policy, "reset"):
            policy.reset()
    start = True
    for _ in range(steps):
        h.update(json.dumps(_float({"obs": obs, "infos": infos})).encode())
        h.update(np.asarray(env.state()).tobytes())
        if not env.agents:
            break
        if policy is None:
            act = {a: rng.uniform(-1.1, 1.1, 6) for a in env.agents}
        else:
            act, _ = policy.predict(obs, episode_start=start)
            start = False
        obs, rew, term, trunc, infos = env.step(act)
        h.update(json.dumps(_float([rew, term, trunc])).encode())
    env.close()
    return h.hexdigest()


def _stored() -> dict[str, str]:
    return json.loads(GOLDEN.read_text()) if GOLDEN.exists() else {}


@pytest.mark.parametrize("name", sorted(CASES))
def test_golden_digest(name: str) -> None:
    got = digest(*CASES[name])
    if os.environ.get("COBOT_UPDATE_GOLDEN"):
        stored = _stored()
        stored[name] = got
        GOLDEN.write_text(json.dumps(dict(sorted(stored.items())), indent=1) + "\n")
        return
    stored = _stored()
    assert name in stored, f"no golden digest for {name!r}: regenerate with COBOT_UPDATE_GOLDEN=1"
    assert got == stored[name], (f"rollout {name!r} changed bitwise: {CASES[name]}; if the change "
                                 "is meant, regenerate with COBOT_UPDATE_GOLDEN=1 and say why")


def test_golden_file_has_no_stale_cases() -> None:
    assert set(_stored()) == set(CASES)
