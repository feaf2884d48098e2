"""cobot-envs: zero-g simulation and learning suite for Space CoBot free-flyer fleets.

Importing the package registers the single-robot Gymnasium IDs
(``cobot/Navigation-v0`` ...) and the PettingZoo-style versioned modules
(``from cobot_envs import navigation_v0``); the simulator itself (pybullet)
loads only when an environment is built.
"""

from typing import Any

from cobot_envs import registry as _registry
from cobot_envs.registry import TASKS, EvalRow, aec_env, parallel_env, register_task

__version__ = "0.1.0"


def single_env(task: str, render_mode: str | None = None, **config: Any) -> Any:
    """The single-robot Gymnasium env of ``task`` (what ``gymnasium.make(TASKS[task].gym_id)``
    builds, without Gymnasium's wrappers): :class:`cobot_envs.envs.single.CobotEnv`."""
    from cobot_envs.envs.single import CobotEnv  # lazy: pybullet loads with the first env

    return CobotEnv(task, render_mode=render_mode, **config)


_registry.register_gymnasium()
for _name in _registry.TASKS:
    globals()[f"{_name}_v{_registry.VERSION}"] = _registry.versioned_module(_name)

__all__ = ["TASKS", "EvalRow", "aec_env", "parallel_env", "register_task", "single_env", "__version__"] + [
    f"{_n}_v{_registry.VERSION}" for _n in _registry.TASKS]
