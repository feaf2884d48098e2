"""Why a navigation policy fails: arrivals, where the robots end, and which collisions.

``python -m baselines.analysis.nav_diagnosis RUN [--episodes N] [--seed S] [--finish-at-goal]`` flies
the learned policy of ``RUN`` (a ``cobot train`` run directory or ``.safetensors`` file, in its
manifest's env config) on seeds ``S, S+1, ...`` and prints, per episode, how many robots
finished (with ``--finish-at-goal``: per-robot termination), each robot's final distance to
its goal and speed, the episode's robot-robot collisions and its length; then a summary: the
collision onsets between two moving robots and between a moving and a parked one, and the
10/50/90 % times of those onsets (s).

``--sensitivity`` also asks which inputs the policy acts on near another robot: over the
observations of those episodes whose nearest robot is within ``--near`` m (default 1.0), the
median of ``|a(o + e d)[:3] - a(o)[:3]| / e`` (``d`` a random unit 3-vector, ``e`` = 0.1, raw
units: m or m/s) for each 3-vector block of :data:`PROBED` (:func:`input_sensitivity`). A
policy that avoids its neighbours must turn when the nearest one moves; one that reads only its
goal has a neighbour figure near 0.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from baselines.common.seeds import HELDOUT_SEED


@dataclass
class Diagnosis:
    """What :func:`diagnose` measured.

    Attributes:
        episodes: Per episode: ``finished`` (robots done, or None without per-robot
            termination), ``distance`` and ``speed`` (per robot, at the end, m and m/s),
            ``robot_collisions`` and ``time`` (s).
        moving_moving, moving_parked: Robot-robot collision onsets of each kind.
        onset_times: The times of those onsets (s).
    """

    episodes: list[dict[str, object]] = field(default_factory=list)
    moving_moving: int = 0
    moving_parked: int = 0
    onset_times: list[float] = field(default_factory=list)


def _policy_env(weights: Path, finish_at_goal: bool) -> tuple[Any, Any]:
    """The navigation env of the manifest at ``weights`` (``finish_at_goal`` set) and its
    learned policy; another task's policy is refused."""
    import cobot_envs
    from agents.policies.learned import LearnedPolicy
    from baselines.evaluate.weights import resolve_weights

    path = resolve_weights(str(weights))
    manifest = json.loads(path.with_suffix(".json").read_text())
    if manifest.get("task") != "navigation":
        raise ValueError(f"{weights}: a {manifest.get('task')!r} policy; this diagnoses navigation")
    config = {**manifest["config"]["env_config"], "finish_at_goal": finish_at_goal}
    env = cobot_envs.parallel_env("navigation", **config)
    return env, LearnedPolicy(path, env.observation_space(env.possible_agents[0]).shape[0], 6)


def diagnose(weights: Path, episodes: int, seed: int, finish_at_goal: bool) -> Diagnosis:
    """Fly ``episodes`` seeded episodes of the navigation policy at ``weights``."""
    env, policy = _policy_env(weights, finish_at_goal)
    out = Diagnosis()
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        touching: set[tuple[int, int]] = set()
        infos: dict = {}
        while env.agents:
            act, _ = policy.predict(obs)
            obs, _, _, _, infos = env.step({a: act[a] for a in env.agents})
            ids, parked = env.task.robot_ids, set(env.parking.rows)
            now = {(ids.index(c.a), ids.index(c.b)) for c in env.frame.contacts
                   if c.a in ids and c.b in ids}
            for i, j in now - touching:
                if i in parked or j in parked:
                    out.moving_parked += 1
                else:
                    out.moving_moving += 1
                out.onset_times.append(float(env.frame.time))
            touching = now
        frame, task = env.frame, env.task
        info = next(iter(infos.values()))
        out.episodes.append({
            "seed": seed + k,
            "finished": int(task.finished.sum()) if finish_at_goal else None,
            "distance": np.linalg.norm(frame.robots.position - task.goal_position, axis=1).round(3).tolist(),
            "speed": np.linalg.norm(frame.robots.velocity, axis=1).round(3).tolist(),
            "robot_collisions": float(info["robot_collisions"]), "time": float(info["time"])})
    env.close()
    return out


#: The 3-vector inputs :func:`input_sensitivity` probes: (label, layout block, offset in it);
#: the neighbour block starts with the nearest robot's relative position and velocity.
PROBED: tuple[tuple[str, str, int], ...] = (
    ("goal_position", "goal_position", 0), ("nearest_robot_position", "neighbors", 0),
    ("nearest_robot_velocity", "neighbors", 3), ("own_velocity", "velocity", 0),
    ("own_position", "position", 0))


def input_sensitivity(policy: Any, observations: np.ndarray, layout: Any, seed: int = 0,
                      step: float = 0.1, course_horizon: float | None = None) -> dict[str, float]:
    """Median response of ``policy``'s position command (its first three actions) to a
    ``step`` along a random unit direction of each :data:`PROBED` block, per unit of input.

    Args:
        policy: Has ``predict(batch) -> (actions, _)`` on an ``(n, obs)`` array (a
            :class:`~agents.policies.learned.LearnedPolicy`).
        observations: ``(n, obs)`` raw observations.
        layout: The task's :class:`~cobot_envs.tasks.layout.ObsLayout`.
        course_horizon: Where the layout has ``neighbor_course`` (derived from the
            neighbours), its horizon (``NavigationConfig.course_horizon``): the block is
            recomputed after each move, so a moved neighbour is moved in every input.
    """
    obs = np.asarray(observations, dtype=np.float64)
    if obs.ndim != 2 or len(obs) == 0:
        raise ValueError(f"input_sensitivity needs a non-empty (n, obs) array, got shape {obs.shape}")
    course = layout.slices.get("neighbor_course")
    if course is not None:
        if course_horizon is None:
            raise ValueError("input_sensitivity: the layout has 'neighbor_course'; give its "
                             "course_horizon so the probe can recompute it")
        from cobot_envs.tasks.layout import COURSE_SIZE, course_into

        nb, k = layout.slices["neighbors"], (course.stop - course.start) // COURSE_SIZE
    rng = np.random.default_rng(seed)
    base = np.asarray(policy.predict(obs)[0], dtype=np.float64)[:, :3]
    out = {}
    for label, block, offset in PROBED:
        d = rng.normal(size=(len(obs), 3))
        d *= step / np.linalg.norm(d, axis=1, keepdims=True)
        moved = obs.copy()
        start = layout.slices[block].start + offset
        moved[:, start:start + 3] += d
        if course is not None:
            for row in moved:
                row[course] = 0.0
                course_into(row[nb], k, course_horizon, row[course])
        act = np.asarray(policy.predict(moved)[0], dtype=np.float64)[:, :3]
        out[label] = float(np.median(np.linalg.norm(act - base, axis=1)) / step)
    return out


def near_observations(weights: Path, episodes: int, seed: int, near: float) -> tuple[np.ndarray, Any, Any]:
    """The greedy policy's observations (per-robot termination) whose nearest robot is within
    ``near`` m, the policy and the task (its ``layout`` and ``config``)."""
    env, policy = _policy_env(weights, True)
    nb = env.task.layout.slices["neighbors"].start
    bank = []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        while env.agents:
            bank += [o for o in obs.values() if np.linalg.norm(o[nb:nb + 3]) < near]
            act, _ = policy.predict(obs)
            obs, _, _, _, _ = env.step({a: act[a] for a in env.agents})
    task = env.task
    env.close()
    if not bank:
        raise ValueError(f"{weights}: no robot came within {near} m of another in {episodes} "
                         f"episodes from seed {seed}")
    return np.array(bank), policy, task


def main(argv: list[str] | None = None, prog: str | None = None) -> None:
    """Command-line entry."""
    p = argparse.ArgumentParser(prog=prog, description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("weights", type=Path)
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--seed", type=int, default=HELDOUT_SEED)
    p.add_argument("--finish-at-goal", action="store_true", help="per-robot termination")
    p.add_argument("--sensitivity", action="store_true",
                   help="also the policy's response to each input block near another robot")
    p.add_argument("--near", type=float, default=1.0,
                   help="--sensitivity: observations whose nearest robot is within this (m)")
    args = p.parse_args(argv)
    d = diagnose(args.weights, args.episodes, args.seed, args.finish_at_goal)
    for e in d.episodes:
        print(json.dumps(e))
    times = np.percentile(d.onset_times, [10, 50, 90]).round(2).tolist() if d.onset_times else []
    print(f"robot-robot collision onsets: {d.moving_moving} between moving robots, "
          f"{d.moving_parked} with a parked one; onset time 10/50/90 %: {times} s")
    if args.sensitivity:
        obs, policy, task = near_observations(args.weights, args.episodes, args.seed, args.near)
        figures = input_sensitivity(policy, obs, task.layout,
                                    course_horizon=task.config.course_horizon)
        print(f"position-command response per unit input, median over {len(obs)} observations "
              f"with a robot within {args.near} m: "
              + ", ".join(f"{k} {v:.3f}" for k, v in figures.items()))


if __name__ == "__main__":
    main()
