"""The suite's tasks as a BenchMARL task family (:class:`CobotTaskClass`), the shape of
BenchMARL's VMAS / PettingZoo task classes: one agent group ``robot`` of a batched
:class:`baselines.marl.env.CobotTorchEnv`, the global ``state`` for centralised critics."""

from __future__ import annotations

from typing import Any

import numpy as np
from benchmarl.environments.common import TaskClass
from torchrl.data import Composite
from torchrl.envs import EnvBase

from baselines.marl.env import GROUP, CobotTorchEnv


class CobotTaskClass(TaskClass):
    """A suite task as a BenchMARL task (``name``: the task, ``config``: its config fields;
    ``obs_statistics``: the run's frozen normaliser, :mod:`baselines.marl.obs_norm`, or None;
    ``extra_info``: info keys carried besides the usual ones, a Lagrangian's cost)."""

    def __init__(self, name: str, config: dict[str, Any],
                 obs_statistics: dict[str, np.ndarray] | None = None,
                 extra_info: tuple[str, ...] = ()) -> None:
        super().__init__(name, config)
        self.obs_statistics = obs_statistics
        self.extra_info = tuple(extra_info)

    def get_env_fun(self, num_envs: int, continuous_actions: bool, seed: int | None,
                    device: Any) -> Any:
        """A factory of a batched :class:`CobotTorchEnv` of ``num_envs`` envs."""
        name, config, stats, extra = self.name, dict(self.config), self.obs_statistics, self.extra_info
        return lambda: CobotTorchEnv(name, config, num_envs=num_envs, seed=int(seed or 0),
                                     device=str(device), obs_statistics=stats, extra_info=extra)

    def supports_continuous_actions(self) -> bool:
        """Actions are ``Box(-1, 1, (6,))`` per robot."""
        return True

    def supports_discrete_actions(self) -> bool:
        """No discrete actions."""
        return False

    def max_steps(self, env: EnvBase) -> int:
        """The env's time limit in steps."""
        return int(env.max_steps)

    def has_render(self, env: EnvBase) -> bool:
        """Rendering is off in training."""
        return False

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        """One group of every robot."""
        return dict(env.group_map)

    def _group_keys(self, env: EnvBase, keep: str) -> Composite:
        spec = env.full_observation_spec_unbatched.clone()
        for key in list(spec[GROUP].keys()):
            if key != keep:
                del spec[GROUP][key]
        del spec["state"]
        return spec

    def observation_spec(self, env: EnvBase) -> Composite:
        """The robots' observations."""
        return self._group_keys(env, "observation")

    def info_spec(self, env: EnvBase) -> Composite | None:
        """The numeric info keys of :func:`baselines.marl.env.info_keys`."""
        return self._group_keys(env, "info")

    def state_spec(self, env: EnvBase) -> Composite | None:
        """``state()`` for centralised critics."""
        return Composite({"state": env.full_observation_spec_unbatched["state"].clone()})

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        """No action masks."""
        return None

    def action_spec(self, env: EnvBase) -> Composite:
        """The group's actions."""
        return env.full_action_spec_unbatched

    @staticmethod
    def env_name() -> str:
        """BenchMARL's name of this environment family."""
        return "cobot"
