"""Adding a task from outside the package (docs/architecture.md, "Adding a task").

This module is the three pieces a new task needs, and nothing else of the package changes:

1. the task module: :class:`HoverConfig` and :class:`HoverTask` (hold a goal pose), built
   from the shared modules (:mod:`cobot_envs.tasks.layout`, :mod:`cobot_envs.tasks.sampling`,
   :mod:`cobot_envs.tasks.frame_geometry`) and the base of
   :mod:`cobot_envs.tasks.base`;
2. its registry entry: :func:`cobot_envs.registry.register_task`, with its row of
   ``cobot evaluate`` (:class:`cobot_envs.registry.EvalRow`: config, targets, episode counts);
3. its scripted policy: :class:`HoverPolicy` and
   :func:`agents.policies.registry.register_scripted`.

Registered, the task gets a Gymnasium ID, a ``cobot_envs.hover_v0`` module, the
conformance suite (:mod:`cobot_envs.envs.conformance`: PettingZoo's parallel, AEC and
seed tests, Gymnasium's ``check_env``, bitwise determinism), a row of ``cobot evaluate``
with its target (nothing under ``baselines/`` names hover) and the scripted-policy evaluator.
"""

from __future__ import annotations

import sys
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import cobot_envs
from agents.policies import registry as policies
from agents.policies.base import ScriptedPolicy
from baselines.evaluate.command import evaluate_policy, scripted_factory
from baselines.evaluate.plan import build_plan, episodes_per_row, eval_rows, rows_for
from baselines.evaluate.report import cell_summary
from baselines.evaluate.runner import episode_jobs, execute
from cobot_envs import registry
from cobot_envs.envs import conformance
from cobot_envs.geometry import quat_from_rotvec, quat_multiply_rows
from cobot_envs.robots.tracker import ReferenceSample
from cobot_envs.tasks import frame_geometry, layout, sampling
from cobot_envs.tasks.base import Frame, Outcome, Task, TaskConfig
from cobot_envs.validation import check_positive
from cobot_envs.world.sim import ZeroGWorld


# ------------------------------------------------------------------ 1. the task module
@dataclass(frozen=True)
class HoverConfig(TaskConfig):
    """Hover settings (plus every :class:`TaskConfig` field).

    Attributes:
        goal_offset: Largest distance of the goal from the start, per axis (m).
        goal_tolerance: Success radius around the goal (m).
        attitude_tolerance: Success attitude error (rad).
        distance_weight: Reward per metre of progress to the goal.
        success_bonus: Terminal reward when every robot is at its goal.
    """

    max_seconds: float = 8.0
    goal_offset: float = 0.3
    goal_tolerance: float = 0.05
    attitude_tolerance: float = 0.1
    distance_weight: float = 1.0
    success_bonus: float = 5.0

    def check(self) -> None:
        """Every hover field is positive."""
        for f in ("goal_offset", "goal_tolerance", "attitude_tolerance", "distance_weight",
                  "success_bonus"):
            check_positive(f"HoverConfig.{f}", getattr(self, f))


class HoverTask(Task):
    """Hover: each robot flies to and holds a goal pose near its start.

    The env class adds the ``## Action Space`` and ``## Observation Space`` sections
    (generated from the action modes and :meth:`observation_layout`).

    ## Rewards
    ``distance_weight`` per metre of progress, ``success_bonus`` at success.

    ## Starting State
    Robots at rest 1 m apart in the module's middle; goals within ``goal_offset``.

    ## Episode End
    Terminated when every robot is within the tolerances; truncated at ``max_seconds``.

    ## Arguments
    :class:`HoverConfig` fields.
    """

    name = "hover"
    config_class = HoverConfig
    info_metrics = ("distance_to_goal",)
    config: HoverConfig

    def observation_layout(self) -> layout.ObsLayout:
        """Own state, goal position, goal attitude."""
        return layout.ObsLayout(list(layout.OWN_STATE_BLOCKS) + [
            ("goal_position", 3, "goal minus own position, world frame (m)"),
            ("goal_attitude", 3, "rotation vector from own to goal attitude, body frame (rad)")])

    def reset(self, world: ZeroGWorld, rng: np.random.Generator) -> None:
        """Separated starts, goals a random offset away, random goal attitudes."""
        c = self.config
        starts = sampling.sample_separated(rng, self.n, np.array([3.0, -0.5, -0.5]),
                                        np.array([5.0, 0.5, 0.5]), 1.0)
        self.goal_position = starts + rng.uniform(-c.goal_offset, c.goal_offset, starts.shape)
        self.goal_quaternion = np.array([sampling.random_quaternion(rng, 0.3) for _ in starts])
        for p in starts:
            self.robot_ids.append(world.add_robot(self.model, p))
        self.prev_distance: np.ndarray | None = None

    def observe(self, frame: Frame) -> np.ndarray:
        """Own state and the goal, from the robots' estimates."""
        m = frame.measured
        return np.hstack([layout.own_state(m, self.walls), self.goal_position - m.position,
                          frame_geometry.rotvec_between(m.quaternion, self.goal_quaternion)])

    def score_step(self, world: ZeroGWorld, frame: Frame) -> Outcome:
        """Progress reward, the safety monitor's costs, team success."""
        c, r = self.config, frame.robots
        costs = self.safety_costs(frame)
        dist = frame_geometry.norms(self.goal_position - r.position)
        angle = frame_geometry.norms(frame_geometry.rotvec_between(r.quaternion, self.goal_quaternion))
        prev = dist if self.prev_distance is None else self.prev_distance
        rewards = c.distance_weight * (prev - dist)  # progress
        self.prev_distance = dist
        success = bool(np.all(dist < c.goal_tolerance) and np.all(angle < c.attitude_tolerance))
        if success:
            rewards = rewards + c.success_bonus
        return Outcome(rewards, costs, success, None, {"distance_to_goal": float(dist.mean())})


# ----------------------------------------------------------------- 3. the scripted policy
class HoverPolicy(ScriptedPolicy):
    """Track the goal pose read from the observation."""

    def act(self, obs: np.ndarray, key: Any) -> np.ndarray:
        """The tracker's action towards the goal pose."""
        state = self.own_state(obs)
        goal = state.position + self.get(obs, "goal_position")
        q = quat_multiply_rows(state.quaternion, quat_from_rotvec(self.get(obs, "goal_attitude")))[0]
        ref = ReferenceSample(tuple(goal.tolist()), quaternion=tuple((q / np.linalg.norm(q)).tolist()))
        return self.track(state, ref)


# ------------------------------------------------------------------ 2. the registry entry
#: Hover's rows of ``cobot evaluate``: two robots, the scripted policy must win 90 %, a
#: learned one 70 % with robot collisions in at most 10 % of its episodes.
HOVER_ROWS = (registry.EvalRow(config=(("n_robots", 2),), target=0.9, learned_target=0.7,
                               learned_collision_episodes=0.1, episodes=12, quick_episodes=2,
                               cost_hint=0.4),)

#: What a learned hover policy brings from its manifest: the action mode and rates only.
HOVER_INTERFACE = registry.REQUIRED_INTERFACE


@pytest.fixture(scope="module", autouse=True)
def hover_registered() -> Iterator[None]:
    """Register hover (and its expert) for this module's tests, then restore the tables."""
    saved = dict(registry.TASKS), dict(policies.SCRIPTED), dict(policies.SCRIPTED_MODE)
    module = __name__
    spec = registry.register_task("hover", f"{module}:HoverTask", small_config=(("n_robots", 2),),
                                  eval_rows=HOVER_ROWS, interface=HOVER_INTERFACE)
    policies.register_scripted("hover", {"default": f"{module}:HoverPolicy"})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield
    for table, old in zip((registry.TASKS, policies.SCRIPTED, policies.SCRIPTED_MODE), saved,
                          strict=True):
        table.clear()
        table.update(old)
    gym.envs.registry.pop(spec.gym_id, None)
    sys.modules.pop("cobot_envs.hover_v0", None)


def test_registering_makes_every_entry_point() -> None:
    spec = registry.TASKS["hover"]
    assert spec.gym_id == "cobot/Hover-v0" and spec.gym_id in gym.envs.registry
    env = cobot_envs.parallel_env("hover", n_robots=3)
    assert env.possible_agents == ["robot_0", "robot_1", "robot_2"]
    assert type(env).__name__ == "HoverParallelEnv" and "## Action Space" in type(env).__doc__
    from cobot_envs import hover_v0

    assert hover_v0.raw_env is registry.env_class("hover")
    single = cobot_envs.single_env("hover")
    assert single.observation_space.shape == (25,)
    for e in (env, single):
        e.close()


def test_bad_registrations_name_the_problem() -> None:
    with pytest.raises(ValueError, match="already registered"):
        registry.register_task("hover", f"{__name__}:HoverTask")
    with pytest.raises(ValueError, match="lower-case"):
        registry.register_task("Hover 2", f"{__name__}:HoverTask")
    with pytest.raises(ValueError, match="module:Class"):
        registry.register_task("hover2", "no_colon_here")
    with pytest.raises(ValueError, match="already has a scripted policy"):
        policies.register_scripted("hover", {"default": f"{__name__}:HoverPolicy"})
    bad_rows = {r"eval_rows\[0\] must be a cobot_envs.registry.EvalRow": (("", ()),),
                r"eval_rows\[0\]\.target must be in \[0.0, 1.0\], got 1.5": (registry.EvalRow(target=1.5),),
                r"eval_rows\[1\]\.episodes must be an integer >= 1, got 0":
                    (registry.EvalRow(), registry.EvalRow("-big", episodes=0)),
                r"eval_rows\[0\]\.suffix must be": (registry.EvalRow("big"),),
                r"eval_rows\[0\]\.cost_hint must be a finite number > 0": (registry.EvalRow(cost_hint=0),),
                r"eval_rows\[0\]\.learned_collision_episodes needs a learned_target":
                    (registry.EvalRow(learned_collision_episodes=0.1),),
                r"eval_rows repeat a \(suffix, variant\)": (registry.EvalRow(), registry.EvalRow())}
    for message, rows in bad_rows.items():
        with pytest.raises(ValueError, match=r"task 'hover2': " + message):
            registry.register_task("hover2", f"{__name__}:HoverTask", eval_rows=rows)
    with pytest.raises(ValueError, match=r"task 'hover2': interface must .* hold \('action_mode'"):
        registry.register_task("hover2", f"{__name__}:HoverTask", interface=("action_mode",))
    assert "hover2" not in registry.TASKS  # nothing half-registered


@pytest.mark.parametrize("check", ["parallel_api", "aec_api", "parallel_seed", "gymnasium",
                                   "determinism"])
def test_the_conformance_suite_passes(check: str) -> None:
    getattr(conformance, f"check_{check}")("hover")


def test_the_evaluator_has_a_row_with_its_targets_and_the_expert_succeeds() -> None:
    assert ("hover", "hover", {"n_robots": 2}, None) in eval_rows()
    rows = rows_for(["hover"])
    assert episodes_per_row(rows, quick=False, episodes=None) == {
        "hover": {"scripted": 12, "learned": 12, "random": 12}}
    quick = episodes_per_row(rows, quick=True, episodes=None)
    assert quick == {"hover": {"scripted": 2, "learned": 2, "random": 2}}
    plan = {e.policy: e for e in build_plan(rows, ["scripted", "learned", "random"], quick, 0)}
    assert plan["scripted"].config == {"n_robots": 2, "action_mode": "wrench"}
    assert plan["scripted"].seeds == [0, 1] and plan["learned"].status.startswith("no weights")
    assert plan["scripted"].interface == {"action_mode": "wrench", "control_hz": 60,
                                          "physics_hz": 240, "tracker_hz": 0}
    jobs = episode_jobs([plan["scripted"]], 1)
    assert jobs[0]["row"] == "hover"
    results = [r for out in execute(jobs, 1, progress=False) for r in out["results"]]
    scored = cell_summary(plan["scripted"], results)
    assert scored["target"] == 0.9 and scored["target_collision_episodes"] is None
    assert scored["target_met"] is True and scored["success_rate"] == 1.0
    learned = cell_summary(plan["learned"], None)
    assert (learned["target"], learned["target_collision_episodes"]) == (0.7, 0.1)
    assert learned["target_met"] is None  # no weights: not run, not judged
    out = evaluate_policy("hover", scripted_factory("hover", None), episodes=3,
                          config={"n_robots": 2})
    assert out["summary"]["success_rate"] == 1.0, out["summary"]["failures"]
    assert out["summary"]["time_to_goal_mean"] < 8.0
