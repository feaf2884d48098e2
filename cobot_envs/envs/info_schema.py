"""The ``numeric`` info schema: the same float-valued keys at reset and at every step.

The default ``info`` of :class:`~cobot_envs.envs.parallel.CobotParallelEnv` carries
strings (``failure``, ``truncation_reason``), per-task keys, and fewer keys at reset
than after a step: fine for people, fatal for wrappers that build fixed tensor specs
from the first reset (TorchRL's ``PettingZooWrapper``, BenchMARL). With
``info_schema="numeric"`` every agent's ``info`` holds exactly :func:`numeric_keys`,
all Python floats, at reset (zeros, ``time`` 0) and at every step:

* ``time``, ``success`` (0/1), ``rotor_failure`` (0/1: this robot's rotor is stuck);
* ``failure``: 0 none, 1 the task's failure (the reason string is in the default schema);
* ``truncation``: the index in :data:`TRUNCATION_CODES` (0 none, 1 ``time_limit``,
  2 ``numerical_blowup``);
* the safety monitor's episode summary (:data:`SAFETY_KEYS`) and the robot's own safety
  columns but the cost components (``cost``, ``agent_collisions``, ``agent_energy``,
  ``energy_step``; :class:`~cobot_envs.tasks.safety.SafetyColumns`);
* the task's ``Task.info_metrics`` (e.g. navigation's ``at_goal``, ``distance_to_goal``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from cobot_envs.tasks.safety import COST_COMPONENTS, INFO_COLUMNS

#: ``info["truncation"]`` codes of the numeric schema (the default schema's reasons).
TRUNCATION_CODES: tuple[str, ...] = ("", "time_limit", "numerical_blowup")
#: The safety monitor's summary keys carried by the numeric schema.
SAFETY_KEYS: tuple[str, ...] = ("min_separation", "min_wall_gap", "energy", "collisions",
                                "robot_collisions")
#: Per-agent keys of the numeric schema, before the task's metrics: the safety columns
#: (:data:`~cobot_envs.tasks.safety.INFO_COLUMNS`) less the cost components (a task may
#: replace those with its own), then the monitor's summary.
BASE_KEYS: tuple[str, ...] = ("time", "success", "failure", "truncation", "rotor_failure",
                              *(k for k in INFO_COLUMNS if k not in COST_COMPONENTS),
                              *SAFETY_KEYS)


def numeric_keys(info_metrics: tuple[str, ...]) -> tuple[str, ...]:
    """Every key of a numeric ``info``, in order (base keys, then the task's metrics)."""
    return BASE_KEYS + tuple(k for k in info_metrics if k not in BASE_KEYS)


def truncation_code(reason: str) -> int:
    """The :data:`TRUNCATION_CODES` index of a default-schema ``truncation_reason``."""
    if not reason:
        return 0
    return 1 if reason == "time_limit" else 2


def numeric_reset(agents: list[str], info_metrics: tuple[str, ...]) -> dict[str, dict[str, float]]:
    """Numeric infos at reset: every key 0.0."""
    keys = numeric_keys(info_metrics)
    return {a: dict.fromkeys(keys, 0.0) for a in agents}


def numeric_rows(keys: tuple[str, ...], parts: Sequence[Any], out: np.ndarray) -> np.ndarray:
    """Steps' numeric values of ``keys`` into ``out`` (``(len(keys), len(parts), n)``: key,
    world, robot), from each world's default-schema parts (``parts[b]``, an
    :class:`~cobot_envs.envs.step_result.InfoParts`: a per-robot column of the key, else the
    value all robots share); strings as codes (``failure`` 0/1, ``truncation``
    :func:`truncation_code`), missing keys 0."""
    for r, k in enumerate(keys):
        scalars, where = [], []
        for b, p in enumerate(parts):
            col = p.column(k)
            if col is not None:
                out[r, b] = col
                continue
            if k == "failure":
                scalars.append(1.0 if p.scalar("failure", "") else 0.0)
            elif k == "truncation":
                scalars.append(float(truncation_code(p.scalar("truncation_reason", ""))))
            else:
                scalars.append(float(p.scalar(k, 0.0)))
            where.append(b)
        if len(where) == len(parts):
            out[r] = np.array(scalars)[:, None]
        elif where:
            out[r, where] = np.array(scalars)[:, None]
    return out
