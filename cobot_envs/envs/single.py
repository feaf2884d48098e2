"""CobotEnv: the single-robot Gymnasium adapter of a task (``cobot/<Task>-v0``).

It drives a :class:`CobotParallelEnv` with one robot (``n_robots=1`` by
default; other robots of a scene, if any, hold still) and exposes that
robot's observation, reward, termination and info. Seeding follows
Gymnasium: ``reset(seed=s)`` seeds ``self.np_random``, from which each
episode's seed is drawn.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from cobot_envs import registry
from cobot_envs.envs.parallel import episode_seed, render_modes
from cobot_envs.validation import check_seed


def single_robot_config(task: str, config: dict[str, Any]) -> dict[str, Any]:
    """The config of ``task``'s single-robot variant: the task's ``single_defaults``
    (:class:`cobot_envs.registry.TaskSpec`), then ``config`` over them.

    Raises:
        ValueError: On an unknown task, naming the registered ones.
    """
    spec = registry.TASKS.get(task)
    if spec is None:
        raise ValueError(f"unknown task {task!r}; registered tasks: {list(registry.TASKS)}")
    return {**dict(spec.single_defaults), **config}


class CobotEnv(gym.Env):
    """Single-robot Gymnasium env of a registered task (see the task's docstring).

    Args:
        task: Registered task name (``navigation``, ``approach``, ...).
        render_mode: ``None``, ``"rgb_array"`` or ``"human"``.
        **config: Task config fields (defaults: the task's single-robot defaults).
    """

    metadata: dict[str, Any] = {"render_modes": render_modes(), "render_fps": 30}

    def __init__(self, task: str = "navigation", render_mode: str | None = None,
                 **config: Any) -> None:
        merged = single_robot_config(task, config)
        self.task_name = task
        self.par = registry.parallel_env(task, render_mode=render_mode, **merged)
        self.__doc__ = self.par.__doc__
        self.agent = self.par.possible_agents[0]
        self.others = self.par.possible_agents[1:]
        self.observation_space = self.par.observation_space(self.agent)
        self.action_space = self.par.action_space(self.agent)
        self.observation_slices = self.par.observation_slices
        self.render_mode = render_mode
        self.metadata = {**type(self).metadata, "render_fps": self.par.metadata["render_fps"]}
        self._hold = np.zeros(6, dtype=np.float32)

    @property
    def task(self) -> Any:
        """The task instance."""
        return self.par.task

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode (Gymnasium seeding)."""
        super().reset(seed=None if seed is None else check_seed("seed", seed))
        obs, infos = self.par.reset(seed=episode_seed(self.np_random), options=options)
        return obs[self.agent], infos[self.agent]

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One control step of the robot (others, if any, get a zero action)."""
        if not self.par.agents:
            raise RuntimeError("step() called after the episode ended (or before reset())")
        actions = {self.agent: action}
        actions.update({a: self._hold for a in self.others if a in self.par.agents})
        obs, rew, term, trunc, infos = self.par.step(actions)
        return (obs[self.agent], rew[self.agent], term[self.agent], trunc[self.agent],
                infos[self.agent])

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        """See :meth:`CobotParallelEnv.render`."""
        return self.par.render()

    def close(self) -> None:
        """Release the pybullet clients."""
        self.par.close()
