"""Parameter sharing: K PettingZoo parallel envs of N robots as one SB3 VecEnv of K*N slots.

Why not SuperSuit: ``black_death_v3`` (3.11) declares the episode over only
when every agent is terminated *and* truncated, so a time limit never ends
it and the wrapped env is stepped past its end. This adapter follows the
same black-death convention without that bug:

* slot ``k*N + i`` is robot ``i`` of env ``k``;
* a robot that finishes before the others reports ``done`` once (with its
  ``terminal_observation``), then, until its env ends, observes zeros and
  gets reward 0; on the env's last step that stand-by segment ends too
  (``done``, info ``standby=True``), so its zero returns do not bleed into the
  next episode's advantages (logging skips stand-by episodes);
* every real episode end says in info ``arrived`` whether that robot reached
  its goal: it finished alone while the others fly on, or the team succeeded;
* when no robot of an env is left the env resets, seeded from its own
  generator, so a seeded run is reproducible;
* with ``central_state=True`` each slot observes ``[own observation, env.state()]``
  (for a centralised critic, :mod:`baselines.train.central_critic`);
* suite envs of one config are stepped together by a
  :class:`cobot_envs.envs.world_stepper.WorldStepper` (the robots' trackers in one compiled
  pass; every env's rollout is the same).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from cobot_envs.envs.world_stepper import WorldStepper


class SharedPolicyVecEnv(VecEnv):
    """SB3 VecEnv over ``make_env()`` parallel envs sharing one policy across robots.

    Args:
        make_env: Factory of a PettingZoo ParallelEnv (every agent with the same spaces).
        n_envs: Number of env copies K.
        seed: Seed of the first reset of env ``k`` is ``seed + k``.
        central_state: Append the env's global ``state()`` to every slot's observation.
    """

    def __init__(self, make_env: Callable[[], Any], n_envs: int, seed: int = 0,
                 central_state: bool = False) -> None:
        self.envs = [make_env() for _ in range(n_envs)]
        first = self.envs[0]
        self.agents: list[str] = list(first.possible_agents)
        self.n_agents = len(self.agents)
        obs_space = first.observation_space(self.agents[0])
        self.central_state = central_state
        #: Size of one robot's own observation (the leading part of a slot's observation).
        self.actor_dim = int(obs_space.shape[0])
        if central_state:
            size = self.actor_dim + int(first.state_space.shape[0])
            bound = float(obs_space.high.max())
            obs_space = spaces.Box(-bound, bound, (size,), np.float32)
        act_space = first.action_space(self.agents[0])
        super().__init__(n_envs * self.n_agents, obs_space, act_space)
        self._seeds: list[int | None] = [seed + k for k in range(n_envs)]
        self._obs = np.zeros((self.num_envs, *obs_space.shape), dtype=obs_space.dtype)
        self._actions: np.ndarray | None = None
        self.render_mode = None
        self._stepper = WorldStepper(self.envs) if WorldStepper.fits(self.envs) else None

    def _reset_env(self, k: int) -> list[dict[str, Any]]:
        obs, infos = self.envs[k].reset(seed=self._seeds[k])
        self._seeds[k] = None  # later resets continue from the env's own generator
        for i, a in enumerate(self.agents):
            self._obs[k * self.n_agents + i, : self.actor_dim] = obs.get(a, 0.0)
        self._put_state(k)
        return [infos.get(a, {}) for a in self.agents]

    def reset(self) -> np.ndarray:
        """Reset every env; returns the stacked observations."""
        self.reset_infos = []
        for k in range(len(self.envs)):
            self.reset_infos += self._reset_env(k)
        return self._obs.copy()

    def step_async(self, actions: np.ndarray) -> None:
        """Store the actions of every slot."""
        self._actions = np.asarray(actions)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        """Step every env with the actions of its live robots."""
        assert self._actions is not None
        n = self.n_agents
        rewards = np.zeros(self.num_envs, dtype=np.float32)
        dones = np.zeros(self.num_envs, dtype=bool)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        lives = [set(env.agents) for env in self.envs]
        acts = [{a: self._actions[k * n + i] for i, a in enumerate(self.agents) if a in live}
                for k, live in enumerate(lives)]
        outs = self._stepper.step(acts) if self._stepper is not None else \
            [env.step(a) for env, a in zip(self.envs, acts, strict=True)]
        for k, env in enumerate(self.envs):
            live = lives[k]
            obs, rew, term, trunc, info = outs[k]
            for i, a in enumerate(self.agents):
                s = k * n + i
                if a not in live:
                    self._obs[s] = 0.0  # black death: a finished robot stands by
                    continue
                rewards[s] = rew.get(a, 0.0)
                infos[s] = dict(info.get(a, {}))
                self._obs[s, : self.actor_dim] = obs.get(a, 0.0)
            self._put_state(k, live)
            over = not env.agents
            for i, a in enumerate(self.agents):
                s = k * n + i
                if a not in live:  # stand-by slot: its segment ends with the env
                    if over:
                        dones[s] = True
                        infos[s] = {"standby": True, "terminal_observation": self._obs[s].copy(),
                                    "TimeLimit.truncated": False}
                    continue
                if term.get(a, False) or trunc.get(a, False):
                    dones[s] = True
                    infos[s]["terminal_observation"] = self._obs[s].copy()
                    infos[s]["TimeLimit.truncated"] = bool(trunc.get(a)) and not term.get(a)
                    infos[s]["arrived"] = bool(term.get(a)) and (
                        not over or bool(infos[s].get("success", False)))
            if over:
                self._reset_env(k)
        return self._obs.copy(), rewards, dones, infos

    def _put_state(self, k: int, live: set[str] | None = None) -> None:
        """Write env ``k``'s global state into its (live) slots' observations."""
        if not self.central_state:
            return
        state = self.envs[k].state()
        for i, a in enumerate(self.agents):
            if live is None or a in live:
                self._obs[k * self.n_agents + i, self.actor_dim:] = state

    def close(self) -> None:
        """Close every env."""
        for env in self.envs:
            env.close()

    # --- VecEnv plumbing -----------------------------------------------------------------
    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self.envs[i // self.n_agents], attr_name) for i in self._idx(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        for i in self._idx(indices):
            setattr(self.envs[i // self.n_agents], attr_name, value)

    def env_method(self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any
                   ) -> list[Any]:
        return [getattr(self.envs[i // self.n_agents], method_name)(*args, **kwargs)
                for i in self._idx(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False for _ in self._idx(indices)]

    def seed(self, seed: int | None = None) -> Sequence[None | int]:
        """Seed the next reset of env ``k`` with ``seed + k``."""
        if seed is not None:
            self._seeds = [seed + k for k in range(len(self.envs))]
        return [None] * self.num_envs

    def _idx(self, indices: Any) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return list(indices)
