"""CobotParallelEnv: a PettingZoo ParallelEnv = one ZeroGWorld + one Task.

The adapter owns everything that is the same for every task: the world and
its rates (``physics_hz / control_hz`` substeps per step), the action
modes, input validation, seeding, the time limit, the numerical guard,
``info`` bookkeeping and rendering. The task (:mod:`cobot_envs.tasks`)
spawns the scene, observes and scores it. Each registered task gets a
one-level subclass carrying the task's Gymnasium-style docstring
(:mod:`cobot_envs.registry`).

Action modes (``config.action_mode``: ``rotor``, ``wrench``, ``setpoint``,
``velocity``), each a ``Box(-1, 1, (6,), float32)`` per robot, clipped to the box: plug-ins
of :mod:`cobot_envs.envs.actions`, which turn the actions into rotor commands per substep.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from cobot_envs.envs.actions import (
    ActionMode,
    Parking,
    make_action_mode,
    validate_action_rows,
    validate_actions,
)
from cobot_envs.envs.camera_obs import EnvCameras, start_sensors
from cobot_envs.envs.info_schema import numeric_reset
from cobot_envs.envs.step_result import StepArrays, StepRecord
from cobot_envs.envs.stepping import MAX_ESCAPE, OBS_BOUND, EnvStepping, read_frames
from cobot_envs.tasks.base import Frame, Task
from cobot_envs.validation import check_seed
from cobot_envs.world.sim import ZeroGWorld


def render_modes() -> list[str]:
    """``rgb_array`` always; ``human`` (pybullet GUI) only where a display exists."""
    linux = sys.platform.startswith("linux")
    display = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    return ["rgb_array", "human"] if (display or not linux) else ["rgb_array"]



def episode_seed(rng: np.random.Generator) -> int:
    """The seed of an episode, drawn from ``rng``: the env's own generator (``CobotParallelEnv.reset``:
    the world's and the task's seeds derive from it) or a Gymnasium wrapper's ``np_random`` (the
    seed it hands to ``CobotParallelEnv.reset``)."""
    return int(rng.integers(0, 2**62))

class CobotParallelEnv(EnvStepping, ParallelEnv):
    """PettingZoo parallel environment of one :class:`Task` (see the task's docstring).

    Args:
        task: The task instance (its config fixes robots, rates, action mode, noise).
        render_mode: ``None``, ``"rgb_array"`` (headless tiny renderer) or
            ``"human"`` (pybullet GUI mirror; offered only where a display exists).
    """

    metadata: dict[str, Any] = {"render_modes": render_modes(), "name": "cobot_v0",
                                "is_parallelizable": True, "render_fps": 30}

    def __init__(self, task: Task, render_mode: str | None = None) -> None:
        if not isinstance(task, Task):
            raise ValueError(f"task must be a Task, got {type(task).__name__}")
        if render_mode not in (None, "rgb_array", "human"):  # human fails at render() headless
            raise ValueError(f"render_mode must be None, 'rgb_array' or 'human', "
                             f"got {render_mode!r}")
        self.task = task
        self.config = task.config
        self.render_mode = render_mode
        self.metadata = {**type(self).metadata, "name": f"{task.name}_v0",
                         "render_fps": min(60, self.config.control_hz)}
        self.possible_agents: list[str] = task.agents()
        self._agent_index = {a: i for i, a in enumerate(self.possible_agents)}
        self.agents: list[str] = []
        self.substeps = self.config.physics_hz // self.config.control_hz
        self.control_dt = 1.0 / self.config.control_hz
        self.max_steps = int(math.ceil(self.config.max_seconds * self.config.control_hz - 1e-9))
        self.observation_slices: dict[str, slice] = dict(task.layout.slices)
        obs_space: spaces.Space = spaces.Box(-OBS_BOUND, OBS_BOUND, (task.layout.size,),
                                             np.float32)
        c = self.config
        #: The robots' cameras (:mod:`cobot_envs.envs.camera_obs`), None without.
        self.cameras = EnvCameras(c) if c.camera != "none" else None
        if self.cameras is not None:
            obs_space = self.cameras.space(obs_space)
        self._obs_spaces = {a: obs_space for a in self.possible_agents}
        self._act_spaces = {a: spaces.Box(-1.0, 1.0, (6,), np.float32)
                            for a in self.possible_agents}
        self.state_space = spaces.Box(-OBS_BOUND, OBS_BOUND, (task.state_size(),), np.float32)
        self._np_random = np.random.default_rng()
        self._world: ZeroGWorld | None = None
        self._viewer: Any = None
        self._noisy = False  # the world's sensor noise is on (set at reset)
        st = task.station.config  # the numerical guard's box: the station plus MAX_ESCAPE
        lim = st.half_width + MAX_ESCAPE
        self._escape_box = (np.array([-MAX_ESCAPE, -lim, -lim]),
                            np.array([st.length + MAX_ESCAPE, lim, lim]))
        model = task.model
        #: The action-mode plug-in (:mod:`cobot_envs.envs.actions`) of ``config.action_mode``.
        self.action_mode: ActionMode = make_action_mode(self.config, model, task.n)
        #: Finished robots held at the task's park pose (per-robot termination,
        #: :attr:`Outcome.finished`).
        self.parking = Parking(model)
        # sum_i 2 pi K2 |n_i|^3 with |n_i| = sqrt|u_i| n_max: the model's power at |u_i| = 1
        self._power_coeff = model.rotor_power_proxy(np.ones(6)) / 6.0
        self._checked_keys: set[tuple[str, ...]] = {()}  # info_keys tuples of step_arrays
        self._init_episode_fields()

    def _init_episode_fields(self) -> None:
        self._step_count = 0
        self._frame: Frame | None = None
        self._last_obs: np.ndarray | None = None  # the task's last observation rows (float64)
        self._failure_plan: tuple[int, int, float] | None = None
        self._failure_active = False
        self._episode_over = False
        self.parking.reset()

    # ------------------------------------------------------------------ spaces
    def observation_space(self, agent: str) -> spaces.Space:
        """Flat float32 observation (named slices in :attr:`observation_slices`), or
        ``Dict(vector, camera)`` with a camera."""
        return self._obs_spaces[self._known(agent)]

    def action_space(self, agent: str) -> spaces.Box:
        """``Box(-1, 1, (6,))``; meaning set by ``config.action_mode``."""
        return self._act_spaces[self._known(agent)]

    def _known(self, agent: str) -> str:
        if agent not in self._obs_spaces:
            raise ValueError(f"unknown agent {agent!r}; agents are {self.possible_agents}")
        return agent

    @property
    def frame(self) -> Frame:
        """The world as last read (after :meth:`reset`): robots, loads, this step's contacts."""
        if self._frame is None:
            raise RuntimeError("the environment has no frame yet: call reset() first")
        return self._frame

    @property
    def world(self) -> ZeroGWorld:
        """The running world (after :meth:`reset`)."""
        if self._world is None:
            raise RuntimeError("the environment has no world yet: call reset() first")
        return self._world

    # ------------------------------------------------------------------- reset
    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Start an episode; ``seed`` makes it bitwise reproducible (also across processes)."""
        if seed is not None:
            self._np_random = np.random.default_rng(check_seed("seed", seed))
        seed_of = episode_seed(self._np_random)
        task_rng = np.random.default_rng([seed_of, 1])
        # visual shapes only where something draws them (render modes, cameras)
        world_config = self.config.world_config(
            seed_of % (2**31),
            visuals=(self.render_mode is not None or self.config.camera != "none"
                     or self.task.needs_markers()))
        if self._world is None:
            self._world = ZeroGWorld(world_config)
        else:  # a new, empty world on the same pybullet client (see ZeroGWorld.restart)
            self._world.restart(world_config)
        if self._viewer is not None:
            self._viewer.invalidate()
        self._init_episode_fields()
        self.task.begin_episode()
        self.task.reset(self._world, task_rng)
        if len(self.task.robot_ids) != len(self.possible_agents):
            raise RuntimeError(f"{type(self.task).__name__}.reset spawned "
                               f"{len(self.task.robot_ids)} robots, expected "
                               f"{len(self.possible_agents)}")
        c = self.config
        self._start_sensors(self._world)
        if c.rotor_failure_probability > 0 and task_rng.random() < c.rotor_failure_probability:
            self._failure_plan = (int(task_rng.integers(self.task.n)), int(task_rng.integers(6)),
                                  float(task_rng.uniform(0.0, c.max_seconds)))
        self._noisy = self._world.config.sensor_noise.any
        self.action_mode.reset()
        self.agents = list(self.possible_agents)
        self._frame, reason = read_frames([self], [([], np.zeros(self.task.n))])[0]
        if self._frame is None:
            raise FloatingPointError(reason)
        obs = self._observe(None, self._indexed(self.agents))
        if self.config.info_schema == "numeric":
            return obs, numeric_reset(self.agents, self.task.info_metrics)
        infos = {a: {"time": 0.0, "success": False, "failure": "", "truncation_reason": ""}
                 for a in self.agents}
        return obs, infos

    def _start_sensors(self, world: ZeroGWorld) -> None:
        """The loads' markers and the robots' cameras (:func:`camera_obs.start_sensors`)."""
        start_sensors(self.config, self.task, world, self.cameras)

    # -------------------------------------------------------------------- step
    def step(self, actions: Mapping[str, Any]) -> tuple[dict[str, np.ndarray], dict[str, float],
                                                        dict[str, bool], dict[str, bool],
                                                        dict[str, dict[str, Any]]]:
        """Advance one control step (``physics_hz / control_hz`` physics steps)."""
        self._check_steppable()
        act = validate_actions(actions, self.agents, self.possible_agents)
        return self._dicts(self._advance(act))

    def step_arrays(self, actions: np.ndarray, info_keys: tuple[str, ...] = ()) -> StepArrays:
        """:meth:`step` with arrays: ``actions`` ``(n, 6)``, one row per robot in
        ``possible_agents`` order (rows of robots that are not live are ignored); the step's
        observations, rewards, terminations and the numeric ``info`` values of
        ``info_keys`` (keys of :func:`~cobot_envs.envs.info_schema.numeric_keys`, whatever
        ``info_schema`` is) as rows (:class:`~cobot_envs.envs.step_result.StepArrays`). The
        same step as :meth:`step`: the same numbers, bitwise."""
        self._check_steppable()
        live = np.zeros(self.task.n, bool)
        live[[self._agent_index[a] for a in self.agents]] = True
        act = validate_action_rows(actions, live, self.possible_agents,
                                   f"{type(self).__name__}.step_arrays")
        return self._arrays(self._advance(act), self._info_keys(info_keys))

    def _check_steppable(self) -> None:
        if self._world is None:
            raise RuntimeError("step() called before reset()")
        if self._episode_over or not self.agents:
            raise RuntimeError("step() called after the episode ended; call reset() first")

    def _observe(self, rec: StepRecord | None, live: list[tuple[int, str]]
                 ) -> dict[str, np.ndarray]:
        """The observation dict of the ``(row, agent)`` s in ``live`` (rows of ``rec.obs``;
        None: at reset), with the cameras' images."""
        obs = self._observation(self._frame) if rec is None else rec.obs
        if self.cameras is None:
            return {a: obs[i] for i, a in live}
        fresh = rec is None or rec.frame is not None
        images = self.cameras.images(self._step_count, fresh) if live else []
        return {a: {"vector": obs[i], **images[i]} for i, a in live}

    def _indexed(self, agents: list[str]) -> list[tuple[int, str]]:
        """``(robot index, agent)`` of ``agents``."""
        return [(self._agent_index[a], a) for a in agents]

    # ------------------------------------------------------------------ extras
    def state(self) -> np.ndarray:
        """Global state for centralised critics: every robot's and load's true state."""
        if self._frame is None:
            raise RuntimeError("state() called before reset()")
        return np.clip(self.task.global_state(self._frame), -OBS_BOUND, OBS_BOUND).astype(np.float32)

    def render(self) -> np.ndarray | None:
        """``rgb_array``: a (H, W, 3) uint8 overview of the task, robots labelled, with goals,
        targets, trails and a caption (:mod:`cobot_envs.envs.render_view`); ``human``: GUI."""
        if self.render_mode is None:
            return None
        world = self.world
        if self.render_mode == "human":
            from cobot_envs.world.render import GuiViewer

            self._viewer = self._viewer or GuiViewer()
            self._viewer.show(world.client)
            return None
        from cobot_envs.envs.render_view import SceneView

        self._viewer = self._viewer or SceneView()
        return self._viewer.frame(self.task, self._frame, world, self.config, self.cameras)

    def close(self) -> None:
        """Release the pybullet clients (safe to call twice)."""
        if self._world is not None:
            self._world.close()
            self._world = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
        self.agents = []

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass

    def __getstate__(self) -> dict[str, Any]:
        """Pickle the configuration, task and RNG; a copy must be ``reset()`` before use."""
        state = {k: v for k, v in self.__dict__.items() if k not in ("_world", "_viewer",
                                                                     "_frame")}
        state["agents"] = []
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._world = None
        self._viewer = None
        self._init_episode_fields()

    @property
    def unwrapped(self) -> CobotParallelEnv:
        """This environment."""
        return self

