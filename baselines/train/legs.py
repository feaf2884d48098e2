"""The legs of a ``cobot train`` run (``history.json``): what each fresh start or ``--resume`` did.

A leg is ``{"command", "from_timesteps", "to_timesteps", "wall_time_s", "success_rate",
"status"}``. :func:`begin_leg` records a leg as ``running`` before any training,
:func:`checkpoint_leg` moves its ``to_timesteps`` and ``wall_time_s`` to each checkpoint it
writes, :func:`finish_leg` closes it (``finished``, or ``stopped`` by Ctrl-C / SIGTERM). A
run killed outright (SIGKILL, power loss) leaves its leg ``running`` at its last
recorded checkpoint; the next ``--resume`` marks it ``killed`` (at least at the checkpoint
resumed from, which may have been written just before the kill) and opens a leg from the checkpoint
it actually resumes from (lower than the killed leg's end when the newest checkpoint was
unreadable: the steps in between are the work lost). Steps count as the manifest's
``timesteps`` (robot steps for BenchMARL runs). Every write is atomic
(:mod:`cobot_envs.atomic`).
"""

from __future__ import annotations

import contextlib
import json
import signal
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from cobot_envs import atomic

#: File of the legs in a run directory.
HISTORY = "history.json"


def read_legs(run: Path) -> list[dict[str, Any]]:
    """The legs recorded in ``run`` ([] when none)."""
    path = run / HISTORY
    return list(json.loads(path.read_text())) if path.is_file() else []


def _write(run: Path, legs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    atomic.write_json(run / HISTORY, legs, indent=2)
    return legs


def begin_leg(run: Path, command: str, start: int, resume: bool, skipped: list[str] | None = None,
              progress_until: int | None = None) -> list[dict[str, Any]]:
    """Open a ``running`` leg from ``start`` steps. A fresh run starts the history anew; a
    ``resume`` keeps it, a ``running`` leg there (its process was killed) becoming
    ``killed``, deletes the temporaries killed writers left and drops the ``progress.csv``
    rows past ``progress_until`` (its first column's unit; they are trained again).
    ``skipped``: unreadable checkpoints passed over on resume."""
    if resume:
        atomic.remove_temporaries(run)
        if progress_until is not None:
            atomic.trim_csv(run / "progress.csv", progress_until)
    legs = read_legs(run) if resume else []
    for leg in legs:
        if leg.get("status") == "running":
            # killed after writing a checkpoint but before recording it: the file proves it
            leg.update(status="killed", to_timesteps=max(int(leg["to_timesteps"]), int(start)))
    leg: dict[str, Any] = {"command": command, "from_timesteps": int(start),
                           "to_timesteps": int(start), "wall_time_s": 0.0,
                           "success_rate": None, "status": "running"}
    if skipped:
        leg["skipped_checkpoints"] = list(skipped)
    return _write(run, [*legs, leg])


def checkpoint_leg(run: Path, steps: int, wall_time_s: float) -> list[dict[str, Any]]:
    """The running leg has reached a checkpoint at ``steps`` after ``wall_time_s`` seconds."""
    legs = read_legs(run)
    if not legs or legs[-1].get("status") != "running":
        return legs
    legs[-1].update(to_timesteps=int(steps), wall_time_s=float(wall_time_s))
    return _write(run, legs)


def finish_leg(run: Path, steps: int, wall_time_s: float, success_rate: float | None,
               stopped: bool) -> list[dict[str, Any]]:
    """Close the running leg at ``steps`` (``stopped``: ended early by a signal); returns
    every leg of the run."""
    legs = read_legs(run)
    if not legs or legs[-1].get("status") != "running":
        raise RuntimeError(f"{run / HISTORY}: no running leg to finish (begin_leg first)")
    legs[-1].update(to_timesteps=int(steps), wall_time_s=float(wall_time_s),
                    success_rate=success_rate, status="stopped" if stopped else "finished")
    return _write(run, legs)


def wall_before(legs: list[dict[str, Any]]) -> float:
    """Training wall time of the legs before the last one (s): what a resumed run adds to."""
    return float(sum(leg["wall_time_s"] for leg in legs[:-1]))


class Stop:
    """The stop of a :func:`stoppable` block: asked for (``requested``) and taken (``stopped``)."""

    def __init__(self) -> None:
        #: A stop was asked for (the first Ctrl-C / SIGTERM); the next :meth:`check` takes it.
        self.requested = False
        #: The block ended early.
        self.stopped = False

    def check(self) -> None:
        """Take an asked-for stop here (raises ``KeyboardInterrupt``); call it where the
        training loop can end cleanly: between batches, not inside a loss or an env step."""
        if self.requested:
            raise KeyboardInterrupt


@contextlib.contextmanager
def stoppable() -> Iterator[Stop]:
    """Within the block, Ctrl-C and SIGTERM (in the main thread) end the block early instead
    of the process: the first one asks for the stop, which the training loop takes at its next
    :meth:`Stop.check` (a safe point: an exception raised inside a library's loss or env step
    can leave it half-way, or be turned into another error on its way out); a second one stops
    at once. ``.stopped`` says the block was stopped, and the caller saves what was learned."""
    stop = Stop()

    def interrupt(signum: int, frame: Any) -> None:
        if stop.requested:
            raise KeyboardInterrupt
        stop.requested = True

    previous: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM, signal.SIGINT):
            previous[sig] = signal.signal(sig, interrupt)
    try:
        yield stop
    except KeyboardInterrupt:
        stop.stopped = True
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
