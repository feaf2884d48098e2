"""Policy protocol (SB3-like ``predict``) and the base of the scripted policies.

Every decision maker of the suite, scripted or learned, answers::

    action, state = policy.predict(obs, state=None, episode_start=None, deterministic=True)

``obs`` may be one observation vector (Gymnasium env), a batch (n, dim)
(vector env, one row per env), or a dict ``agent -> vector`` (PettingZoo
parallel env); the action comes back in the same form. Scripted policies
see only observations: they read them through the env's named slices
(``env.observation_slices``), never through indices or the simulator.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from cobot_envs.envs.actions import wrench_scale
from cobot_envs.geometry import cross, matrix_rotvecs, matrix_to_quaternion_floats
from cobot_envs.geometry.linalg import nearest_rotation, vec_norm
from cobot_envs.robots.cobot import CobotModel
from cobot_envs.robots.state import BodyState
from cobot_envs.robots.tracker import PoseTracker, ReferenceSample, TrackerGains


class Policy(Protocol):
    """Anything with SB3's ``predict`` signature."""

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[Any, Any]:
        """Action(s) for observation(s), and the recurrent state (None if stateless)."""


def env_info(env: Any) -> tuple[dict[str, slice], Any]:
    """``(observation_slices, task config)`` of a parallel or single env (or a wrapper)."""
    base = getattr(env, "unwrapped", env)
    par = getattr(base, "par", base)  # CobotEnv wraps a CobotParallelEnv
    return dict(par.observation_slices), par.task.config


class ScriptedPolicy:
    """Base of the scripted policies: obs decoding, tracking and the four action modes.

    Subclasses implement :meth:`act` for one robot (``key`` identifies it in
    the policy's memory). ``predict`` maps it over dicts and batches.

    Args:
        env: The environment the policy will act in (read for slices and config only).
        gains: Tracker gains (defaults: :class:`TrackerGains`).
    """

    #: Action modes the policy can produce.
    modes: tuple[str, ...] = ("wrench", "setpoint", "rotor", "velocity")

    def __init__(self, env: Any, gains: TrackerGains | None = None) -> None:
        self.slices, self.config = env_info(env)
        self.mode = self.config.action_mode
        if self.mode not in self.modes:
            raise ValueError(f"{type(self).__name__} supports action_mode in {self.modes}, "
                             f"the env uses {self.mode!r}")
        self.model = CobotModel()  # nominal robot: the policy does not know the noise
        self.tracker = PoseTracker(self.model, gains)
        self.dt = 1.0 / self.config.control_hz
        self._scale = wrench_scale(self.model)  # the env's wrench-mode scale
        self.memory: dict[Any, dict[str, Any]] = {}

    # -------------------------------------------------------------- protocol
    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[Any, Any]:
        """SB3-style predict over one vector, a batch or an agent dict (camera
        observations ``{"vector", "camera"}`` are read through their vector)."""
        if isinstance(observation, dict) and "vector" in observation:
            observation = observation["vector"]
        if isinstance(observation, dict):
            if _truthy(episode_start):
                self.reset()
            return self.act_all(observation), state
        obs = np.asarray(observation, dtype=float)
        if obs.ndim == 1:
            if _truthy(episode_start):
                self.reset()
            return self.act(obs, 0).astype(np.float32), state
        starts = np.zeros(len(obs), bool) if episode_start is None else np.asarray(episode_start)
        for i in np.flatnonzero(starts):
            self.memory.pop(i, None)
        return np.stack([self.act(o, i) for i, o in enumerate(obs)]).astype(np.float32), state

    def act_all(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Actions of every agent of a parallel env (override for centralised policies)."""
        return {a: self.act(np.asarray(vector_of(o), dtype=float), a).astype(np.float32)
                for a, o in observations.items()}

    def reset(self) -> None:
        """Forget per-episode memory."""
        self.memory.clear()

    def act(self, obs: np.ndarray, key: Any) -> np.ndarray:
        """Action of one robot (*subclass*)."""
        raise NotImplementedError

    # --------------------------------------------------------------- helpers
    def get(self, obs: np.ndarray, name: str) -> np.ndarray:
        """The named observation block."""
        return obs[self.slices[name]]

    def own_state(self, obs: np.ndarray) -> BodyState:
        """The robot's state estimate from the own-state blocks."""
        att = self.get(obs, "attitude")
        c1, c2 = att[:3], att[3:]
        rot = np.column_stack([c1, c2, cross(c1, c2)])
        return BodyState(self.get(obs, "position").copy(), np.array(matrix_to_quaternion_floats(rot)),
                         self.get(obs, "velocity").copy(), self.get(obs, "angular_velocity").copy())

    def track(self, state: BodyState, ref: ReferenceSample) -> np.ndarray:
        """The action that makes the robot follow ``ref`` in the env's action mode."""
        if self.mode == "setpoint":
            return self.setpoint_action(state, ref)
        if self.mode == "velocity":
            return self.velocity_action(state, ref)
        wrench, _, _ = self.tracker.wrench(state, ref)
        return self.wrench_action(wrench)

    def wrench_action(self, wrench: np.ndarray) -> np.ndarray:
        """Body wrench [F; M] -> action of the env's mode (wrench or rotor)."""
        if self.mode == "rotor":
            from cobot_envs.robots.allocation import allocate

            return allocate(self.model, wrench).u
        return np.clip(np.asarray(wrench) / self._scale, -1.0, 1.0)

    def setpoint_action(self, state: BodyState, ref: ReferenceSample) -> np.ndarray:
        """Setpoint-mode action: the env tracks ``p + e`` with zero velocity, so a
        desired velocity ``v_d`` becomes the offset ``e = x_d - p + v_d k_v / k_x``."""
        g = self.tracker.gains
        e = np.asarray(ref.position) - state.position + np.asarray(ref.velocity) * g.k_v / g.k_x
        from cobot_envs.tasks.frame_geometry import rotvec_between

        rv = rotvec_between(state.quaternion, np.asarray(ref.quaternion))[0]
        c = self.config
        return np.clip(np.concatenate([e / c.setpoint_position_scale,
                                       rv / c.setpoint_angle_scale]), -1.0, 1.0)


    def velocity_action(self, state: BodyState, ref: ReferenceSample) -> np.ndarray:
        """Velocity-mode action: the tracker's own velocity and rate demands, ``v_d +
        (k_x / k_v)(x_d - p)`` and ``w_d + (k_R / k_w) r`` (``r``: rotation vector to
        ``q_d``, body frame), each clamped like the tracker clamps them."""
        from cobot_envs.tasks.frame_geometry import rotvec_between

        tr, g = self.tracker, self.tracker.gains
        e = saturate((np.asarray(ref.position) - state.position) * (g.k_x / g.k_v),
                     tr.speed_limit)
        rv = rotvec_between(state.quaternion, np.asarray(ref.quaternion))[0]
        r = saturate(rv * (g.k_r / g.k_omega), tr.rate_limit)
        c = self.config
        return np.clip(np.concatenate([(np.asarray(ref.velocity) + e) / c.velocity_scale,
                                       (np.asarray(ref.angular_velocity) + r) / c.rate_scale]),
                       -1.0, 1.0)


def quat_apply_rotvec(q: np.ndarray, rotvec: np.ndarray) -> np.ndarray:
    """``q * exp(rotvec)`` (body-frame increment)."""
    from cobot_envs.geometry import quat_from_rotvec, quat_multiply_rows

    out = quat_multiply_rows(q, quat_from_rotvec(rotvec))[0]
    return out / vec_norm(out)


def matrix_log(rot: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) of a matrix that is a rotation up to round-off (one rebuilt
    from float32 observation columns): the log of its nearest rotation (scipy's
    ``Rotation.from_matrix(rot).as_rotvec()`` to round-off, without LAPACK)."""
    out = np.empty((1, 3))
    matrix_rotvecs(nearest_rotation(np.asarray(rot, dtype=float))[None], out)
    return out[0]


def saturate(v: np.ndarray, limit: float) -> np.ndarray:
    """``v`` scaled down to norm ``limit`` if longer."""
    n = vec_norm(v)
    return v * (limit / n) if n > limit and n > 0 else v


def vector_of(obs: Any) -> Any:
    """The flat vector of an observation (itself, or the ``vector`` entry of a dict)."""
    return obs["vector"] if isinstance(obs, dict) else obs


def _truthy(x: Any) -> bool:
    if x is None:
        return False
    arr = np.asarray(x)
    return bool(arr.any()) if arr.size else False


__all__ = ["Policy", "ScriptedPolicy", "env_info", "quat_apply_rotvec", "saturate", "vector_of"]
