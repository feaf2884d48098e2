"""A thin TorchRL ``EnvBase`` over a batch of :class:`CobotParallelEnv` s (one agent group).

TorchRL's ``PettingZooWrapper`` wraps the suite's parallel envs unchanged (with
``info_schema="numeric"``, see :mod:`cobot_envs.envs.info_schema`) but converts every
agent's dict entry by entry and steps one env per call. :class:`CobotTorchEnv` holds
``num_envs`` envs in one process (a :class:`cobot_envs.envs.batched.BatchedParallelEnv`)
and moves their rows as whole arrays: the agents form one
group ``robot`` (``(num_envs, n_robots, ...)`` tensors, the layout BenchMARL's VMAS tasks
use), ``state`` is ``env.state()`` (every body's true state) followed by every robot's
observation, for centralised critics (``state()`` alone holds no goals: a critic could
not tell how far the team is from done), and
``("robot", "info")`` carries the numeric info keys :func:`info_keys` (those of
:data:`INFO_KEYS` that the task's numeric schema has). ``docs/learning.md``
("MARL backend") has the measured throughput of the three ways (env alone, wrapper, this).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from agents.policies.learned import normalise_observations
from cobot_envs.envs.batched import BatchedParallelEnv
from cobot_envs.envs.info_schema import numeric_keys
from cobot_envs.registry import make_task
from cobot_envs.tasks.safety import KEY

#: Normalised observations and states are clipped to ``[-CLIP, CLIP]`` (SB3's default).
CLIP = 10.0

#: Numeric-schema info keys copied into ``("robot", "info")`` (one float per agent), where the
#: task has them: ``at_goal`` is a task metric (navigation's), the others are in every task
#: (a safety column, :class:`~cobot_envs.tasks.safety.SafetyColumns`, and the monitor's summary).
INFO_KEYS: tuple[str, ...] = ("success", "at_goal", KEY.agent_collisions, "robot_collisions")


def info_keys(info_metrics: tuple[str, ...]) -> tuple[str, ...]:
    """The keys of :data:`INFO_KEYS` in the numeric schema of a task with ``info_metrics``."""
    schema = numeric_keys(info_metrics)
    return tuple(k for k in INFO_KEYS if k in schema)
#: The agent group's name.
GROUP = "robot"


class CobotTorchEnv(EnvBase):
    """``num_envs`` copies of one registered task as a batched TorchRL environment.

    Args:
        task: Registered task name (``cobot_envs.registry.TASKS``).
        env_config: Task config fields (``info_schema`` is forced to ``numeric``).
        num_envs: Envs stepped together (the batch size).
        seed: Base seed: env ``b`` is first reset with ``seed + b`` (then its own RNG).
        device: Torch device of the tensors.
        obs_statistics: A frozen normaliser (:mod:`baselines.marl.obs_norm`: ``obs_mean``,
            ``obs_var``, ``state_mean``, ``state_var``): observations and state leave
            normalised by :func:`agents.policies.learned.normalise_observations`; None: raw.
        extra_info: Numeric info keys carried besides :func:`info_keys` (a Lagrangian's
            cost: :mod:`baselines.marl.lagrangian`).
    """

    def __init__(self, task: str, env_config: dict[str, Any] | None = None, num_envs: int = 1,
                 seed: int = 0, device: str = "cpu",
                 obs_statistics: dict[str, np.ndarray] | None = None,
                 extra_info: tuple[str, ...] = ()) -> None:
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        super().__init__(batch_size=torch.Size([int(num_envs)]), device=device)
        self.task_name = task
        self.env_config = dict(env_config or {})
        first = make_task(task, **self.env_config)  # its info_metrics fix the info keys
        #: The worlds, stepped together (:class:`~cobot_envs.envs.batched.BatchedParallelEnv`).
        keys = info_keys(first.info_metrics)
        keys += tuple(k for k in extra_info if k not in keys)
        self.batch = BatchedParallelEnv(task, int(num_envs), keys, **self.env_config)
        self.envs = self.batch.envs
        self.agents = list(self.batch.agents)
        self.group_map = {GROUP: self.agents}
        self.n = self.batch.n
        self.obs_dim = self.batch.obs_dim
        self.state_dim = int(self.envs[0].state_space.shape[0]) + self.n * self.obs_dim
        self.max_steps = self.batch.max_steps
        self._base_seed = int(seed)
        self._seeded = False
        #: The info keys carried (:func:`info_keys` of the task).
        self.info_keys = self.batch.info_keys
        b, n = int(num_envs), self.n
        info = Composite({k: Unbounded((b, n), dtype=torch.float32, device=device)
                          for k in self.info_keys}, shape=(b, n), device=device)
        self.observation_spec = Composite({
            GROUP: Composite({"observation": Unbounded((b, n, self.obs_dim), device=device),
                              "info": info}, shape=(b, n), device=device),
            "state": Unbounded((b, self.state_dim), device=device)}, shape=(b,), device=device)
        self.action_spec = Composite({GROUP: Composite(
            {"action": Bounded(-1.0, 1.0, (b, n, 6), device=device)}, shape=(b, n),
            device=device)}, shape=(b,), device=device)
        self.reward_spec = Composite({GROUP: Composite(
            {"reward": Unbounded((b, n, 1), device=device)}, shape=(b, n), device=device)},
            shape=(b,), device=device)
        self.done_spec = Composite({k: Categorical(2, (b, 1), dtype=torch.bool, device=device)
                                    for k in ("done", "terminated", "truncated")},
                                   shape=(b,), device=device)
        self._state = np.zeros((b, self.state_dim), np.float32)
        self.obs_statistics = obs_statistics
        if obs_statistics is not None:
            for key, dim in (("obs_mean", self.obs_dim), ("obs_var", self.obs_dim),
                             ("state_mean", self.state_dim), ("state_var", self.state_dim)):
                got = np.shape(obs_statistics.get(key))
                if got != (dim,):
                    raise ValueError(f"CobotTorchEnv.obs_statistics[{key!r}] must have shape "
                                     f"({dim},) for task {task!r}, got {got}")

    # ------------------------------------------------------------------ helpers
    def _write_state(self, worlds: Any) -> None:
        """``state()`` rows of ``worlds`` whose episode runs or just ended with rows."""
        obs = self.batch.obs
        split = self.state_dim - self.n * self.obs_dim
        for i in worlds:
            self._state[i, :split] = self.envs[i].state()
            self._state[i, split:] = obs[i].reshape(-1)

    def _out(self, extra: dict[str, Any]) -> TensorDict:
        info = {k: torch.from_numpy(self.batch.info[k].astype(np.float32))
                for k in self.info_keys}
        obs, state = self.batch.obs.copy(), self._state.copy()
        stats = self.obs_statistics
        if stats is not None:
            obs = normalise_observations(obs, stats["obs_mean"], stats["obs_var"],
                                         CLIP).astype(np.float32)
            state = normalise_observations(state, stats["state_mean"], stats["state_var"],
                                           CLIP).astype(np.float32)
        group = TensorDict({"observation": torch.from_numpy(obs), "info": info,
                            **extra.pop(GROUP, {})}, batch_size=(self.batch_size[0], self.n))
        return TensorDict({GROUP: group, "state": torch.from_numpy(state), **extra},
                          batch_size=self.batch_size, device=self.device)

    # ------------------------------------------------------------------ EnvBase
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDict:
        b = self.batch_size[0]
        mask = np.ones(b, bool)
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(b).cpu().numpy()
        self.batch.reset(seed=None if self._seeded else self._base_seed, mask=mask)
        self._write_state(np.flatnonzero(mask))
        self._seeded = True
        zeros = torch.zeros((b, 1), dtype=torch.bool)
        return self._out({"done": zeros, "terminated": zeros.clone(), "truncated": zeros.clone()})

    def _step(self, tensordict: TensorDictBase) -> TensorDict:
        act = tensordict.get((GROUP, "action")).detach().cpu().numpy()
        batch = self.batch
        batch.step(act)
        self._write_state(range(self.batch.num_envs))
        rew = torch.from_numpy(batch.rewards.astype(np.float32)[..., None])
        term = torch.from_numpy(batch.terminated.copy()[:, None])
        trunc = torch.from_numpy(batch.truncated.copy()[:, None])
        return self._out({GROUP: {"reward": rew}, "done": term | trunc, "terminated": term,
                          "truncated": trunc})

    def _set_seed(self, seed: int | None) -> None:
        self._base_seed = int(seed or 0)
        self._seeded = False

    def close(self, *, raise_if_closed: bool = True) -> None:
        """Close every wrapped env."""
        self.batch.close()
        super().close(raise_if_closed=raise_if_closed)
