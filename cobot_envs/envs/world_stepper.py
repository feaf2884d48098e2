"""WorldStepper: one control step of many same-config worlds, the trackers in one pass.

``WorldStepper(envs).step(actions)`` returns what each
:class:`~cobot_envs.envs.parallel.CobotParallelEnv` ``step`` returns for its action dict,
``step_arrays`` what each ``step_arrays`` returns, and :meth:`WorldStepper.advance` the
worlds' :class:`~cobot_envs.envs.step_result.StepRecord` s (what the batched env hands out
itself): all of them advance the worlds with the envs' own step,
:func:`~cobot_envs.envs.stepping.advance_worlds` of all of them. With a tracked action mode at
one tracker interval per control step (``velocity`` or ``setpoint`` with ``tracker_hz ==
control_hz``, the training interface) and noise-free sensors (:attr:`WorldStepper.compiled`),
every robot of every world first gets its tracker's rotor commands from one
:func:`~cobot_envs.robots.tracker_batch.tracker_commands` pass (:meth:`WorldStepper._tracker_pass`:
the references the mode computes for all worlds' rows at once,
:meth:`~cobot_envs.envs.actions.TrackedMode.reference_rows`, the states it would read), and
the step then takes those commands in place of the action modes' own per-robot tracker
calls (the same numbers, bitwise: ``tests/envs/test_batched.py``). Used by
:class:`~cobot_envs.envs.batched.BatchedParallelEnv` and by SB3's parameter-sharing VecEnv
(:class:`baselines.train.shared_vec_env.SharedPolicyVecEnv`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from cobot_envs.envs.actions import ActionMode, TrackedMode, validate_actions
from cobot_envs.envs.parallel import CobotParallelEnv
from cobot_envs.envs.step_result import StepArrays, StepRecord
from cobot_envs.envs.stepping import advance_worlds
from cobot_envs.robots.tracker_batch import REFERENCE_WIDTH, tracker_commands

StepResult = tuple[dict[str, Any], dict[str, float], dict[str, bool], dict[str, bool],
                   dict[str, dict[str, Any]]]


class _HeldCommands:
    """Stands in for a world's action mode during one ``step``: the commands the batch's
    compiled tracker pass computed for its single interval (``u``: a view of the pass's
    rows for the world)."""

    def __init__(self, mode: ActionMode, u: np.ndarray) -> None:
        self.hold, self.tracked = mode.hold, mode.tracked
        self.u = u

    def begin(self, act: np.ndarray, frame: Any) -> None:
        """Nothing: the pass computed the step's references from the same ``act`` and
        ``frame``."""

    def commands(self, k: int, world: Any, ids: list[int]) -> np.ndarray:
        """The precomputed commands (a copy: the env may edit them)."""
        return self.u.copy()


class WorldStepper:
    """Steps ``envs`` (worlds of one task config) together (see the module docstring).

    Args:
        envs: The worlds; every one must have the first one's task config.
    """

    def __init__(self, envs: Sequence[CobotParallelEnv]) -> None:
        self.envs = list(envs)
        if not self.fits(self.envs):
            raise ValueError("WorldStepper.envs must be CobotParallelEnvs of one task type and "
                             "config (copies of one env)")
        first = self.envs[0]
        mode = first.action_mode
        #: Whether the compiled tracker pass serves the steps (module docstring); may be set
        #: False to step every world with its own tracker calls (the same numbers, slower).
        self.compiled = (isinstance(mode, TrackedMode) and mode.hold == first.substeps
                         and not first.config.world_config(0).sensor_noise.any)
        n = self.n = first.task.n
        m = len(self.envs) * n
        self._rows = {"pos": np.zeros((m, 3)), "quat": np.zeros((m, 4)), "vel": np.zeros((m, 3)),
                      "rate": np.zeros((m, 3)), "ref": np.zeros((m, REFERENCE_WIDTH)),
                      "u": np.zeros((m, 6)), "saturated": np.zeros(m, bool)}
        u = self._rows["u"]
        self._held = [_HeldCommands(env.action_mode, u[b * n:(b + 1) * n])
                      for b, env in enumerate(self.envs)]

    @staticmethod
    def fits(envs: Sequence[Any]) -> bool:
        """Whether ``envs`` can be stepped together: suite envs, copies of one config."""
        if not envs or not all(isinstance(e, CobotParallelEnv) for e in envs):
            return False
        first = envs[0]
        return all(e.config == first.config and type(e.task) is type(first.task) for e in envs)

    def step(self, actions: Sequence[dict[str, Any]]) -> list[StepResult]:
        """``envs[b].step(actions[b])`` of every world, in order (every world's actions are
        checked before any world moves)."""
        for env in self.envs:
            env._check_steppable()
        acts = np.stack([validate_actions(actions[b], env.agents, env.possible_agents)
                         for b, env in enumerate(self.envs)])
        return [env._dicts(rec) for env, rec in zip(self.envs, self.advance(acts), strict=True)]

    def step_arrays(self, actions: np.ndarray, info_keys: tuple[str, ...] = ()
                    ) -> list[StepArrays]:
        """``envs[b].step_arrays(actions[b], info_keys)`` of every world, in order, of
        actions ``(num_envs, n, 6)`` already validated (clipped, rows of robots that are not
        live zeroed: :func:`~cobot_envs.envs.actions.validate_action_rows`)."""
        envs = self.envs
        for env in envs:
            env._check_steppable()
        keys = envs[0]._info_keys(tuple(info_keys))
        return [env._arrays(rec, keys) for env, rec in zip(envs, self.advance(actions),
                                                           strict=True)]

    def advance(self, acts: np.ndarray) -> list[StepRecord]:
        """:func:`~cobot_envs.envs.stepping.advance_worlds` of every world (``acts``: the
        validated ``(num_envs, n, 6)`` actions; every world must be steppable), the compiled
        pass's commands held in the action modes' place where the pass served: each world's
        :class:`~cobot_envs.envs.step_result.StepRecord`, not yet handed out."""
        envs = self.envs
        if not (self.compiled and self._tracker_pass(acts)):
            return advance_worlds(envs, acts)
        modes = [env.action_mode for env in envs]
        try:
            for env, held in zip(envs, self._held, strict=True):
                env.action_mode = held  # type: ignore[assignment]
            return advance_worlds(envs, acts)
        finally:
            for env, mode in zip(envs, modes, strict=True):
                env.action_mode = mode

    def _tracker_pass(self, acts: np.ndarray) -> bool:
        """Every world's tracker commands for this step in one compiled pass (``acts``: the
        validated ``(num_envs, n, 6)`` actions), into the stand-ins of the action modes;
        False (nothing changed) where a wrench is not finite (the world's own tracker raises
        on it)."""
        rows, envs = self._rows, self.envs
        # the estimates the modes would read now: those the frames read at the end of the
        # last step (or the reset), as nothing moved since (noise-free: the true states)
        measured = [env.frame.measured for env in envs]
        np.concatenate([m.position for m in measured], out=rows["pos"])
        np.concatenate([m.quaternion for m in measured], out=rows["quat"])
        np.concatenate([m.velocity for m in measured], out=rows["vel"])
        np.concatenate([m.angular_velocity for m in measured], out=rows["rate"])
        mode = envs[0].action_mode
        mode.reference_rows(acts.reshape(-1, 6), rows["pos"], rows["quat"],  # type: ignore[attr-defined]
                            0.0, rows["ref"])
        first = mode.trackers[0]  # type: ignore[attr-defined]
        if tracker_commands(first, rows["pos"], rows["quat"], rows["vel"], rows["rate"],
                            rows["ref"], rows["u"], rows["saturated"]) >= 0:
            return False
        saturated = rows["saturated"].tolist()
        k = 0
        for env in envs:
            for tracker in env.action_mode.trackers:  # type: ignore[attr-defined]
                tracker.steps += 1
                tracker.saturated_steps += saturated[k]
                k += 1
        return True
