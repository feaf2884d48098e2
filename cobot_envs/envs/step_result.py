"""What one control step of a :class:`~cobot_envs.envs.parallel.CobotParallelEnv` hands out.

The env advances a step once (:class:`StepRecord`: the frame, the task's outcome, every
robot's observation row, reward and termination) and then hands it out either as
PettingZoo dicts (``step``) or as arrays (``step_arrays``, :class:`StepArrays`, what the
batched env moves). Each robot's ``info`` comes from one account of where each value is
(:class:`InfoParts`: the values all robots share and the per-robot columns), written out
as the default schema's dicts (:func:`default_infos`) or as the numeric schema's rows of
the keys asked for (:func:`~cobot_envs.envs.info_schema.numeric_rows`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from cobot_envs.tasks.base import Frame, Outcome, Task
from cobot_envs.tasks.safety import COST_COMPONENTS, INFO_COLUMNS, INT_COLUMNS, ROW


@dataclass(slots=True)
class StepRecord:
    """One control step, advanced (before it is handed out).

    Attributes:
        stepping: The agents of the step (those live when it began).
        rows: Their robot indices, in ``stepping`` order.
        frame: The world as read after the step; None when the numerical guard stopped it.
        outcome: The task's score (None with ``frame``).
        truncation: ``""``, ``"time_limit"`` or the guard's ``numerical_blowup`` reason.
        obs: ``(n, d)`` float32 observation rows of every robot (the last finite ones after
            a blow-up).
        rewards: ``(n,)`` rewards of every robot (0 after a blow-up).
        terminated: ``(n,)`` bool: the robots of ``stepping`` that terminated this step
            (all of them when the episode did, the finishers of per-robot termination).
        truncated: The episode was truncated (time limit or the guard).
        failed: Row of the robot whose rotor is stuck (-1: none).
        time: Simulated time at the end of the step (s).
    """

    stepping: list[str]
    rows: list[int]
    frame: Frame | None
    outcome: Outcome | None
    truncation: str
    obs: np.ndarray
    rewards: np.ndarray
    terminated: np.ndarray
    truncated: bool
    failed: int
    time: float


class StepArrays(NamedTuple):
    """``CobotParallelEnv.step_arrays``'s result, one row per robot (agent order).

    Attributes:
        obs: ``(n, d)`` float32 observations (rows of robots not in ``live`` are not
            handed out by ``step``: a batch keeps their last row).
        rewards: ``(n,)`` rewards, 0 where not ``live``.
        live: ``(n,)`` bool, the robots that stepped (the agents when the step began).
        terminated: ``(n,)`` bool, the robots that terminated this step (``step``'s
            ``terminations`` that are True). ``live`` and ``terminated`` may be shared
            read-only arrays: copy them to change them.
        truncated: The episode was truncated.
        ended: The episode is over (``agents`` is empty): reset before the next step.
        info: ``(len(info_keys), n)`` numeric info values of the keys asked for, 0 where not
            ``live``.
    """

    obs: np.ndarray
    rewards: np.ndarray
    live: np.ndarray
    terminated: np.ndarray
    truncated: bool
    ended: bool
    info: np.ndarray


#: The keys of :meth:`InfoParts.shared` that come from the step itself.
_BASE_KEYS = frozenset(("time", "success", "failure", "truncation_reason"))
#: Each safety column's row in the monitor's table.
_ROW_OF = {k: r for r, k in enumerate(INFO_COLUMNS)}
#: ``rotor_failure`` of ``n`` robots none of whose rotors is stuck (read-only).
_NO_FAILURE: dict[int, np.ndarray] = {}


class InfoParts:
    """A step's ``info`` before it is written out, each value looked up where it is asked
    for (:meth:`column`, :meth:`scalar`) or all of them (:meth:`shared`, :meth:`columns`).

    The values every robot's ``info`` holds (:meth:`shared`): time, success, failure,
    truncation reason, then the safety monitor's summary, then the task's metrics (a later
    one of the same key wins). The per-robot columns (:meth:`columns`, ``(n,)`` each, in
    ``info`` order, a key there overriding :meth:`shared`): the monitor's columns of the step
    (for a task with its own cost components, those components and their sum as ``cost`` in
    place of the monitor's) and ``rotor_failure``. After a blow-up only the time, the
    success (False), the failure ('') and the reason.

    Args:
        task: The env's task (its safety monitor holds the step's columns).
        record: The step.
    """

    __slots__ = ("_task", "_rec", "_summary")

    def __init__(self, task: Task, record: StepRecord) -> None:
        self._task, self._rec = task, record
        self._summary: dict[str, float] | None = None

    def _base(self) -> dict[str, Any]:
        rec, outcome = self._rec, self._rec.outcome
        if outcome is None:
            return {"time": rec.time, "success": False, "failure": "",
                    "truncation_reason": rec.truncation}
        return {"time": rec.time, "success": bool(outcome.success),
                "failure": outcome.failure or "", "truncation_reason": rec.truncation}

    def _summary_of(self) -> dict[str, float]:
        if self._summary is None:
            self._summary = self._task.safety.summary()
        return self._summary

    def shared(self) -> dict[str, Any]:
        """Every value all robots' ``info`` hold."""
        outcome = self._rec.outcome
        if outcome is None:
            return self._base()
        return {**self._base(), **self._summary_of(), **outcome.metrics}

    def scalar(self, key: str, default: Any) -> Any:
        """``shared()[key]`` (``default`` if absent), without building the others."""
        outcome = self._rec.outcome
        if outcome is not None:
            if key in outcome.metrics:
                return outcome.metrics[key]
            summary = self._summary_of()
            if key in summary:
                return summary[key]
        return self._base()[key] if key in _BASE_KEYS else default

    def _own_costs(self) -> dict[str, np.ndarray] | None:
        """The task's own cost components (None: the monitor's)."""
        outcome, safety = self._rec.outcome, self._task.safety
        return None if outcome is None or outcome.costs is safety.costs else outcome.costs

    def names(self) -> list[str]:
        """The keys of :meth:`columns`, in order."""
        if self._rec.outcome is None:
            return []
        own = self._own_costs()
        if own is None:
            return [*INFO_COLUMNS, "rotor_failure"]
        names = [k for k in INFO_COLUMNS if k not in COST_COMPONENTS]
        return [*names, *(k for k in own if k not in names), "rotor_failure"]

    def column(self, key: str) -> np.ndarray | None:
        """``columns()[key]`` (None if absent), without building the others."""
        rec = self._rec
        if rec.outcome is None:
            return None
        n = self._task.n
        if key == "rotor_failure":
            if rec.failed >= 0:
                return np.arange(n) == rec.failed
            none = _NO_FAILURE.get(n)
            if none is None:
                none = _NO_FAILURE[n] = np.zeros(n, bool)
                none.flags.writeable = False
            return none
        own = self._own_costs()
        if own is not None:
            if key in own:
                return own[key]
            if key == INFO_COLUMNS[ROW.cost]:
                return sum(own.values(), np.zeros(n))  # type: ignore[return-value]
            if key in COST_COMPONENTS:
                return None
        row = _ROW_OF.get(key)
        return None if row is None else self._task.safety.table[row]

    def columns(self) -> dict[str, np.ndarray]:
        """Every per-robot column, in ``info`` order."""
        return {k: self.column(k) for k in self.names()}  # type: ignore[misc]


def info_parts(task: Task, record: StepRecord) -> InfoParts:
    """:class:`InfoParts` of ``record``."""
    return InfoParts(task, record)


def default_infos(parts: InfoParts, indexed: list[tuple[int, str]]) -> dict[str, dict[str, Any]]:
    """The default schema's ``info`` of each ``(row, agent)``: the shared values and the
    agent's columns (:data:`~cobot_envs.tasks.safety.INT_COLUMNS` as ints, flags as bools,
    the rest as floats)."""
    columns = parts.columns()
    names = list(columns)
    values = [col.tolist() for col in columns.values()]
    for j, name in enumerate(names):
        if name in INT_COLUMNS:
            values[j] = [int(v) for v in values[j]]
    shared = parts.shared()
    return {agent: {**shared, **{name: vals[i] for name, vals in zip(names, values, strict=True)}}
            for i, agent in indexed}
