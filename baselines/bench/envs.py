"""``cobot bench envs``: environment throughput next to a bare-engine floor, same run.

For every task and N in (1, 4, 16) robots (where the task allows N), the
environment is stepped with uniform random actions and timed two ways:

* **sustained** (the headline): ``runs`` runs, each playing whole episodes from a
  ``reset()`` until at least ``sustained_steps`` env steps are done (the episode
  in progress is finished), resets included in the clock; the median over the
  runs. This is what a training or evaluation loop gets.
* **best of bursts**: the best of ``repeats`` bursts of ``steps`` env steps
  (resetting when an episode ends), interleaved with the floors below (robust on
  a shared machine); beside the headline, never instead of it.

Each burst is timed next to the *floor* on the very same pybullet bodies
(:mod:`cobot_envs.world.bench_floor`, the bare-engine loop: per env step,
``physics_hz / control_hz`` substeps of bare ``applyExternalForce`` /
``applyExternalTorque`` in ``LINK_FRAME`` on every robot, a random body wrench
``A u`` with u uniform in [-1, 1] like the env's actions, plus ``stepSimulation``
and ``getContactPoints``, then one bare state read per body) and the *interface
floor* (:func:`_interface`: the floor inside the least a ParallelEnv step must do
around it, with no task).

Per row: ``sustained_steps_per_s`` (headline; ``sustained_runs`` holds every run),
``env_steps_per_s`` (best burst), ``ratio`` (best burst over the floor, resets
included), ``sustained_ratio`` (sustained over the floor), ``step_ratio`` (the best
burst with the time spent in ``reset()`` taken out), ``interface_ratio`` (no env with
this interface gets above it; the gap between it and ``step_ratio`` is the task's
own work), ``resets_per_1k_steps`` and ``reset_ms`` (mean wall time of one reset).
The floor has no resets: a task whose random-action episodes are short (grasp
ends every ~70 steps) pays pybullet's ``resetSimulation`` and body creation
out of its ratio whatever the Python side costs.
"""

from __future__ import annotations

import math
import os
import statistics
import time
from typing import Any

import numpy as np

from cobot_envs.envs.actions import wrench_scale
from cobot_envs.robots.rotor_kernels import clip_rows
from cobot_envs.world.bench_floor import body_uids, floor_rate, floor_substep, read_states

#: Robot counts of the benchmark.
COUNTS = (1, 4, 16)


def _rss_mb() -> float:
    """Resident set size of this process (MB; Linux /proc, else ru_maxrss)."""
    try:
        with open(f"/proc/{os.getpid()}/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except OSError:
        import resource

        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _bodies(env: Any) -> tuple[int, list[int], list[int]]:
    """``env``'s pybullet client, its robots' body ids, and those of its robots then
    its loads (the bodies the env reads each step)."""
    world = env.world
    robots = body_uids(world, env.task.robot_ids)
    return world.client, robots, robots + body_uids(world, env.task.load_ids)


def _floor(env: Any, steps: int) -> float:
    """Env-steps per second of the bare-engine floor on ``env``'s bodies."""
    cid, robots, bodies = _bodies(env)
    model = env.task.model
    rng = np.random.default_rng(0)
    # the same action distribution as the env run: rotor commands uniform in [-1, 1]
    wrenches = []
    for _ in range(steps):
        w = [model.actuation_matrix @ rng.uniform(-1.0, 1.0, 6) for _ in robots]
        wrenches.append([(wr[:3].tolist(), wr[3:].tolist()) for wr in w])
    return floor_rate(cid, robots, bodies, wrenches, env.substeps)


def _interface(env: Any, steps: int) -> float:
    """Env-steps per second of the floor wrapped in the least a ParallelEnv step must do
    (the *interface floor*; a task-free loop, not an env): the action dict read into an
    (n, 6) array, checked finite and clipped in one compiled pass
    (:func:`cobot_envs.robots.rotor_kernels.clip_rows`) and scaled into the body wrench (wrench mode,
    no allocation), the floor's substeps and state reads, the states stacked into an
    array, float32 observation rows of the env's size, and the five output dicts (infos
    with the env's metrics: time, success, cost, minimum separation, contact
    impulse and energy). Its ratio to the floor bounds every env with this interface on
    this machine: what is left below it is the task's own work."""
    cid, robots, bodies = _bodies(env)
    agents, n, size = env.possible_agents, len(robots), env.task.layout.size
    scale = wrench_scale(env.task.model)  # the env's own wrench-mode scale
    rng = np.random.default_rng(0)
    actions = [{a: rng.uniform(-1.0, 1.0, 6) for a in agents} for _ in range(steps)]
    sub, dt = env.substeps, env.control_dt
    t0 = time.perf_counter()
    for k, act in enumerate(actions):
        arr = np.array([act[a] for a in agents], dtype=float)
        clipped = np.empty((n, 6))
        if arr.shape != (n, 6) or clip_rows(arr, math.inf, clipped) >= 0:
            raise ValueError(f"interface floor: actions must be finite, shape ({n}, 6)")
        w = (clipped * scale).tolist()
        floor_substep(cid, robots, [(r[:3], r[3:]) for r in w], sub)
        flat = read_states(cid, bodies)
        raw = np.array(flat, dtype=float).reshape(len(bodies), 13)
        obs = np.empty((n, size), np.float32)
        obs[:, :13] = raw[:n]
        value = flat[:n]
        t = (k + 1) * dt
        ({a: obs[i] for i, a in enumerate(agents)}, dict(zip(agents, value, strict=True)),
         dict.fromkeys(agents, False), dict.fromkeys(agents, False),
         {a: {"time": t, "success": False, "cost": value[i], "min_separation": 1.0,
              "contact_impulse": 0.0, "energy": 0.0} for i, a in enumerate(agents)})
    return steps / (time.perf_counter() - t0)


def _env_rate(env: Any, steps: int, rng: np.random.Generator) -> tuple[float, float, int]:
    """Env-steps per second with uniform random actions (resets included, actions drawn
    before the clock starts), the seconds of it spent in ``reset()`` and the resets."""
    actions = [{a: rng.uniform(-1.0, 1.0, 6) for a in env.possible_agents}
               for _ in range(steps)]
    clock = time.perf_counter
    in_reset, resets = 0.0, 0
    t0 = clock()
    for act in actions:
        if not env.agents:
            t1 = clock()
            env.reset()
            in_reset += clock() - t1
            resets += 1
        env.step(act)
    return steps / (clock() - t0), in_reset, resets


def sustained_run(env: Any, min_steps: int, rng: np.random.Generator, seed: int) -> tuple[float, int, int]:
    """One sustained run: whole episodes with uniform random actions from
    ``reset(seed=seed)`` until at least ``min_steps`` env steps are done (the episode in
    progress is finished), every ``reset()`` inside the clock; actions drawn before it.

    Returns:
        Env-steps per second over the run, the env steps and the episodes it played.
    """
    if min_steps < 1:
        raise ValueError(f"min_steps must be >= 1, got {min_steps}")
    actions = [{a: rng.uniform(-1.0, 1.0, 6) for a in env.possible_agents}
               for _ in range(min_steps + env.max_steps)]  # enough for the last episode
    clock = time.perf_counter
    done, episodes = 0, 0
    t0 = clock()
    while done < min_steps:
        env.reset(seed=seed + episodes)
        episodes += 1
        while env.agents:
            env.step(actions[done])
            done += 1
    return done / (clock() - t0), done, episodes


def bench_task(task: str, n_robots: int, steps: int = 500, repeats: int = 5, runs: int = 5,
               sustained_steps: int | None = None, **config: Any) -> dict[str, Any]:
    """One row: sustained and best-burst env-steps/s, agent-steps/s and the floors.

    Args:
        task: Registered task name.
        n_robots: Robots.
        steps: Env steps per burst.
        repeats: Bursts (interleaved with the floors; best kept).
        runs: Sustained runs (median reported).
        sustained_steps: Least env steps of a sustained run (default: one whole
            time-limited episode, ``env.max_steps``).
        **config: Task config overrides.
    """
    from cobot_envs import registry

    if runs < 1 or repeats < 1:
        raise ValueError(f"runs and repeats must be >= 1, got runs={runs}, repeats={repeats}")
    env = registry.parallel_env(task, n_robots=n_robots, **config)
    env.reset(seed=0)
    rss0 = _rss_mb()  # memory per env: the average of a few more live, reset envs
    extra = [registry.parallel_env(task, n_robots=n_robots, **config) for _ in range(4)]
    for k, e in enumerate(extra):
        e.reset(seed=k)
    per_env = max(0.0, (_rss_mb() - rss0) / len(extra))
    for e in extra:
        e.close()
    rng = np.random.default_rng(0)
    best_env, best_floor, best_step, resets, reset_s = 0.0, 0.0, 0.0, 0, 0.0
    best_interface = 0.0
    for _ in range(repeats):
        rate, in_reset, count = _env_rate(env, steps, rng)
        best_env = max(best_env, rate)
        best_step = max(best_step, steps / (steps / rate - in_reset) if in_reset else rate)
        resets, reset_s = resets + count, reset_s + in_reset
        env.reset(seed=1)
        best_floor = max(best_floor, _floor(env, steps))
        env.reset(seed=2)
        best_interface = max(best_interface, _interface(env, steps))
        env.reset(seed=3)
    min_steps = env.max_steps if sustained_steps is None else sustained_steps
    sustained = [sustained_run(env, min_steps, rng, seed=1000 * (k + 1)) for k in range(runs)]
    env.close()
    rates = [r for r, _, _ in sustained]
    headline = statistics.median(rates)
    return {"task": task, "robots": n_robots, "substeps": env.substeps,
            "sustained_steps_per_s": headline, "sustained_runs": rates,
            "sustained_env_steps": [s for _, s, _ in sustained],
            "sustained_episodes": [e for _, _, e in sustained],
            "sustained_agent_steps_per_s": headline * n_robots,
            "sustained_ratio": headline / best_floor,
            "env_steps_per_s": best_env, "agent_steps_per_s": best_env * n_robots,
            "floor_steps_per_s": best_floor, "ratio": best_env / best_floor,
            "step_ratio": best_step / best_floor,
            "interface_steps_per_s": best_interface,
            "interface_ratio": best_interface / best_floor,
            "resets_per_1k_steps": 1000.0 * resets / (repeats * steps),
            "reset_ms": 1e3 * reset_s / resets if resets else 0.0,
            "env_memory_mb": per_env}


def bench_envs(tasks: list[str] | None = None, counts: tuple[int, ...] = COUNTS,
               steps: int = 500, repeats: int = 5, action_mode: str | None = None,
               runs: int = 5, sustained_steps: int | None = None) -> list[dict[str, Any]]:
    """Rows of :func:`bench_task` for every task (default: all) and robot count it allows.

    Args:
        tasks: Task names (default: every registered task).
        counts: Robot counts (a task's larger ones are skipped).
        steps: Env steps per burst.
        repeats: Interleaved bursts, best kept.
        action_mode: Override the tasks' default action mode (``wrench``). Random
            wrench actions mostly leave the force/torque polytope, so the saturating
            allocation runs for most robots; ``rotor`` measures the env without it.
        runs: Sustained runs per row (median is the headline).
        sustained_steps: Least env steps of a sustained run (default: one whole
            time-limited episode of the row's env).
    """
    from cobot_envs import registry

    rows = []
    for task in tasks or list(registry.TASKS):
        limit = registry.task_class(task).config_class.max_robots
        extra: dict[str, Any] = {"n_loads": 1} if task == "unload" else {}
        if action_mode is not None:
            extra["action_mode"] = action_mode
        for n in counts:
            if n <= limit:
                row = bench_task(task, n, steps, repeats, runs, sustained_steps, **extra)
                row["action_mode"] = action_mode or registry.task_class(
                    task).config_class().action_mode
                rows.append(row)
    return rows


#: Columns of :func:`format_rows`: the sustained headline first, the best burst beside it.
COLUMNS = ("task", "robots", "action_mode", "substeps", "sustained_steps_per_s",
           "env_steps_per_s", "sustained_agent_steps_per_s", "floor_steps_per_s",
           "sustained_ratio", "ratio", "step_ratio", "interface_ratio", "resets_per_1k_steps",
           "reset_ms", "env_memory_mb")


def format_rows(rows: list[dict[str, Any]]) -> str:
    """A plain-text table of :func:`bench_envs` rows (``env_steps_per_s``: best burst)."""
    width = max(len(h) for h in COLUMNS)
    lines = [" | ".join(f"{h:>{width}}" for h in COLUMNS)]
    for r in rows:
        lines.append(" | ".join(f"{r[h]:>{width}.4g}" if isinstance(r[h], float)
                                else f"{r[h]!s:>{width}}" for h in COLUMNS))
    return "\n".join(lines)
