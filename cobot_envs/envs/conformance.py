"""The conformance suite of a registered task: PettingZoo's and Gymnasium's checkers and a
bitwise determinism check, run on the task's smallest scene.

``tests/envs/test_conformance.py`` runs it over every task of
:data:`cobot_envs.registry.TASKS`; a task defined outside the package runs the same with
``check_task("my_task")`` after :func:`cobot_envs.registry.register_task`. Each check
raises (``AssertionError`` or the checker's own error) on a failure.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

import numpy as np

from cobot_envs import registry

#: Camera configurations the suite also runs (on ``approach``, tests/envs/test_conformance.py):
#: every image kind at a decimated rate, and the marker pipeline as the load detector (it
#: needs OpenCV). Small images keep them fast.
CAMERA_CONFIGS: tuple[dict[str, Any], ...] = (
    {"camera": "all", "camera_width": 64, "camera_height": 48, "camera_hz": 20},
    {"camera": "segmentation", "camera_width": 64, "camera_height": 48, "camera_hz": 30},
    {"camera": "rgb", "camera_width": 64, "camera_height": 48, "camera_hz": 15,
     "load_detector": "markers"},
)


def small(task: str, **config: Any) -> dict[str, Any]:
    """``config`` over the task's ``small_config`` (the conformance scene)."""
    return {**dict(registry.TASKS[task].small_config), **config}


def make(task: str, render_mode: str | None = None, **config: Any) -> Any:
    """The task's parallel env on its small scene."""
    return registry.parallel_env(task, render_mode=render_mode, **small(task, **config))


def check_parallel_api(task: str, num_cycles: int = 25, **config: Any) -> None:
    """``pettingzoo.test.parallel_api_test``."""
    from pettingzoo.test import parallel_api_test

    env = make(task, **config)
    parallel_api_test(env, num_cycles=num_cycles)
    env.close()


def check_aec_api(task: str, num_cycles: int = 8, **config: Any) -> None:
    """``pettingzoo.test.api_test`` on the AEC version."""
    from pettingzoo.test import api_test

    env = registry.aec_env(task, **small(task, **config))
    api_test(env, num_cycles=num_cycles)
    env.close()


def check_parallel_seed(task: str, num_cycles: int = 15, **config: Any) -> None:
    """``pettingzoo.test.parallel_seed_test``."""
    from pettingzoo.test import parallel_seed_test

    parallel_seed_test(lambda: make(task, **config), num_cycles=num_cycles)


def check_gymnasium(task: str, **config: Any) -> None:
    """Gymnasium's ``check_env`` on the single-robot env made from the task's Gymnasium ID."""
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    env = gym.make(registry.TASKS[task].gym_id, **config)
    check_env(env.unwrapped)
    env.close()


def rollout_digest(task: str, seed: int, steps: int, **config: Any) -> str:
    """SHA-256 of every observation, reward, flag and info of a seeded random rollout."""
    env = make(task, **config)
    h = hashlib.sha256()
    obs, infos = env.reset(seed=seed)
    rng = np.random.default_rng(seed + 1)
    for _ in range(steps):
        for a in sorted(obs):
            o = obs[a]
            for part in ([o[k] for k in sorted(o)] if isinstance(o, dict) else [o]):
                h.update(np.asarray(part).tobytes())  # a camera observation: each image
        h.update(json.dumps(infos, sort_keys=True, default=str).encode())
        if not env.agents:
            break
        obs, rew, term, trunc, infos = env.step({a: rng.uniform(-1, 1, 6) for a in env.agents})
        h.update(json.dumps([rew, term, trunc], sort_keys=True).encode())
    env.close()
    return h.hexdigest()


def check_determinism(task: str, seed: int = 7, steps: int = 30, **config: Any) -> None:
    """Two rollouts of one seed are bitwise equal; another seed gives another rollout."""
    first = rollout_digest(task, seed, steps, **config)
    assert rollout_digest(task, seed, steps, **config) == first, f"{task}: seed {seed} differs"
    assert rollout_digest(task, seed + 1, steps, **config) != first, f"{task}: seed ignored"


def check_task(task: str, **config: Any) -> None:
    """Every check of this module on ``task`` (``config``: over its small scene)."""
    check_parallel_api(task, **config)
    check_aec_api(task, **config)
    check_parallel_seed(task, **config)
    check_gymnasium(task, **config)
    check_determinism(task, **config)
