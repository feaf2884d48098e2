"""Action modes as plug-ins: each turns the validated ``(n, 6)`` action array of one
control step into rotor commands, once or per tracker step.

Every mode is a ``Box(-1, 1, (6,), float32)`` per robot (actions are clipped to the box
by the env before they reach a mode). ``config.action_mode`` picks the class from
:data:`ACTION_MODE_CLASSES`, the one table of modes:

* ``rotor`` (:class:`RotorMode`): the six rotor commands ``u`` (eq. 4), held for the
  control step.
* ``wrench`` (:class:`WrenchMode`): body force ``a[:3] * force_ball_radius`` (N) and
  torque ``a[3:] * torque_ball_radius`` (N m), allocated to ``u`` torque-first
  (:func:`cobot_envs.robots.allocation.allocate`), held for the control step.
* ``setpoint`` (:class:`SetpointMode`): a pose increment from the robot's current
  estimate, position ``a[:3] * setpoint_position_scale`` (m, world frame) and attitude
  ``exp(a[3:] * setpoint_angle_scale)`` (rotation vector, body frame), tracked by
  :class:`cobot_envs.robots.tracker.PoseTracker` at ``tracker_hz`` (0: the physics rate).
* ``velocity`` (:class:`VelocityMode`): a linear velocity demand ``a[:3] * velocity_scale``
  (m/s, world frame) and a body-rate demand ``a[3:] * rate_scale`` (rad/s), tracked by the
  same tracker with the moving reference they define from the robot's estimate at the
  start of the step: ``x_d(t) = x_0 + v_d t``, ``q_d(t) = q_0 exp(w_d t)`` (feed-forward
  ``v_d``, ``w_d``): what a visual-servoing loop commands.

A mode is asked for the commands of each *interval* of the control step: one interval
of all ``physics_hz / control_hz`` substeps for the held modes, ``physics_hz /
tracker_hz`` substeps each for the tracked ones (:attr:`ActionMode.hold`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from cobot_envs.geometry import quat_from_rotvec, quat_multiply_rows
from cobot_envs.robots.allocation import allocate_scaled
from cobot_envs.robots.cobot import CobotModel
from cobot_envs.robots.rotor_kernels import clip_live_rows, clip_rows
from cobot_envs.robots.state import BodyState
from cobot_envs.robots.tracker import PoseTracker, ReferenceSample
from cobot_envs.robots.tracker_batch import REFERENCE_COLUMNS, REFERENCE_WIDTH, reference_samples
from cobot_envs.tasks.base import Frame, TaskConfig
from cobot_envs.tasks.frame_geometry import RobotArrays, norms
from cobot_envs.validation import check_action
from cobot_envs.world.sensors import noisy_state
from cobot_envs.world.sim import ZeroGWorld


def wrench_scale(model: CobotModel) -> np.ndarray:
    """Wrench mode's scale: ``[force_ball_radius] * 3 + [torque_ball_radius] * 3``."""
    return np.array([model.force_ball_radius] * 3 + [model.torque_ball_radius] * 3)


def measure_states(world: ZeroGWorld, ids: list[int], true: RobotArrays | None = None
                   ) -> list[BodyState]:
    """``[world.measure(r) for r in ids]`` from one batched read (or from the true states
    ``true`` already read): the same states, the same noise draws in order."""
    if true is None:
        true = RobotArrays(*world.body_states(ids))
    noise = world.config.sensor_noise
    return [noisy_state(true.state(i), noise, world.rng) for i in range(true.n)]


def validate_actions(actions: Mapping[str, Any], live: list[str], agents: list[str]) -> np.ndarray:
    """The action dict of the ``live`` agents as an (n, 6) array in ``agents`` order (the
    env's possible agents), clipped to [-1, 1]; raises ValueError naming the agent on a
    missing, unknown, misshaped or non-finite action."""
    if (type(actions) is dict or isinstance(actions, Mapping)) and len(actions) == len(live):
        try:  # fast path: every agent present, all well formed
            arr = np.array([actions[a] for a in agents])
            if arr.dtype.kind in "biuf" and arr.shape == (len(agents), 6):  # no strings
                arr = arr.astype(float, copy=False)
                out = np.empty((len(agents), 6))
                if clip_rows(arr, math.inf, out) < 0:  # all finite: clipped to [-1, 1]
                    return out
        except (KeyError, TypeError, ValueError):
            pass
    return _validate_slow(actions, live, agents)


def validate_action_rows(actions: Any, live: np.ndarray, agents: list[str], owner: str
                         ) -> np.ndarray:
    """An action array ``(..., n, 6)`` (one row per robot of ``agents``, in their order) as
    float rows clipped to [-1, 1], the rows where ``live`` (bool, ``actions.shape[:-1]``) is
    False zeroed whatever they hold (finished robots: what :func:`validate_actions` gives
    them); raises ValueError naming ``owner``, the world (leading index, if any) and the
    agent on a wrong shape or dtype or a non-finite live row."""
    arr = np.asarray(actions)
    if arr.dtype.kind not in "biuf" or arr.shape[-2:] != (len(agents), 6) or \
            arr.shape[:-1] != live.shape:
        raise ValueError(f"{owner}: actions must have shape {(*live.shape, 6)} (a row of 6 "
                         f"numbers per agent of {agents}), got shape {arr.shape} dtype "
                         f"{arr.dtype}")
    rows = arr.reshape(-1, 6).astype(float, copy=False)
    out = np.empty(rows.shape)
    bad = clip_live_rows(rows, live.reshape(-1), out)
    if bad >= 0:
        world, i = divmod(bad, len(agents))
        where = f"world {world}, " if live.ndim > 1 else ""
        col = int(np.argmax(~np.isfinite(rows[bad])))
        raise ValueError(f"{owner}: {where}action for agent {agents[i]!r} is not finite at "
                         f"index {col}: {rows[bad, col]}")
    return out.reshape(arr.shape)


def _validate_slow(actions: Mapping[str, Any], live: list[str], agents: list[str]) -> np.ndarray:
    if not isinstance(actions, Mapping):
        raise ValueError(f"actions must be a dict agent -> action, got {type(actions).__name__}"
                         f"; agents are {live}")
    unknown = sorted(set(actions) - set(live), key=str)
    if unknown:
        raise ValueError(f"actions for unknown or finished agent(s) {unknown}; "
                         f"live agents are {live}")
    missing = [a for a in live if a not in actions]
    if missing:
        raise ValueError(f"missing actions for agent(s) {missing}; every live agent needs "
                         f"one: {live}")
    out = np.zeros((len(agents), 6))  # finished agents' rows: zeros (their robots are parked)
    for i, agent in enumerate(agents):
        if agent in actions:
            out[i] = np.clip(check_action(agent, actions[agent], 6), -1.0, 1.0)
    return out


class ActionMode:
    """One action mode: rotor commands for each interval of a control step.

    Args:
        config: The task config (scales, rates).
        model: The robot model (wrench scale, tracker).
        n: Number of robots.
    """

    #: True: the commands follow the robots' state within the step (a tracker runs).
    tracked: ClassVar[bool] = False

    def __init__(self, config: TaskConfig, model: CobotModel, n: int) -> None:
        self.config = config
        self.model = model
        self.n = n
        substeps = config.physics_hz // config.control_hz
        #: Physics steps each command is held (the whole control step for held modes).
        self.hold = substeps

    def reset(self) -> None:
        """Start an episode (tracked modes rebuild their trackers)."""

    def begin(self, act: np.ndarray, frame: Frame) -> None:
        """A new control step: ``act`` the clipped (n, 6) actions, ``frame`` the world as
        last read (its ``measured`` states are the robots' estimates)."""
        self._act = act
        self._frame = frame

    def commands(self, k: int, world: ZeroGWorld, ids: list[int]) -> np.ndarray:
        """Rotor commands (n, 6) of interval ``k`` (a new array, the env may edit it)."""
        raise NotImplementedError

    def __getstate__(self) -> dict[str, Any]:
        """Pickle the configuration, not the step's state (:meth:`reset` rebuilds it)."""
        return {k: v for k, v in self.__dict__.items() if not k.startswith("_") and k != "trackers"}


class RotorMode(ActionMode):
    """``rotor``: the actions are the rotor commands."""

    def commands(self, k: int, world: ZeroGWorld, ids: list[int]) -> np.ndarray:
        """The actions, copied."""
        return self._act.copy()


class WrenchMode(ActionMode):
    """``wrench``: a body wrench on the balls' scale, allocated torque-first."""

    def __init__(self, config: TaskConfig, model: CobotModel, n: int) -> None:
        super().__init__(config, model, n)
        self.scale = wrench_scale(model)

    def commands(self, k: int, world: ZeroGWorld, ids: list[int]) -> np.ndarray:
        """``allocate_many`` of ``act * scale``, in one compiled pass."""
        u = np.empty(self._act.shape)
        allocate_scaled(self._act, self.scale, self.model.actuation_inverse, u)
        return u


class TrackedMode(ActionMode):
    """A reference per robot, tracked by a :class:`PoseTracker` at ``tracker_hz``."""

    tracked = True

    def __init__(self, config: TaskConfig, model: CobotModel, n: int) -> None:
        super().__init__(config, model, n)
        self.hold = config.physics_hz // (config.tracker_hz or config.physics_hz)
        self.trackers: list[PoseTracker] = []

    def reset(self) -> None:
        """A fresh tracker per robot."""
        self.trackers = [PoseTracker(self.model) for _ in range(self.n)]

    def reference_rows(self, act: np.ndarray, position: np.ndarray, quaternion: np.ndarray,
                       tau: float, out: np.ndarray) -> None:
        """The references ``tau`` seconds into a control step of robots whose estimates at its
        start are ``position`` / ``quaternion`` (rows) under the clipped actions ``act``
        (rows), as reference rows into ``out`` (:data:`~cobot_envs.robots.tracker_batch.
        REFERENCE_COLUMNS`): the mode's one definition of its reference, for one world's
        robots or for many worlds' stacked (row by row, the same numbers)."""
        raise NotImplementedError

    def references(self, k: int, dt: float) -> list[ReferenceSample]:
        """The robots' references in interval ``k`` (``dt``: the physics step)."""
        return reference_samples(self._rows(k * self.hold * dt))

    def _rows(self, tau: float) -> np.ndarray:
        """:meth:`reference_rows` of this step's actions and estimates."""
        m = self._frame.measured
        rows = np.empty((self.n, REFERENCE_WIDTH))
        self.reference_rows(self._act, m.position, m.quaternion, tau, rows)
        return rows

    def commands(self, k: int, world: ZeroGWorld, ids: list[int]) -> np.ndarray:
        """The trackers' commands from fresh (noisy, if the world's sensors are) states."""
        refs = self.references(k, world.dt)
        return np.array([tr.step(st, ref).u for tr, st, ref in
                         zip(self.trackers, measure_states(world, ids), refs, strict=True)])

    @staticmethod
    def moved(position: np.ndarray, quaternion: np.ndarray, offset: np.ndarray,
              rotvec: np.ndarray | None, velocity: np.ndarray | None, rate: np.ndarray | None,
              out: np.ndarray) -> None:
        """Reference rows into ``out``: each pose (``position`` / ``quaternion`` rows) moved by
        ``offset`` (world) and turned by ``rotvec`` (body frame; None: not turned), with the
        feed-forward ``velocity`` and body ``rate`` (None: zero); no acceleration."""
        col = REFERENCE_COLUMNS
        out[:, col["position"]] = position + offset
        quat = quaternion if rotvec is None else quat_multiply_rows(quaternion, quat_from_rotvec(rotvec))
        out[:, col["quaternion"]] = quat / norms(quat)[:, None]  # np.linalg.norm's arithmetic
        out[:, col["velocity"]] = 0.0 if velocity is None else velocity
        out[:, col["angular_velocity"]] = 0.0 if rate is None else rate
        out[:, col["acceleration"]] = 0.0
        out[:, col["angular_acceleration"]] = 0.0


class SetpointMode(TrackedMode):
    """``setpoint``: a pose increment from the robots' estimates, fixed for the step."""

    def begin(self, act: np.ndarray, frame: Frame) -> None:
        """The step's references, from the estimates at its start."""
        super().begin(act, frame)
        self._refs = reference_samples(self._rows(0.0))

    def reference_rows(self, act: np.ndarray, position: np.ndarray, quaternion: np.ndarray,
                       tau: float, out: np.ndarray) -> None:
        """The pose moved by ``act[:, :3] * setpoint_position_scale`` and turned by
        ``act[:, 3:] * setpoint_angle_scale``, the same at every ``tau``."""
        c = self.config
        self.moved(position, quaternion, act[:, :3] * c.setpoint_position_scale,
                   act[:, 3:] * c.setpoint_angle_scale, None, None, out)

    def references(self, k: int, dt: float) -> list[ReferenceSample]:
        """The same references in every interval."""
        return self._refs


class VelocityMode(TrackedMode):
    """``velocity``: the moving reference of a velocity and body-rate demand."""

    def reference_rows(self, act: np.ndarray, position: np.ndarray, quaternion: np.ndarray,
                       tau: float, out: np.ndarray) -> None:
        """The pose moved by ``v tau`` and turned by ``w tau`` (``v = act[:, :3] *
        velocity_scale``, ``w = act[:, 3:] * rate_scale``), ``v`` and ``w`` fed forward."""
        c = self.config
        v = act[:, :3] * c.velocity_scale
        w = act[:, 3:] * c.rate_scale
        self.moved(position, quaternion, v * tau, None if tau == 0.0 else w * tau, v, w, out)


class Parking:
    """Per-robot termination: the finished robots, each held at its park pose.

    A parked robot's rotor commands come from a :class:`PoseTracker` of its own on a fixed
    reference (the task's :meth:`~cobot_envs.tasks.base.Task.park_pose`, at rest), at the action mode's
    interval, replacing the commands the mode computed for its row: station keeping, so a
    finished robot stays there (an obstacle the others must still avoid). The env resets it
    with every episode (also after unpickling).

    Args:
        model: The robot model the trackers are built on.
    """

    def __init__(self, model: CobotModel) -> None:
        self.model = model
        self.reset()

    def reset(self) -> None:
        """No robot parked (a new episode)."""
        #: Rows (robot indices) of the parked robots, in the order they finished.
        self.rows: list[int] = []
        self._trackers: list[PoseTracker] = []
        self._refs: list[ReferenceSample] = []

    def park(self, i: int, position: np.ndarray, quaternion: np.ndarray) -> None:
        """Hold robot ``i`` from now on at ``position`` (world) and ``quaternion``."""
        self.rows.append(i)
        self._trackers.append(PoseTracker(self.model))
        self._refs.append(ReferenceSample(tuple(map(float, position)),
                                          quaternion=tuple(map(float, quaternion))))

    def apply(self, u: np.ndarray, world: ZeroGWorld, ids: list[int]) -> np.ndarray:
        """``u`` with the parked robots' rows replaced by their trackers' commands."""
        if self.rows:
            states = measure_states(world, [ids[i] for i in self.rows])
            for i, tr, st, ref in zip(self.rows, self._trackers, states, self._refs, strict=True):
                u[i] = tr.step(st, ref).u
        return u


#: ``config.action_mode`` -> its plug-in: the one table of action modes.
ACTION_MODE_CLASSES: dict[str, type[ActionMode]] = {
    "rotor": RotorMode, "wrench": WrenchMode, "setpoint": SetpointMode, "velocity": VelocityMode}


def make_action_mode(config: TaskConfig, model: CobotModel, n: int) -> ActionMode:
    """The plug-in of ``config.action_mode`` (the config has validated the name)."""
    return ACTION_MODE_CLASSES[config.action_mode](config, model, n)
