"""WorldStepper: one control step of many same-config worlds, the trackers in one pass.

``WorldStepper(envs).step(actions)`` returns what each
:class:`~cobot_envs.envs.parallel.CobotParallelEnv` ``step`` returns for its action dict,
and each world *is* stepped by its own ``step``. With a tracked action mode at one tracker
interval per control step (``velocity`` or ``setpoint`` with ``tracker_hz == control_hz``, the
training interface) and noise-free sensors (:attr:`WorldStepper.compiled`), every robot of
every world first gets its tracker's rotor commands from one
:func:`~cobot_envs.robots.tracker_batch.tracker_commands` pass (:meth:`WorldStepper._tracker_pass`:
the references the mode computes, the states it would read), and each world's ``step`` then
takes those commands in place of its action mode's own per-robot tracker calls (the same
numbers, bitwise: ``tests/envs/test_batched.py``). Used by
:class:`~cobot_envs.envs.batched.BatchedParallelEnv` and by SB3's parameter-sharing VecEnv
(:class:`baselines.train.shared_vec_env.SharedPolicyVecEnv`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from cobot_envs.envs.actions import ActionMode, TrackedMode, validate_actions
from cobot_envs.envs.parallel import CobotParallelEnv
from cobot_envs.robots.tracker_batch import REFERENCE_WIDTH, reference_rows, tracker_commands

StepResult = tuple[dict[str, Any], dict[str, float], dict[str, bool], dict[str, bool],
                   dict[str, dict[str, Any]]]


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
        self.n = first.task.n
        self._held = [_HeldCommands(env.action_mode) for env in self.envs]
        m = len(self.envs) * self.n
        self._rows = {"pos": np.zeros((m, 3)), "quat": np.zeros((m, 4)), "vel": np.zeros((m, 3)),
                      "rate": np.zeros((m, 3)), "ref": np.zeros((m, REFERENCE_WIDTH)),
                      "u": np.zeros((m, 6)), "saturated": np.zeros(m, bool)}

    @staticmethod
    def fits(envs: Sequence[Any]) -> bool:
        """Whether ``envs`` can be stepped together: suite envs, copies of one config."""
        if not envs or not all(isinstance(e, CobotParallelEnv) for e in envs):
            return False
        first = envs[0]
        return all(e.config == first.config and type(e.task) is type(first.task) for e in envs)

    def step(self, actions: Sequence[dict[str, Any]]) -> list[StepResult]:
        """``envs[b].step(actions[b])`` of every world, in order."""
        held = self.compiled and self._tracker_pass(actions)
        out = []
        for b, env in enumerate(self.envs):
            mode = env.action_mode
            if held:
                env.action_mode = self._held[b]  # type: ignore[assignment]
            try:
                out.append(env.step(actions[b]))
            finally:
                env.action_mode = mode
        return out

    def _tracker_pass(self, dicts: Sequence[dict[str, Any]]) -> bool:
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
