"""Bitwise determinism of seeded rollouts, in one process and across two processes."""

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import cobot_envs

ROOT = Path(__file__).resolve().parents[2]


def rollout_digest(task: str, seed: int, steps: int, render_mode: str | None = None,
                   **config) -> tuple[str, list]:
    """SHA-256 of every observation, reward, flag and info of a seeded random rollout."""
    env = cobot_envs.parallel_env(task, render_mode=render_mode, **config)
    h = hashlib.sha256()
    obs, infos = env.reset(seed=seed)
    rng = np.random.default_rng(seed + 1)
    trace = []
    for _ in range(steps):
        for a in sorted(obs):
            h.update(obs[a].tobytes())
        h.update(json.dumps(infos, sort_keys=True, default=str).encode())
        if not env.agents:
            break
        acts = {a: rng.uniform(-1, 1, 6) for a in env.agents}
        obs, rew, term, trunc, infos = env.step(acts)
        h.update(json.dumps([rew, term, trunc], sort_keys=True).encode())
        trace.append(sum(rew.values()))
    env.close()
    return h.hexdigest(), trace


CASES = [("navigation", {"n_robots": 4, "position_noise": 0.01, "actuator_noise": 0.02}),
         ("approach", {}),
         ("transport", {"n_robots": 2, "rotor_failure_probability": 1.0}),
         ("unload", {"n_loads": 1, "action_mode": "setpoint"})]


@pytest.mark.slow
@pytest.mark.parametrize(("task", "config"), CASES)
def test_two_seeded_rollouts_are_bitwise_equal(task: str, config: dict) -> None:
    a, ta = rollout_digest(task, 7, 40, **config)
    b, tb = rollout_digest(task, 7, 40, **config)
    assert a == b and ta == tb
    c, _ = rollout_digest(task, 8, 40, **config)
    assert c != a  # and the seed matters


@pytest.mark.slow
def test_rollouts_are_bitwise_equal_across_processes() -> None:
    code = (f"import json, sys; sys.path.insert(0, {str(ROOT)!r}); "
            "from tests.envs.test_determinism import rollout_digest, CASES; "
            "print(json.dumps([rollout_digest(t, 7, 40, **c)[0] for t, c in CASES]))"
            )
    env = {**os.environ, "PYTHONHASHSEED": "123"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env=env, cwd=ROOT)
    theirs = json.loads(out.stdout.strip().splitlines()[-1])
    ours = [rollout_digest(t, 7, 40, **c)[0] for t, c in CASES]
    assert theirs == ours


def test_unseeded_reset_continues_the_seeded_stream() -> None:
    env = cobot_envs.parallel_env("grasp")
    env.reset(seed=3)
    a = env.reset()[0]["robot_0"]
    env.reset(seed=3)
    b = env.reset()[0]["robot_0"]
    assert a.tobytes() == b.tobytes()
    env.close()


def test_visual_shapes_do_not_change_the_dynamics() -> None:
    """Envs that never draw build their bodies without visual shapes (cheaper resets);
    a rendering env has them. The rollouts are bitwise the same."""
    for task, config in (("grasp", {}), ("transport", {"n_robots": 2})):
        plain = rollout_digest(task, 3, 80, **config)
        drawn = rollout_digest(task, 3, 80, render_mode="rgb_array", **config)
        assert plain == drawn
