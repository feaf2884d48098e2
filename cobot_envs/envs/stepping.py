"""How a :class:`~cobot_envs.envs.parallel.CobotParallelEnv` advances a control step, for one
world or for many worlds of one config together.

:func:`advance_worlds` is the step, phase by phase over the worlds it is given: each world's
physics (the action mode's commands, the substeps, contacts and energy:
:meth:`EnvStepping._simulate`), then one read of all of them (:func:`read_frames`: every
body's state in one conversion, :func:`~cobot_envs.world.bodies.read_states`, and every
frame's numerical guard and pair and wall geometry in one compiled pass,
:func:`~cobot_envs.tasks.frame_geometry.guard_and_geometry_many`), then each world's score,
observation and episode bookkeeping (:meth:`EnvStepping._conclude`). The single env's step
is :func:`advance_worlds` of itself alone (:meth:`EnvStepping._advance`); the batched env's is
of all its worlds (:class:`~cobot_envs.envs.world_stepper.WorldStepper`): the same code,
world by world the same numbers. :class:`EnvStepping` is the part of the env that holds it;
its :class:`~cobot_envs.envs.step_result.StepRecord` is then handed out as dicts or arrays.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from cobot_envs.envs.actions import ActionMode, Parking, measure_states
from cobot_envs.envs.info_schema import numeric_keys, numeric_rows
from cobot_envs.envs.step_result import StepArrays, StepRecord, default_infos, info_parts
from cobot_envs.robots.rotor_kernels import add_rotor_energy, bounded_float32
from cobot_envs.robots.state import BodyState
from cobot_envs.tasks.base import Frame, Task, TaskConfig
from cobot_envs.tasks.frame_geometry import RobotArrays, guard_and_geometry_many
from cobot_envs.world.bodies import read_states
from cobot_envs.world.rotor_commands import set_rotor_commands_worlds
from cobot_envs.world.sim import Contact, ZeroGWorld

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
#: ``StepArrays.live`` of ``n`` robots all live, and no robot terminated (read-only).
_ALL_LIVE: dict[int, np.ndarray] = {}
_NONE_TERMINATED: dict[int, np.ndarray] = {}


def _constant(table: dict[int, np.ndarray], n: int, value: bool) -> np.ndarray:
    """A read-only ``(n,)`` bool array of ``value`` (one per ``n``)."""
    arr = table.get(n)
    if arr is None:
        arr = table[n] = np.full(n, value)
        arr.flags.writeable = False
    return arr


def _none_terminated(n: int) -> np.ndarray:
    return _constant(_NONE_TERMINATED, n, False)


class EnvStepping:
    """The step of a :class:`~cobot_envs.envs.parallel.CobotParallelEnv` (see the module
    docstring); reads and writes the env's fields."""

    task: Task
    config: TaskConfig
    agents: list[str]
    possible_agents: list[str]
    action_mode: ActionMode
    parking: Parking
    substeps: int
    control_dt: float
    max_steps: int
    _agent_index: dict[str, int]
    _world: ZeroGWorld | None
    _frame: Frame | None
    _last_obs: np.ndarray | None
    _step_count: int
    _episode_over: bool
    _failure_plan: tuple[int, int, float] | None
    _failure_active: bool
    _noisy: bool
    _power_coeff: float
    _escape_box: tuple[np.ndarray, np.ndarray]
    _checked_keys: set[tuple[str, ...]]
    _observe: Any

    # ------------------------------------------------------------------ advance
    def _advance(self, act: np.ndarray) -> StepRecord:
        """One control step of validated actions ``act`` (n, 6): :func:`advance_worlds` of
        this env alone."""
        return advance_worlds([self], [act])[0]

    def _conclude(self, frame: Frame | None, reason: str) -> StepRecord:
        """The end of a step whose physics gave ``frame`` (None, and ``reason``, when the
        numerical guard stopped it): score, observation rows and the episode's bookkeeping
        (its end, per-robot termination)."""
        self._step_count += 1
        n = self.task.n
        stepping = self.agents  # the agents of this step (a new list is made below)
        index = self._agent_index
        rows = [index[a] for a in stepping]
        plan = self._failure_plan
        failed = plan[0] if (self._failure_active and plan) else -1
        if reason or frame is None:
            self._episode_over = True
            self.agents = []
            return StepRecord(stepping, rows, None, None, reason, self._observation(None),
                              np.zeros(n), _none_terminated(n), True, failed,
                              self._step_count * self.control_dt)
        self._frame = frame
        outcome = self.task.score_step(self._world, frame)  # type: ignore[arg-type]
        ended = outcome.success or outcome.failure is not None
        truncated = not ended and self._step_count >= self.max_steps
        obs = self._observation(frame)
        rewards = np.asarray(outcome.rewards, float)
        assert rewards.shape == (n,)
        terminated = _none_terminated(n)
        if ended or truncated:
            self._episode_over = True
            self.agents = []
            if ended:
                terminated = np.zeros(n, bool)
                terminated[rows] = True
        elif outcome.finished is not None:  # per-robot termination: park the new finishers
            done = [i for i in rows if outcome.finished[i]]
            if done:
                terminated = np.zeros(n, bool)
                terminated[done] = True
            for i in done:
                self.parking.park(i, *self.task.park_pose(i, frame))
            if done:
                self.agents = [a for i, a in zip(rows, stepping, strict=True) if not terminated[i]]
        return StepRecord(stepping, rows, frame, outcome, "time_limit" if truncated else "", obs,
                          rewards, terminated, truncated, failed, frame.time)

    # ------------------------------------------------------------------ physics
    def _apply_failure(self, u: np.ndarray, time: float) -> np.ndarray:
        plan = self._failure_plan
        if plan is not None and time >= plan[2]:
            self._failure_active = True
            u[plan[0], plan[1]] = self.config.rotor_failure_value
        return u

    # -------------------------------------------------------------- observation
    def _observation(self, frame: Frame | None) -> np.ndarray:
        """Every robot's observation row (float32, a new array every step); the task's own
        (never handed out) is kept to repeat the last finite observation after a blow-up."""
        raw = self._last_obs if frame is None else self.task.observe(frame)
        if raw is None:
            raw = np.zeros((self.task.n, self.task.layout.size))
        self._last_obs = raw
        obs = np.empty(raw.shape, np.float32)
        bounded_float32(raw, OBS_BOUND, obs)  # never NaN, whatever a task computed
        return obs

    # --------------------------------------------------------------- hand-outs
    def _info_keys(self, keys: tuple[str, ...]) -> tuple[str, ...]:
        """``keys``, checked against the numeric schema once per tuple."""
        if keys not in self._checked_keys:
            schema = numeric_keys(self.task.info_metrics)
            bad = [k for k in keys if k not in schema]
            if bad:
                raise ValueError(f"info_keys {bad} are not numeric info keys of task "
                                 f"{self.task.name!r}; keys: {list(schema)}")
            self._checked_keys.add(keys)
        return keys

    def _dicts(self, rec: StepRecord) -> tuple[dict[str, Any], dict[str, float], dict[str, bool],
                                                dict[str, bool], dict[str, dict[str, Any]]]:
        """``rec`` as ``step``'s PettingZoo dicts (infos in the config's schema)."""
        live = list(zip(rec.rows, rec.stepping, strict=True))
        obs = self._observe(rec, live)
        rewards_all = rec.rewards.tolist()
        rewards = {a: rewards_all[i] for i, a in live}
        terms = {a: bool(rec.terminated[i]) for i, a in live}
        truncs = dict.fromkeys(rec.stepping, rec.truncated)
        parts = info_parts(self.task, rec)
        if self.config.info_schema == "numeric":
            keys = numeric_keys(self.task.info_metrics)
            cols = numeric_rows(keys, [parts], np.zeros((len(keys), 1, self.task.n)))[:, 0].T.tolist()
            return obs, rewards, terms, truncs, {a: dict(zip(keys, cols[i], strict=True))
                                                 for i, a in live}
        return obs, rewards, terms, truncs, default_infos(parts, live)

    def _arrays(self, rec: StepRecord, info_keys: tuple[str, ...]) -> StepArrays:
        """``rec`` as :class:`StepArrays` (numeric info rows of ``info_keys``)."""
        n = self.task.n
        info = np.zeros((len(info_keys), n))
        if info_keys:
            numeric_rows(info_keys, [info_parts(self.task, rec)], info[:, None])
        ended = not self.agents
        if len(rec.rows) == n:
            return StepArrays(rec.obs, rec.rewards, _constant(_ALL_LIVE, n, True), rec.terminated,
                              rec.truncated, ended, info)
        live = np.zeros(n, bool)
        live[rec.rows] = True
        info[:, ~live] = 0.0
        return StepArrays(rec.obs, np.where(live, rec.rewards, 0.0), live, rec.terminated,
                          rec.truncated, ended, info)


def advance_worlds(envs: Sequence[EnvStepping], acts: Sequence[np.ndarray]) -> list[StepRecord]:
    """One control step of each of ``envs`` (worlds of one task config, ``acts[b]`` the
    validated ``(n, 6)`` actions of world ``b``), phase by phase (the module docstring)."""
    sims = simulate_worlds(envs, acts)
    going = [b for b, sim in enumerate(sims) if not isinstance(sim, str)]
    frames: list[tuple[Frame | None, str]] = [(None, s) if isinstance(s, str) else (None, "")
                                              for s in sims]
    if going:
        read = read_frames([envs[b] for b in going], [sims[b] for b in going])  # type: ignore[misc]
        for b, fr in zip(going, read, strict=True):
            frames[b] = fr
    return [env._conclude(*fr) for env, fr in zip(envs, frames, strict=True)]


def simulate_worlds(envs: Sequence[EnvStepping], acts: Sequence[np.ndarray]
                    ) -> list[tuple[list[Contact], np.ndarray] | str]:
    """The control step's substeps in every world, interval by interval: each world's action
    mode's commands for the interval (parked robots' and a stuck rotor's applied), set in all
    worlds at once (:func:`~cobot_envs.world.rotor_commands.set_rotor_commands_worlds`),
    each world's substeps, its contacts merged, the rotor energy of all summed at once.
    Returns each world's contacts and energy, or the ``numerical_blowup`` reason of a world
    whose state was found not finite on the way (it stops there)."""
    for env, act in zip(envs, acts, strict=True):
        assert env._frame is not None
        env.action_mode.begin(act, env._frame)
    first = envs[0]
    mode = first.action_mode
    hold = mode.hold
    interval = first._world.dt * hold if mode.tracked else first.control_dt  # type: ignore[union-attr]
    energy = np.zeros((len(envs), first.task.n))
    merged: list[dict[tuple[str, int, int], list[float]]] = [{} for _ in envs]
    out: list[tuple[list[Contact], np.ndarray] | str] = [""] * len(envs)
    going = list(range(len(envs)))
    for k in range(first.substeps // hold):
        us, stepped = [], []
        for b in going:
            env = envs[b]
            world, ids = env._world, env.task.robot_ids
            try:
                u = env.parking.apply(env.action_mode.commands(k, world, ids), world, ids)
            except FloatingPointError as exc:  # a state read for the commands
                out[b] = f"numerical_blowup: {exc}"
                continue
            if env._failure_plan is not None:
                u = env._apply_failure(u, world.time)  # type: ignore[union-attr]
            us.append(u)
            stepped.append(b)
        going = stepped
        if not going:
            break
        u_all = us[0] if len(us) == 1 else np.concatenate(us)
        worlds = [envs[b]._world for b in going]
        set_rotor_commands_worlds(worlds, [envs[b].task.robot_ids for b in going], u_all)
        for b, world in zip(going, worlds, strict=True):
            world.step(hold)  # type: ignore[union-attr]
            contacts = world.contacts()  # type: ignore[union-attr]
            if contacts:
                _merge(merged[b], contacts)
        if len(going) == len(envs):
            add_rotor_energy(energy.reshape(-1), u_all, first._power_coeff, interval)
        else:
            for j, b in enumerate(going):
                add_rotor_energy(energy[b], us[j], first._power_coeff, interval)
    for b in going:
        contacts = [Contact(k, a, c, v[0], v[1]) for (k, a, c), v in sorted(merged[b].items())] \
            if merged[b] else []
        out[b] = (contacts, energy[b])
    return out


def read_frames(envs: Sequence[EnvStepping], sims: Sequence[tuple[list[Contact], np.ndarray]]
                ) -> list[tuple[Frame | None, str]]:
    """Each world read once (robots and loads together) as a :class:`Frame` of its step's
    contacts and energy (``sims``), and the numerical guard's verdict on it: any velocity
    component above MAX_SPEED, body rate above MAX_RATE, or a body outside the station by
    MAX_ESCAPE ('' if none). A world whose state is not finite gets no frame and its
    ``numerical_blowup`` reason; the others are read on their own then."""
    tasks = [env.task for env in envs]
    worlds = [env._world for env in envs]
    try:
        pos, quat, rot, vel, rate = read_states(  # type: ignore[arg-type]
            worlds, [t.robot_ids + t.load_ids for t in tasks])
    except FloatingPointError as exc:
        if len(envs) == 1:
            return [(None, f"numerical_blowup: {exc}")]
        return [read_frames([env], [sim])[0] for env, sim in zip(envs, sims, strict=True)]
    n = tasks[0].n
    sizes = [n + len(t.load_ids) for t in tasks]
    starts = np.zeros(len(envs) + 1, np.int64)
    np.cumsum(sizes, out=starts[1:])
    # the guard's verdicts and the robots' pair and wall geometry (handed to the frames'
    # robot arrays for the safety monitor and the observations) in one compiled pass
    b = len(envs)
    rel, dist = np.zeros((b, n, n, 3)), np.empty((b, n, n))
    wall_vec, wall_dist, codes = np.empty((b, n, 3)), np.empty((b, n)), np.empty(b, np.int64)
    walls = tasks[0].walls  # one config: the same station
    guard_and_geometry_many(pos, vel, rate, starts, n, MAX_SPEED, MAX_RATE, *envs[0]._escape_box,
                            walls.centers, walls.half, walls.lo, walls.hi, rel, dist, wall_vec,
                            wall_dist, codes)
    out: list[tuple[Frame | None, str]] = []
    for k, (env, task, world, (contacts, energy)) in enumerate(zip(envs, tasks, worlds, sims,
                                                                     strict=True)):
        s = int(starts[k])
        e = s + n
        robots = RobotArrays.read(pos[s:e], quat[s:e], rot[s:e], vel[s:e], rate[s:e], rel[k],
                                  dist[k], task.walls, wall_vec[k], wall_dist[k])
        measured = robots
        if env._noisy:
            measured = RobotArrays.stack(measure_states(world, task.robot_ids,  # type: ignore[arg-type]
                                                        robots))
        loads = [BodyState(pos[i], quat[i], vel[i], rate[i]) for i in range(e, int(starts[k + 1]))]
        frame = Frame(world.time, robots, measured, loads, contacts, energy,  # type: ignore[union-attr]
                      list(task.robot_ids), list(task.load_ids))
        out.append((frame, _BLOWUPS[codes[k]]))
    return out


def _merge(acc: dict[tuple[str, int, int], list[float]], contacts: list[Contact]) -> None:
    for c in contacts:
        slot = acc.setdefault((c.kind, c.a, c.b), [0.0, 0.0])
        slot[0] += c.impulse
        slot[1] = max(slot[1], c.peak_force)
