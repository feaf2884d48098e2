"""BatchedParallelEnv: ``num_envs`` worlds of one task stepped together, arrays in and out.

Each world is a :class:`~cobot_envs.envs.parallel.CobotParallelEnv` of the task
(``info_schema="numeric"``), advanced by the env's own step
(:func:`~cobot_envs.envs.stepping.advance_worlds`, which the single env runs for itself
alone): world ``b`` of a batch first reset with ``seed + b`` plays exactly the rollout of a
single env reset with that seed (``tests/envs/test_batched.py`` checks it bitwise, resets,
per-robot termination and ``physics_hz=60`` included). The batch moves whole arrays: actions
``(num_envs, n, 6)``, validated for all worlds at once; observations ``(num_envs, n, d)``
float32, rewards ``(num_envs, n)``, the episode's end ``(num_envs,)`` and the numeric info
keys asked for, ``(num_envs, n)`` each (only those are computed), written in place into
buffers the batch owns (no per-agent dicts are made). A robot that finished alone (per-robot
termination) keeps its last observation row and gets reward 0 until its world's episode ends.

The worlds are stepped by a :class:`~cobot_envs.envs.world_stepper.WorldStepper`: with a
tracked action mode at one tracker interval per control step (the training interface) every
robot of every world gets its tracker's commands from one compiled pass; the step then runs
phase by phase over all worlds (commands set, states read and guarded for all at once; each
world's substeps, score and observation on its own). docs/benchmarks.md ("Batched env") has
what that costs against the single env.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cobot_envs.envs.actions import validate_action_rows
from cobot_envs.envs.info_schema import numeric_keys, numeric_rows
from cobot_envs.envs.parallel import CobotParallelEnv
from cobot_envs.envs.step_result import info_parts
from cobot_envs.envs.world_stepper import WorldStepper


class BatchedParallelEnv:
    """``num_envs`` worlds of ``task`` as one batch (see the module docstring).

    Args:
        task: Registered task name (``cobot_envs.registry.TASKS``).
        num_envs: Worlds stepped together.
        info_keys: Numeric info keys copied into :attr:`info` (each must be in the task's
            numeric schema, :func:`~cobot_envs.envs.info_schema.numeric_keys`).
        **config: Task config fields (``info_schema`` is forced to ``numeric``).
    """

    def __init__(self, task: str, num_envs: int, info_keys: tuple[str, ...] = (),
                 **config: Any) -> None:
        from cobot_envs.registry import parallel_env

        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"BatchedParallelEnv.num_envs must be an int >= 1, got {num_envs!r}")
        config = {**config, "info_schema": "numeric"}
        self.envs: list[CobotParallelEnv] = [parallel_env(task, **config) for _ in range(num_envs)]
        first = self.envs[0]
        self.num_envs = num_envs
        self.agents: list[str] = list(first.possible_agents)
        self.n = len(self.agents)
        space = first.observation_space(self.agents[0])
        if len(space.shape) != 1:
            raise ValueError(f"BatchedParallelEnv needs flat observations (camera='none'), "
                             f"task {task!r} gives {space}")
        self.obs_dim = int(space.shape[0])
        self.max_steps = first.max_steps
        schema = numeric_keys(first.task.info_metrics)
        for key in info_keys:
            if key not in schema:
                raise ValueError(f"BatchedParallelEnv.info_keys: {key!r} is not a numeric info "
                                 f"key of task {task!r}; keys: {list(schema)}")
        self.info_keys = tuple(info_keys)
        b, n = num_envs, self.n
        #: Each world's observation rows (float32, written in place by reset and step).
        self.obs = np.zeros((b, n, self.obs_dim), np.float32)
        #: This step's rewards (0 for robots that were not live).
        self.rewards = np.zeros((b, n))
        self._obs_rows = self.obs.reshape(b * n, self.obs_dim)  # views: one row per robot
        self._reward_rows = self.rewards.reshape(b * n)
        #: Whether each world's episode ended this step, by termination or by truncation.
        self.terminated = np.zeros(b, bool)
        self.truncated = np.zeros(b, bool)
        #: ``info[key]``: ``(num_envs, n)`` values of the numeric info key (0 for robots
        #: that were not live); views of one ``(len(info_keys), num_envs, n)`` array.
        self._info = np.zeros((len(self.info_keys), b, n))
        self.info = {k: self._info[i] for i, k in enumerate(self.info_keys)}
        self._live = np.zeros((b, n), bool)  # the robots that step next
        self._index = {a: j for j, a in enumerate(self.agents)}
        #: Steps the worlds (the compiled tracker pass, :mod:`cobot_envs.envs.world_stepper`).
        self.stepper = WorldStepper(self.envs)

    # ------------------------------------------------------------------ API
    def reset(self, seed: int | None = None, mask: np.ndarray | None = None) -> np.ndarray:
        """Reset the worlds in ``mask`` (default: all); with ``seed``, world ``b`` gets
        ``seed + b`` (else each continues its own generator). Returns :attr:`obs`."""
        worlds = range(self.num_envs) if mask is None else np.flatnonzero(mask)
        for b in worlds:
            obs, infos = self.envs[b].reset(seed=None if seed is None else int(seed) + int(b))
            rows = self.obs[b]
            for j, a in enumerate(self.agents):
                rows[j] = obs[a]
            for i, key in enumerate(self.info_keys):
                self._info[i, b] = [infos[a][key] for a in self.agents]
        return self.obs

    def step(self, actions: np.ndarray) -> np.ndarray:
        """One control step of every world (``actions``: ``(num_envs, n, 6)``; rows of robots
        that are not live are ignored). Fills :attr:`rewards`, :attr:`terminated`,
        :attr:`truncated` and :attr:`info`; returns :attr:`obs`. A world whose episode
        ended must be :meth:`reset` (its ``mask`` row) before it is stepped again."""
        live, index = self._live, self._index
        live[:] = False
        n = self.n
        for b, env in enumerate(self.envs):
            if len(env.agents) == n:
                live[b] = True
                continue
            for a in env.agents:
                live[b, index[a]] = True
        act = validate_action_rows(actions, live, self.agents, "BatchedParallelEnv.step")
        envs = self.envs
        for env in envs:
            env._check_steppable()
        keys = envs[0]._info_keys(self.info_keys)
        recs = self.stepper.advance(act)
        if all(len(rec.rows) == n for rec in recs):  # one copy each (np.stack costs more)
            np.concatenate([rec.obs for rec in recs], out=self._obs_rows)
            np.concatenate([rec.rewards for rec in recs], out=self._reward_rows)
            stepped = None
        else:  # finished robots keep their last row and get reward 0 (and info 0)
            stepped = np.zeros((self.num_envs, n), bool)
            for b, rec in enumerate(recs):
                stepped[b, rec.rows] = True
                self.obs[b][stepped[b]] = rec.obs[stepped[b]]
                self.rewards[b] = np.where(stepped[b], rec.rewards, 0.0)
        ended = [not env.agents for env in envs]
        self.terminated[:] = [e and bool(rec.terminated.any()) for e, rec in zip(ended, recs)]
        self.truncated[:] = [e and rec.truncated for e, rec in zip(ended, recs)]
        if keys:
            numeric_rows(keys, [info_parts(env.task, rec) for env, rec in zip(envs, recs)],
                         self._info)
            if stepped is not None:
                self._info[:, ~stepped] = 0.0
        return self.obs

    def state(self, b: int) -> np.ndarray:
        """World ``b``'s ``state()`` (every body's true state)."""
        return self.envs[b].state()

    def close(self) -> None:
        """Close every world."""
        for env in self.envs:
            env.close()
