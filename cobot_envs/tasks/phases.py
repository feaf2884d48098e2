"""Phase checks, the hold timer and the terminal reward the tasks share.

A cargo mission is a chain of phases (approach, grasp, carry, place, release);
the phase tasks (``approach``, ``grasp``, ``transport``, ``placement``) end when
their phase's check holds, and ``unload`` chains the same checks. Each check is
one :func:`within` of a :class:`Tolerance` that the task builds from its config
fields (compiled kernels call the same rule, :data:`within_jit`); the default
tolerances are written once here and read by the phase tasks' configs and by
``UnloadConfig``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit


class Tolerance(NamedTuple):
    """Upper bounds (strict) of a phase check: distance (m), angle (rad), speed (m/s) and
    rate (rad/s; ``inf``: not checked)."""

    distance: float
    angle: float
    speed: float
    rate: float = math.inf


def within(distance: float, angle: float, speed: float, rate: float, tol: Tolerance) -> bool:
    """Whether every error is below its bound of ``tol`` (the phase check)."""
    return (distance < tol.distance and angle < tol.angle and speed < tol.speed
            and rate < tol.rate)


#: :func:`within` compiled, for the score kernels (the same rule; from Python the plain
#: function is the faster call).
within_jit = njit(cache=True)(within)


#: Reached a pose (unload's approach to D1; the approach task's D2 distance and speed).
REACHED = Tolerance(distance=0.03, angle=math.radians(5.0), speed=0.03)
#: Ready to grasp: the gripper closes (the grasp task's and unload's).
GRASP_READY = Tolerance(distance=0.02, angle=math.radians(10.0), speed=0.05)
#: The slack added to the grasp distance for the attachment's largest gap (m).
ATTACH_SLACK = 0.01
#: Placed in the slot and still, ready to release (the placement task's).
PLACED = Tolerance(distance=0.03, angle=math.radians(5.0), speed=0.01, rate=0.02)
#: How long a terminal or release check must hold (s).
HOLD_SECONDS = 0.5


@dataclass
class HoldTimer:
    """A condition that must hold for ``seconds`` of simulated time.

    Attributes:
        seconds: Required duration (s).
        since: When the current run of the condition began (-1: not holding).
    """

    seconds: float
    since: float = -1.0

    def update(self, ok: bool, time: float) -> bool:
        """Fold in this step's condition at ``time``; whether it has held long enough."""
        if not ok:
            self.since = -1.0
        elif self.since < 0:
            self.since = time
        return ok and time - self.since >= self.seconds - 1e-9


def terminal_reward(rewards: np.ndarray | float, success: bool, failure: str | None,
                    bonus: float, penalty: float) -> np.ndarray | float:
    """``rewards`` plus ``bonus`` at success, minus ``penalty`` at failure."""
    return rewards + (bonus if success else 0.0) - (penalty if failure else 0.0)


def all_clear(gaps: np.ndarray, clear_distance: float) -> bool:
    """Released and backed off: every gap (m) is at least ``clear_distance``."""
    return bool(np.all(np.asarray(gaps) >= clear_distance))
