"""BatchedParallelEnv: ``num_envs`` worlds of one task stepped together, arrays in and out.

Each world is a :class:`~cobot_envs.envs.parallel.CobotParallelEnv` of the task
(``info_schema="numeric"``), stepped by its own ``step``: world ``b`` of a batch first reset
with ``seed + b`` plays exactly the rollout of a single env reset with that seed
(``tests/envs/test_batched.py`` checks it bitwise, resets and per-robot termination included).
The batch moves whole arrays: actions ``(num_envs, n, 6)``; observations ``(num_envs, n, d)``
float32, rewards ``(num_envs, n)``, the episode's end ``(num_envs,)`` and the numeric info
keys asked for, ``(num_envs, n)`` each, written in place into buffers the batch owns (no
per-agent dicts leave it). A robot that finished alone (per-robot termination) keeps its last
observation row and gets reward 0 until its world's episode ends.

Tracked action modes with one tracker interval per control step (``velocity`` or
``setpoint`` with ``tracker_hz == control_hz``, the training interface) and noise-free
sensors take a compiled path: every robot of every world gets its tracker's commands from
one :func:`~cobot_envs.robots.tracker_batch.tracker_commands` pass (:meth:`_tracker_pass`;
the references and states are those the mode would use), handed to each world's ``step``
in place of its action mode's own per-robot tracker calls. The rest of the per-world work
(physics, frame, observation, score, infos) is one Python pass per world;
docs/benchmarks.md ("Batched env") has what that costs against the single env.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cobot_envs.envs.actions import ActionMode, TrackedMode, validate_actions
from cobot_envs.envs.info_schema import numeric_keys
from cobot_envs.envs.parallel import CobotParallelEnv
from cobot_envs.robots.tracker_batch import REFERENCE_WIDTH, reference_rows, tracker_commands


class _HeldCommands:
    """Stands in for a world's action mode during one ``step``: the commands the batch's
    compiled tracker pass computed for its single interval."""

    def __init__(self, mode: ActionMode) -> None:
        self.hold, self.tracked = mode.hold, mode.tracked
        self.u = np.zeros((mode.n, 6))

    def begin(self, act: np.ndarray, frame: Any) -> None:
        """Nothing: the batch began the real mode with the same ``act`` and ``frame``."""

    def commands(self, k: int, world: Any, ids: list[int]) -> np.ndarray:
        """The precomputed commands (a copy: the env may edit them)."""
        return self.u.copy()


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
        #: Whether each world's episode ended this step, by termination or by truncation.
        self.terminated = np.zeros(b, bool)
        self.truncated = np.zeros(b, bool)
        #: ``info[key]``: ``(num_envs, n)`` values of the numeric info key (0 for robots
        #: that were not live).
        self.info = {k: np.zeros((b, n)) for k in self.info_keys}
        mode = first.action_mode
        #: Whether the compiled tracker pass serves this batch's steps (module docstring).
        self.compiled_tracker = (isinstance(mode, TrackedMode) and mode.hold == first.substeps
                                 and not first.config.world_config(0).sensor_noise.any)
        self._held = [_HeldCommands(env.action_mode) for env in self.envs]
        m = b * n
        self._rows = {"pos": np.zeros((m, 3)), "quat": np.zeros((m, 4)), "vel": np.zeros((m, 3)),
                      "rate": np.zeros((m, 3)), "ref": np.zeros((m, REFERENCE_WIDTH)),
                      "u": np.zeros((m, 6)), "saturated": np.zeros(m, bool)}

    # ------------------------------------------------------------------ writing
    def _write(self, b: int, obs: dict[str, np.ndarray], infos: dict[str, dict[str, float]]
               ) -> None:
        rows = self.obs[b]
        for j, a in enumerate(self.agents):  # finished robots keep their last row
            if a in obs:
                rows[j] = obs[a]
        for key in self.info_keys:
            self.info[key][b] = [infos[a][key] if a in infos else 0.0 for a in self.agents]

    # ------------------------------------------------------------------ API
    def reset(self, seed: int | None = None, mask: np.ndarray | None = None) -> np.ndarray:
        """Reset the worlds in ``mask`` (default: all); with ``seed``, world ``b`` gets
        ``seed + b`` (else each continues its own generator). Returns :attr:`obs`."""
        worlds = range(self.num_envs) if mask is None else np.flatnonzero(mask)
        for b in worlds:
            obs, infos = self.envs[b].reset(seed=None if seed is None else int(seed) + int(b))
            self._write(int(b), obs, infos)
        return self.obs

    def step(self, actions: np.ndarray) -> np.ndarray:
        """One control step of every world (``actions``: ``(num_envs, n, 6)``; rows of robots
        that are not live are ignored). Fills :attr:`rewards`, :attr:`terminated`,
        :attr:`truncated` and :attr:`info`; returns :attr:`obs`. A world whose episode
        ended must be :meth:`reset` (its ``mask`` row) before it is stepped again."""
        act = np.asarray(actions)
        if act.shape != (self.num_envs, self.n, 6):
            raise ValueError(f"BatchedParallelEnv.step: actions must have shape "
                             f"({self.num_envs}, {self.n}, 6), got {act.shape}")
        self.rewards[:] = 0.0
        agents = self.agents
        dicts = [{a: act[b, j] for j, a in enumerate(agents) if a in env.agents}
                 for b, env in enumerate(self.envs)]
        held = self.compiled_tracker and self._tracker_pass(dicts)
        for b, env in enumerate(self.envs):
            mode = env.action_mode
            if held:
                env.action_mode = self._held[b]  # type: ignore[assignment]
            try:
                obs, rew, term, trunc, infos = env.step(dicts[b])
            finally:
                env.action_mode = mode
            out = self.rewards[b]
            for j, a in enumerate(agents):
                if a in rew:
                    out[j] = rew[a]
            ended = not env.agents
            self.terminated[b] = ended and any(term.values())
            self.truncated[b] = ended and any(trunc.values())
            self._write(b, obs, infos)
        return self.obs

    def _tracker_pass(self, dicts: list[dict[str, np.ndarray]]) -> bool:
        """Every world's tracker commands for this step in one compiled pass, into the
        stand-ins of its action mode; False (nothing changed) where a world cannot take it:
        its episode is over, an action is bad (its ``step`` raises) or a wrench is not
        finite (its tracker raises)."""
        rows, n = self._rows, self.n
        refs: list[Any] = []
        for b, env in enumerate(self.envs):
            if not env.agents:
                return False
            try:
                act = validate_actions(dicts[b], env.agents, env.possible_agents)
            except ValueError:
                return False
            mode, frame = env.action_mode, env.frame
            mode.begin(act, frame)
            refs += mode.references(0, env.world.dt)  # type: ignore[attr-defined]
            # the states the mode would read now: those the frame read at the end of the
            # last step (or the reset), as nothing moved since
            robots = frame.robots
            sl = slice(b * n, (b + 1) * n)
            rows["pos"][sl], rows["quat"][sl] = robots.position, robots.quaternion
            rows["vel"][sl], rows["rate"][sl] = robots.velocity, robots.angular_velocity
        reference_rows(refs, rows["ref"])
        first = self.envs[0].action_mode.trackers[0]  # type: ignore[attr-defined]
        if tracker_commands(first, rows["pos"], rows["quat"], rows["vel"], rows["rate"],
                            rows["ref"], rows["u"], rows["saturated"]) >= 0:
            return False
        for b, env in enumerate(self.envs):
            self._held[b].u[:] = rows["u"][b * n:(b + 1) * n]
            for tracker, sat in zip(env.action_mode.trackers,  # type: ignore[attr-defined]
                                    rows["saturated"][b * n:(b + 1) * n], strict=True):
                tracker.steps += 1
                tracker.saturated_steps += int(sat)
        return True

    def state(self, b: int) -> np.ndarray:
        """World ``b``'s ``state()`` (every body's true state)."""
        return self.envs[b].state()

    def close(self) -> None:
        """Close every world."""
        for env in self.envs:
            env.close()
