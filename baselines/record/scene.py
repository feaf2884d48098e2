"""What one step of a recorded episode is, and the loop that flies and records an episode.

An :class:`Episode` is the header of a recording: task, policy, seed, the env config,
agent names, the control rate and the scene (:class:`cobot_envs.world.snapshot.SceneSpec`:
station boxes, slots, hatch, every body's shape, the camera). A :class:`Step` is one
control step (step 0: right after the reset): the picture's state
(:class:`cobot_envs.world.snapshot.SceneState`, true poses as the env read them: float64,
robots then loads), every body's twist (linear velocity in the world frame, angular
velocity in its own frame), each robot's commanded wrench (body frame, the rotor commands
held at the end of the step through the actuation matrix), the rewards and infos, and
the robot cameras' last frames with the loads each sees (boxes from its segmentation
mask) when a camera is on. :func:`fly` runs a policy in an env
and hands each step to the recorders (:mod:`baselines.record.ros_bag`,
:mod:`baselines.record.rerun_log`); recording only reads what the env already computed,
so the episode is the same with and without it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from cobot_envs.envs.render_view import detections, task_spec, task_state
from cobot_envs.world.snapshot import Detection, SceneSpec, SceneState

#: Format version written into every recording's metadata.
FORMAT_VERSION = "1"


@dataclass
class Episode:
    """The header of a recording (see the module doc)."""

    task: str
    policy: str
    seed: int
    config: dict[str, Any]
    agents: list[str]
    control_hz: int
    spec: SceneSpec

    @property
    def body_names(self) -> list[str]:
        """Robots then loads, in the order of every step's arrays."""
        return [b.name for b in self.spec.bodies]


@dataclass
class Step:
    """One control step of a recording (see the module doc)."""

    index: int
    scene: SceneState
    velocities: np.ndarray  # (n_bodies, 3) world frame
    rates: np.ndarray  # (n_bodies, 3) body frame
    wrenches: np.ndarray  # (n_robots, 6): force, torque, body frame
    rewards: np.ndarray  # (n_robots,), 0 at step 0
    infos: dict[str, dict[str, Any]] = field(default_factory=dict)
    cameras: list[Any] = field(default_factory=list)  # CameraFrame per robot
    detections: list[tuple[Detection, ...]] = field(default_factory=list)  # per camera

    @property
    def time(self) -> float:
        """Simulated time (s)."""
        return self.scene.time


class Recorder(Protocol):
    """What :func:`fly` writes to (a bag or an ``.rrd``)."""

    def begin(self, episode: Episode) -> None:
        """The episode's header (before the first step)."""

    def write(self, step: Step) -> None:
        """One step."""

    def close(self) -> None:
        """Finish the file."""


def episode_of(env: Any, policy: str, seed: int, config: dict[str, Any]) -> Episode:
    """The header of the env's episode (after its reset)."""
    task = env.task
    spec = task_spec(task, env.world, env.config, env.cameras)
    return Episode(task.name, policy, seed, dict(config), list(env.possible_agents),
                   int(env.config.control_hz), spec)


def capture(env: Any, index: int, rewards: dict[str, float] | None = None,
            infos: dict[str, dict[str, Any]] | None = None) -> Step:
    """The :class:`Step` of the env's current frame (``rewards``/``infos``: of the step
    that led to it; none at step 0)."""
    task, frame, world = env.task, env.frame, env.world
    r = frame.robots
    vel = np.concatenate([np.asarray(r.velocity, float)]
                         + [np.asarray(s.linear_velocity, float)[None] for s in frame.loads])
    rate = np.concatenate([np.asarray(r.angular_velocity, float)]
                          + [np.asarray(s.angular_velocity, float)[None] for s in frame.loads])
    a = np.asarray(task.model.actuation_matrix, float)
    wrenches = np.array([a @ world.rotor_commands(w) for w in task.robot_ids]).reshape(-1, 6)
    rew = np.zeros(task.n)
    for i, agent in enumerate(env.possible_agents):
        rew[i] = float((rewards or {}).get(agent, 0.0))
    cams = list(env.cameras.frames) if env.cameras is not None else []
    seen = [detections(f.segmentation, task.load_ids) for f in cams]
    return Step(index, task_state(task, frame, env.cameras), vel, rate, wrenches, rew,
                dict(infos or {}), cams, seen)


def fly(env: Any, policy: Any, seed: int, recorders: Sequence[Recorder] = (), name: str = "",
        config: dict[str, Any] | None = None, max_steps: int | None = None,
        on_step: Callable[[Any, int], None] | None = None) -> tuple[int, dict[str, Any]]:
    """Fly one seeded episode of ``policy`` in ``env``, writing it to ``recorders``.

    Args:
        env: A :class:`cobot_envs.envs.parallel.CobotParallelEnv`.
        policy: An object with SB3's ``predict`` (reset first if it has ``reset``).
        seed: Episode seed.
        recorders: Where the steps go (begun with the episode's header, then closed);
            without any, nothing is captured.
        name: The policy's name for the header (``scripted``, ``learned``, a path).
        config: The env config (for the header).
        max_steps: Stop after this many steps (None: at the episode's end).
        on_step: Called with the env and the step index after the reset (0) and after
            every step (e.g. to draw it).

    Returns:
        The steps flown and the last info of the first agent.
    """
    obs, _ = env.reset(seed=seed)
    if hasattr(policy, "reset"):
        policy.reset()
    if recorders:
        episode = episode_of(env, name, seed, config or {})
        for rec in recorders:
            rec.begin(episode)
    k, info = 0, {}
    try:
        _write(recorders, env, 0, None, None)
        if on_step is not None:
            on_step(env, 0)
        limit = math.inf if max_steps is None else max_steps
        while env.agents and k < limit:
            act, _ = policy.predict(obs)
            obs, rewards, _, _, infos = env.step(act)
            k += 1
            info = next(iter(infos.values()), {})
            _write(recorders, env, k, rewards, infos)
            if on_step is not None:
                on_step(env, k)
    finally:
        for rec in recorders:
            rec.close()
    return k, info


def _write(recorders: Sequence[Recorder], env: Any, k: int, rewards: Any, infos: Any) -> None:
    if recorders:
        step = capture(env, k, rewards, infos)
        for rec in recorders:
            rec.write(step)
