"""A Lagrangian on one of the task's cost signals (``--marl cost=KEY``), for MAPPO and IPPO.

Constrained RL in the form of PPO-Lagrangian (Ray, Achiam and Amodei 2019, "Benchmarking
Safe Exploration in Deep Reinforcement Learning"): the robots maximise the task's reward
subject to a bound on the mean of a cost, a per-robot cost column of the task's numeric info
(:mod:`cobot_envs.envs.info_schema`; every task has ``cost``, the sum of the safety columns of
:class:`cobot_envs.tasks.safety.SafetyColumns`: 1 on a contact onset, 1 on each step closer
than ``safe_separation`` to another robot, 1 on each step nearer than ``wall_clearance`` to a
wall). Each collected batch
is trained on ``reward - multiplier * cost`` (the batch's rewards are rewritten before the
advantages are computed), and the multiplier then follows the batch's mean cost per robot
step, ``rate``, against the bound ``limit``:

    multiplier <- clip(multiplier * exp(step * clip((rate - limit) / limit, -1, 1)),
                       MIN_MULTIPLIER, max_multiplier)

a dual ascent in log space: a batch twice over the bound or more raises the multiplier by
``exp(step)``, one with no cost lowers it by as much, one at the bound leaves it. A fixed
weight has two optima in 4-robot navigation (collide and arrive, or keep apart and never
arrive; ``docs/rl_results.md``); the multiplier falls when the constraint is slack and rises
when it is broken, so neither is a resting point. Until ``start`` frames the batches are
trained on the task's reward alone and the multiplier stays put (a curriculum: the robots
learn to arrive first).

``RUN/lagrangian.csv`` holds one row per batch (env steps, the batch's cost rate, the
multiplier it was trained with and the one that follows); ``--resume`` continues from the row
of the checkpoint it resumes (later rows are dropped, as ``progress.csv``'s are).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

from cobot_envs import atomic

#: Columns of ``RUN/lagrangian.csv``.
COLUMNS: tuple[str, ...] = ("env_steps", "cost_rate", "multiplier", "next_multiplier")
#: The multiplier never falls below this (a multiplicative update cannot leave 0).
MIN_MULTIPLIER = 1e-3
FILE = "lagrangian.csv"


@dataclass
class Lagrangian:
    """The multiplier of one cost and its update (the module docstring).

    Attributes:
        key: The per-robot numeric info key of the cost (a safety column).
        limit: Bound on the batch's mean cost per robot step (> 0).
        multiplier: The multiplier the next batch is trained with.
        step: Log-space step of the update (``exp(step)`` at most per batch).
        start: Env steps (frames) before which the cost is not applied.
        max_multiplier: Upper bound of the multiplier.
    """

    key: str
    limit: float
    multiplier: float
    step: float
    start: int = 0
    max_multiplier: float = 100.0

    def __post_init__(self) -> None:
        if not self.limit > 0:
            raise ValueError(f"Lagrangian.limit (--marl cost_limit) must be > 0, got {self.limit}")
        if not MIN_MULTIPLIER <= self.multiplier <= self.max_multiplier:
            raise ValueError(f"Lagrangian.multiplier (--marl cost_multiplier) must be in "
                             f"[{MIN_MULTIPLIER}, {self.max_multiplier}] (cost_max), "
                             f"got {self.multiplier}")
        if not 0 < self.step <= 1:
            raise ValueError(f"Lagrangian.step (--marl cost_step) must be in (0, 1], got {self.step}")
        if self.start < 0:
            raise ValueError(f"Lagrangian.start (--marl cost_start) must be >= 0, got {self.start}")

    def next_multiplier(self, rate: float) -> float:
        """The multiplier after a batch whose mean cost per robot step is ``rate``."""
        if not math.isfinite(rate) or rate < 0:
            raise ValueError(f"Lagrangian: the batch's {self.key} rate must be finite and >= 0, "
                             f"got {rate}")
        error = min(1.0, max(-1.0, (rate - self.limit) / self.limit))
        return min(self.max_multiplier, max(MIN_MULTIPLIER, self.multiplier * math.exp(self.step * error)))

    def active(self, frames: int) -> bool:
        """Whether the batch that ends at ``frames`` env steps is trained with the cost."""
        return frames > self.start

    def row(self, frames: int, rate: float) -> dict[str, float | int]:
        """Take one batch: the row of :data:`COLUMNS` it logs; the multiplier moves on (not
        before ``start``)."""
        used = self.multiplier
        if self.active(frames):
            self.multiplier = self.next_multiplier(rate)
        return {"env_steps": int(frames), "cost_rate": rate, "multiplier": used,
                "next_multiplier": self.multiplier}

    # ------------------------------------------------------------------ the run's file
    def append(self, run: Path, row: dict[str, float | int]) -> None:
        """Add ``row`` to ``RUN/lagrangian.csv`` (atomically; the header first)."""
        atomic.append_csv_row(Path(run) / FILE, [_cell(row[k]) for k in COLUMNS], header=COLUMNS)

    def restore(self, run: Path, frames: int) -> None:
        """Resume at ``frames`` env steps: the multiplier of the last row at or before it;
        later rows are dropped. A run without the file keeps its initial multiplier."""
        path = Path(run) / FILE
        if not path.is_file():
            return
        with path.open(newline="") as fh:
            rows = [r for r in csv.DictReader(fh) if int(float(r["env_steps"])) <= frames]
        if rows:
            self.multiplier = float(rows[-1]["next_multiplier"])
        atomic.trim_csv(path, frames)


def _cell(value: float) -> str:
    """Env steps as an integer; rates and multipliers in full (a resumed run goes on from
    the exact multiplier)."""
    return str(int(value)) if isinstance(value, int) else repr(float(value))
