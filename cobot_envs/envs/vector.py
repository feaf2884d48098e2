"""CobotVectorEnv: a task's single-robot Gymnasium ``VectorEnv``, K worlds stepped as one batch.

``gymnasium.make_vec("cobot/Navigation-v0", num_envs=8)`` builds it (every suite ID has it as
its ``vector_entry_point``; ``vectorization_mode="sync"`` still gives Gymnasium's
``SyncVectorEnv`` over ``gymnasium.make``). The worlds are a
:class:`~cobot_envs.envs.batched.BatchedParallelEnv` (its compiled tracker pass included), and
env ``b`` plays exactly what ``gymnasium.make(id)`` plays: ``reset(seed=s)`` seeds env ``b``'s
Gymnasium generator with ``s + b``, and each episode's world seed is drawn from it as
:class:`~cobot_envs.envs.single.CobotEnv` draws it (:func:`~cobot_envs.envs.parallel.episode_seed`);
``tests/envs/test_vector.py`` checks it bitwise against ``gymnasium.make`` and against
``SyncVectorEnv`` in each autoreset mode, infos included.

* Spaces: ``single_observation_space`` / ``single_action_space`` are the single env's;
  ``observation_space`` ``(num_envs, d)`` float32 and ``action_space`` ``(num_envs, 6)`` are
  ``gymnasium.vector.utils.batch_space`` of them.
* ``step(actions)``: ``actions`` ``(num_envs, 6)``; returns observations, rewards ``(num_envs,)``
  float64, terminations and truncations ``(num_envs,)`` bool, infos.
* Infos are Gymnasium's vector infos of the ``numeric`` schema
  (:mod:`cobot_envs.envs.info_schema`): each key a ``(num_envs,)`` float64 array with its
  ``_key`` mask (True where the env returned that info: every env after a step).
* Autoreset (``metadata["autoreset_mode"]``, ``autoreset_mode=`` to choose): ``NEXT_STEP``
  (Gymnasium's default, what its vector wrappers assume): the step after an env's episode
  ended resets it and ignores its action (reward 0, not terminated or truncated). The batch
  steps every world at once, so on such a step the other worlds are stepped one by one with
  their own ``step`` (the same numbers, ``tests/envs/test_batched.py``).
  ``SAME_STEP``: an ended env is reset within the step; its last observation and info are
  ``infos["final_obs"]`` and ``infos["final_info"]`` (masks ``_final_obs``, ``_final_info``).
  ``DISABLED``: reset ended envs with ``reset(options={"reset_mask": mask})``.
* Single-robot only (one robot a world). A multi-robot task is not offered as K*n
  parameter-shared sub-envs: a robot that finishes alone (per-robot termination) cannot
  be reset while its world flies on, which no ``VectorEnv`` autoreset mode describes, and a
  sub-env's seed would not be a world's. Multi-robot training batches worlds through
  :class:`~cobot_envs.envs.batched.BatchedParallelEnv` (TorchRL/BenchMARL:
  ``baselines.marl.env.CobotTorchEnv``) or a ``WorldStepper`` (SB3:
  ``baselines.train.shared_vec_env.SharedPolicyVecEnv``, the ``cobot train`` path).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from cobot_envs import registry
from cobot_envs.envs.batched import BatchedParallelEnv
from cobot_envs.envs.info_schema import numeric_keys
from cobot_envs.envs.parallel import episode_seed, render_modes
from cobot_envs.envs.single import single_robot_config
from cobot_envs.validation import check_seed

#: Where a multi-robot task goes instead (named by the error that refuses it).
MULTI_ROBOT_PATHS = ("baselines.train.shared_vec_env.SharedPolicyVecEnv (SB3, `cobot train`) or "
                     "baselines.marl.env.CobotTorchEnv (TorchRL/BenchMARL), both over "
                     "cobot_envs.envs.batched.BatchedParallelEnv / WorldStepper")


def autoreset_mode_of(value: AutoresetMode | str) -> AutoresetMode:
    """``value`` as an :class:`~gymnasium.vector.AutoresetMode` (the enum or its value)."""
    if isinstance(value, AutoresetMode):
        return value
    try:
        return AutoresetMode(value)
    except ValueError:
        raise ValueError(f"CobotVectorEnv.autoreset_mode must be an AutoresetMode or one of "
                         f"{[m.value for m in AutoresetMode]}, got {value!r}") from None


class CobotVectorEnv(VectorEnv):
    """``num_envs`` single-robot envs of ``task`` as one ``VectorEnv`` (see the module docstring).

    Args:
        task: Registered task name (``cobot_envs.registry.TASKS``).
        num_envs: Envs (worlds) stepped together.
        autoreset_mode: Gymnasium autoreset mode (default ``NEXT_STEP``).
        render_mode: Must be None: render one env (``gymnasium.make``) or a ``SyncVectorEnv``.
        **config: Task config fields over the task's single-robot defaults, as for
            ``gymnasium.make`` (``info_schema`` is ``numeric``).

    Raises:
        ValueError: On an unknown task or config field, a task with more than one robot, a
            render mode, an info schema other than ``numeric`` or an unknown autoreset mode.
    """

    def __init__(self, task: str, num_envs: int = 1,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 render_mode: str | None = None, **config: Any) -> None:
        mode = autoreset_mode_of(autoreset_mode)
        if render_mode is not None:
            raise ValueError(f"CobotVectorEnv.render_mode must be None, got {render_mode!r}: "
                             "render one env (gymnasium.make) or use "
                             "gymnasium.make_vec(..., vectorization_mode='sync')")
        if config.get("info_schema", "numeric") != "numeric":
            raise ValueError("CobotVectorEnv.info_schema must be 'numeric' (vector infos are "
                             f"arrays), got {config['info_schema']!r}")
        merged = single_robot_config(task, config)
        keys = numeric_keys(registry.task_class(task).info_metrics)
        batch = BatchedParallelEnv(task, num_envs, info_keys=keys, **merged)
        if batch.n != 1:
            batch.close()
            raise ValueError(f"CobotVectorEnv is single-robot: task {task!r} with this config "
                             f"has {batch.n} robots ({batch.agents}); train a multi-robot task "
                             f"with {MULTI_ROBOT_PATHS}")
        self.batch = batch
        self.task_name = task
        self.num_envs = num_envs
        first = batch.envs[0]
        agent = batch.agents[0]
        self.single_observation_space = first.observation_space(agent)
        self.single_action_space = first.action_space(agent)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        #: Named slices of an observation row (the single env's).
        self.observation_slices = first.observation_slices
        self.metadata = {"autoreset_mode": mode, "render_modes": render_modes(),
                         "render_fps": first.metadata["render_fps"]}
        self._agent = agent
        self._rngs: list[np.random.Generator | None] = [None] * num_envs
        self._obs = np.zeros((num_envs, batch.obs_dim), np.float32)
        self._rewards = np.zeros(num_envs)
        self._terminations = np.zeros(num_envs, bool)
        self._truncations = np.zeros(num_envs, bool)
        self._info = {k: np.zeros(num_envs) for k in keys}
        #: Envs whose episode ended on the last step (reset on the next, in NEXT_STEP mode).
        self._ended = np.zeros(num_envs, bool)

    @property
    def autoreset_mode(self) -> AutoresetMode:
        """The autoreset mode (``metadata["autoreset_mode"]``)."""
        return self.metadata["autoreset_mode"]  # type: ignore[no-any-return]

    # ------------------------------------------------------------------ reset
    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every env, or those of ``options["reset_mask"]`` (a ``(num_envs,)`` bool
        array, as for ``SyncVectorEnv``). ``seed``: env ``b`` gets ``seed + b`` (a list: one
        seed or None per env); None: each env's generator goes on."""
        mask = self._reset_mask(options)
        seeds = self._seeds(seed)
        if isinstance(seed, int):
            super().reset(seed=seed)
        for b in np.flatnonzero(mask):
            if seeds[b] is not None:
                self._rngs[b] = seeding.np_random(seeds[b])[0]
            self._reset_world(int(b))
        self._ended[mask] = False
        self._terminations[mask] = False
        self._truncations[mask] = False
        infos: dict[str, Any] = {}
        for k, v in self._info.items():
            infos[k], infos[f"_{k}"] = np.where(mask, v, 0.0), mask.copy()
        return self._obs.copy(), infos

    def _reset_mask(self, options: dict[str, Any] | None) -> np.ndarray:
        extra = sorted(set(options or {}) - {"reset_mask"})
        if extra:
            raise ValueError(f"CobotVectorEnv.reset: unknown options {extra}; the only option "
                             "is 'reset_mask'")
        if not options or "reset_mask" not in options:
            return np.ones(self.num_envs, bool)
        mask = options["reset_mask"]
        if (not isinstance(mask, np.ndarray) or mask.dtype != np.bool_
                or mask.shape != (self.num_envs,) or not mask.any()):
            raise ValueError(f"CobotVectorEnv.reset: options['reset_mask'] must be a bool numpy "
                             f"array of shape ({self.num_envs},) with a True value, got {mask!r}")
        return mask

    def _seeds(self, seed: int | list[int | None] | None) -> list[int | None]:
        if seed is None:
            return [None] * self.num_envs
        if isinstance(seed, (list, tuple)):
            if len(seed) != self.num_envs:
                raise ValueError(f"CobotVectorEnv.reset: a seed list needs num_envs="
                                 f"{self.num_envs} entries, got {len(seed)}")
            return [None if s is None else check_seed(f"seed[{b}]", s) for b, s in enumerate(seed)]
        first = check_seed("seed", seed)
        return [first + b for b in range(self.num_envs)]

    def _reset_world(self, b: int) -> None:
        """A new episode of world ``b``, seeded from env ``b``'s generator as the single env
        seeds its own (:func:`~cobot_envs.envs.parallel.episode_seed`)."""
        rng = self._rngs[b]
        if rng is None:  # as gymnasium.Env.np_random: an unseeded generator on first use
            rng = self._rngs[b] = seeding.np_random()[0]
        mask = np.zeros(self.num_envs, bool)
        mask[b] = True
        batch = self.batch
        batch.reset(seed=episode_seed(rng) - b, mask=mask)  # the batch gives world b seed + b
        self._obs[b] = batch.obs[b, 0]
        for k, v in self._info.items():
            v[b] = batch.info[k][b, 0]

    # ------------------------------------------------------------------ step
    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                          dict[str, Any]]:
        """One control step of every env (``actions``: ``(num_envs, 6)``), autoreset by
        :attr:`autoreset_mode`. Returns ``(observations, rewards, terminations,
        truncations, infos)``."""
        act = np.asarray(actions)
        want = (self.num_envs, *self.single_action_space.shape)
        if act.shape != want:
            raise ValueError(f"CobotVectorEnv.step: actions must have shape {want} "
                             f"(num_envs, action size), got {act.shape}")
        mode, ended = self.autoreset_mode, self._ended
        infos: dict[str, Any] = {}
        if mode is AutoresetMode.DISABLED and ended.any():
            raise RuntimeError(f"CobotVectorEnv.step: the episodes of envs "
                               f"{np.flatnonzero(ended).tolist()} ended; reset them first "
                               "(reset(options={'reset_mask': mask}); autoreset is disabled)")
        if mode is AutoresetMode.NEXT_STEP and ended.any():
            for b in np.flatnonzero(~ended):
                self._step_world(int(b), act[b])
            for b in np.flatnonzero(ended):
                self._reset_world(int(b))
            self._rewards[ended] = 0.0
            self._terminations[ended] = False
            self._truncations[ended] = False
        else:
            self._step_batch(act)
        done = self._terminations | self._truncations
        if mode is AutoresetMode.SAME_STEP and done.any():
            final_obs = np.full(self.num_envs, None, dtype=object)
            final_info: dict[str, Any] = {}
            for b in np.flatnonzero(done):
                final_obs[b] = self._obs[b].copy()
            for k, v in self._info.items():
                final_info[k], final_info[f"_{k}"] = np.where(done, v, 0.0), done.copy()
            for b in np.flatnonzero(done):
                self._reset_world(int(b))
            infos.update(final_obs=final_obs, _final_obs=done.copy(), final_info=final_info,
                         _final_info=done.copy())
            done = np.zeros(self.num_envs, bool)
        self._ended = done
        every = np.ones(self.num_envs, bool)
        for k, v in self._info.items():
            infos[k], infos[f"_{k}"] = v.copy(), every.copy()
        return (self._obs.copy(), self._rewards.copy(), self._terminations.copy(),
                self._truncations.copy(), infos)

    def _step_batch(self, act: np.ndarray) -> None:
        """Every world stepped by the batch, its rows copied out."""
        batch = self.batch
        batch.step(act[:, None, :])
        self._obs[:] = batch.obs[:, 0]
        self._rewards[:] = batch.rewards[:, 0]
        self._terminations[:] = batch.terminated
        self._truncations[:] = batch.truncated
        for k, v in self._info.items():
            v[:] = batch.info[k][:, 0]

    def _step_world(self, b: int, action: np.ndarray) -> None:
        """World ``b`` alone, by its own ``step`` (the batch steps every world)."""
        a = self._agent
        obs, rew, term, trunc, infos = self.batch.envs[b].step({a: action})
        self._obs[b] = obs[a]
        self._rewards[b] = rew[a]
        self._terminations[b] = term[a]
        self._truncations[b] = trunc[a]
        for k, v in self._info.items():
            v[b] = infos[a][k]

    def close_extras(self, **kwargs: Any) -> None:
        """Close every world (also after a failed ``__init__``: gymnasium 1.2 closes on
        garbage collection)."""
        batch = getattr(self, "batch", None)
        if batch is not None:
            batch.close()
