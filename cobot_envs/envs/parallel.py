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

from cobot_envs.envs.actions import ActionMode, Parking, make_action_mode, measure_states, validate_actions
from cobot_envs.envs.camera_obs import EnvCameras, start_sensors
from cobot_envs.envs.info_schema import numeric_infos, numeric_reset
from cobot_envs.robots.rotor_kernels import add_rotor_energy, bounded_float32
from cobot_envs.robots.state import BodyState
from cobot_envs.tasks.base import Frame, Outcome, Task
from cobot_envs.tasks.frame_geometry import RobotArrays, guard_and_geometry
from cobot_envs.tasks.safety import COST_COMPONENTS
from cobot_envs.validation import check_seed
from cobot_envs.world.sim import Contact, ZeroGWorld


def render_modes() -> list[str]:
    """``rgb_array`` always; ``human`` (pybullet GUI) only where a display exists."""
    linux = sys.platform.startswith("linux")
    display = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    return ["rgb_array", "human"] if (display or not linux) else ["rgb_array"]


#: Beyond these the simulation is declared blown up (truncated, reason in info).
MAX_SPEED = 20.0
MAX_RATE = 60.0
MAX_ESCAPE = 1.0
#: Observation bound: every entry is clipped to [-OBS_BOUND, OBS_BOUND].
OBS_BOUND = 1e3
#: The guard's verdicts, indexed by :func:`cobot_envs.tasks.frame_geometry.blowup_code`.
_BLOWUPS = ("", "numerical_blowup: non-finite state",
            f"numerical_blowup: speed above {MAX_SPEED} m/s",
            f"numerical_blowup: body rate above {MAX_RATE} rad/s",
            "numerical_blowup: a body left the station")


class CobotParallelEnv(ParallelEnv):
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
        episode_seed = int(self._np_random.integers(0, 2**62))
        task_rng = np.random.default_rng([episode_seed, 1])
        # visual shapes only where something draws them (render modes, cameras)
        world_config = self.config.world_config(
            episode_seed % (2**31),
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
        self._frame, _ = self._read_frame([], np.zeros(self.task.n))
        obs = self._observe(self._frame, self.agents)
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
        if self._world is None:
            raise RuntimeError("step() called before reset()")
        if self._episode_over or not self.agents:
            raise RuntimeError("step() called after the episode ended; call reset() first")
        act = validate_actions(actions, self.agents, self.possible_agents)
        world = self._world
        reason = ""
        try:
            contacts, energy = self._simulate(world, act)
            frame, reason = self._read_frame(contacts, energy)
        except FloatingPointError as exc:
            reason = f"numerical_blowup: {exc}"
        self._step_count += 1
        n = self.task.n
        if reason:
            self._episode_over = True
            obs = self._observe(None, self.agents)
            infos = {a: {"time": self._step_count * self.control_dt, "success": False,
                         "failure": "", "truncation_reason": reason} for a in self.agents}
            if self.config.info_schema == "numeric":
                infos = numeric_infos(infos, self.task.info_metrics)
            done = dict.fromkeys(self.agents, True)
            out = (obs, dict.fromkeys(self.agents, 0.0), dict.fromkeys(self.agents, False), done,
                   infos)
            self.agents = []
            return out
        self._frame = frame
        outcome = self.task.score_step(world, frame)
        terminated = outcome.success or outcome.failure is not None
        truncated = not terminated and self._step_count >= self.max_steps
        stepping = self.agents  # the agents of this step (a new list is made below)
        obs = self._observe(frame, stepping)
        infos = self._infos(frame, outcome, "time_limit" if truncated else "", stepping)
        if self.config.info_schema == "numeric":
            infos = numeric_infos(infos, self.task.info_metrics)
        rewards_all = np.asarray(outcome.rewards, float).tolist()
        assert len(rewards_all) == n
        rewards = {a: rewards_all[i] for i, a in self._indexed(stepping)}
        terms = dict.fromkeys(stepping, bool(terminated))
        truncs = dict.fromkeys(stepping, bool(truncated))
        if terminated or truncated:
            self._episode_over = True
            self.agents = []
        elif outcome.finished is not None:  # per-robot termination: park the new finishers
            done = [(i, a) for i, a in self._indexed(stepping) if outcome.finished[i]]
            for i, a in done:
                terms[a] = True
                self.parking.park(i, *self.task.park_pose(i, frame))
            if done:
                self.agents = [a for a in stepping if not terms[a]]
        return obs, rewards, terms, truncs, infos

    # ----------------------------------------------------------------- physics
    def _apply_failure(self, u: np.ndarray, time: float) -> np.ndarray:
        plan = self._failure_plan
        if plan is not None and time >= plan[2]:
            self._failure_active = True
            u[plan[0], plan[1]] = self.config.rotor_failure_value
        return u

    def _simulate(self, world: ZeroGWorld, act: np.ndarray) -> tuple[list[Contact], np.ndarray]:
        """The control step's substeps: the action mode's commands for each of its intervals
        (rotor failure applied), the contacts merged and the rotor energy summed."""
        ids, mode = self.task.robot_ids, self.action_mode
        assert self._frame is not None
        mode.begin(act, self._frame)
        hold = mode.hold
        interval = world.dt * hold if mode.tracked else self.control_dt
        merged: dict[tuple[str, int, int], list[float]] = {}
        energy = np.zeros(self.task.n)
        for k in range(self.substeps // hold):
            u = self.parking.apply(mode.commands(k, world, ids), world, ids)
            if self._failure_plan is not None:
                u = self._apply_failure(u, world.time)
            world.set_rotor_commands_many(ids, u)
            world.step(hold)
            contacts = world.contacts()
            add_rotor_energy(energy, u, self._power_coeff, interval)
            if contacts:
                _merge(merged, contacts)
        contacts = [Contact(k, a, b, v[0], v[1]) for (k, a, b), v in sorted(merged.items())]
        return contacts, energy

    def _read_frame(self, contacts: list[Contact], energy: np.ndarray) -> tuple[Frame, str]:
        """The world read once (robots and loads together) as a :class:`Frame`, and the
        numerical guard's verdict on it: any velocity component above MAX_SPEED, body
        rate above MAX_RATE, or a body outside the station by MAX_ESCAPE ('' if none;
        non-finite states already raise in the world)."""
        world = self.world
        ids, load_ids = self.task.robot_ids, self.task.load_ids
        n = len(ids)
        pos, quat, rot, vel, rate = world.body_states(ids + load_ids)  # one read per step
        robots = RobotArrays(pos[:n], quat[:n], rot[:n], vel[:n], rate[:n]) if load_ids else \
            RobotArrays(pos, quat, rot, vel, rate)
        measured = robots
        if self._noisy:
            measured = RobotArrays.stack(measure_states(world, ids, robots))
        loads = [BodyState(pos[k], quat[k], vel[k], rate[k])
                 for k in range(n, n + len(load_ids))]
        frame = Frame(world.time, robots, measured, loads, contacts, energy, list(ids),
                      list(load_ids))
        # the guard's verdict and the robots' pair and wall geometry (handed to the frame's
        # robot arrays for the safety monitor and the observations) in one compiled pass
        walls = self.task.walls
        rel, dist = np.zeros((n, n, 3)), np.empty((n, n))
        wall_vec, wall_dist = np.empty((n, 3)), np.empty(n)
        code = guard_and_geometry(pos, vel, rate, n, MAX_SPEED, MAX_RATE, *self._escape_box,
                              walls.centers, walls.half, walls.lo, walls.hi, rel, dist,
                              wall_vec, wall_dist)
        robots.set_geometry(rel, dist, walls, wall_vec, wall_dist)
        return frame, _BLOWUPS[code]

    # ------------------------------------------------------------ observation
    def _observe(self, frame: Frame | None, agents: list[str]) -> dict[str, np.ndarray]:
        # a new array every step, each agent's observation a row of it; the task's own
        # (never handed out) is kept to repeat the last finite observation after a blow-up
        raw = self._last_obs if frame is None else self.task.observe(frame)
        if raw is None:
            raw = np.zeros((self.task.n, self.task.layout.size))
        self._last_obs = raw
        obs = np.empty(raw.shape, np.float32)
        bounded_float32(raw, OBS_BOUND, obs)  # never NaN, whatever a task computed
        live = self._indexed(agents)
        if self.cameras is None:
            return {a: obs[i] for i, a in live}
        images = self.cameras.images(self._step_count, frame is not None) if live else []
        return {a: {"vector": obs[i], **images[i]} for i, a in live}

    def _infos(self, frame: Frame, outcome: Outcome, truncation: str, agents: list[str]
               ) -> dict[str, dict[str, Any]]:
        safety = self.task.safety
        shared: dict[str, Any] = {"time": frame.time, "success": bool(outcome.success),
                                  "failure": outcome.failure or "",
                                  "truncation_reason": truncation, **safety.summary(),
                                  **outcome.metrics}
        costs = outcome.costs
        failed = self._failure_plan[0] if (self._failure_active and self._failure_plan) else -1
        columns = safety.columns()  # this step's per-robot columns (SafetyColumns)
        if costs is safety.costs:  # the monitor's own components: its columns, ready
            return {agent: {**shared, **columns[i], "rotor_failure": i == failed}
                    for i, agent in self._indexed(agents)}
        # a task with its own cost components: those replace the monitor's, their sum is the cost
        total = sum(costs.values(), np.zeros(self.task.n)).tolist()
        parts = {name: part.tolist() for name, part in costs.items()}
        for row in columns:
            for name in COST_COMPONENTS:
                del row[name]
        return {agent: {**shared, **columns[i], "cost": total[i],
                        **{name: part[i] for name, part in parts.items()},
                        "rotor_failure": i == failed}
                for i, agent in self._indexed(agents)}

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


def _merge(acc: dict[tuple[str, int, int], list[float]], contacts: list[Contact]) -> None:
    for c in contacts:
        slot = acc.setdefault((c.kind, c.a, c.b), [0.0, 0.0])
        slot[0] += c.impulse
        slot[1] = max(slot[1], c.peak_force)
