"""``cobot replay FILE``: a recorded episode drawn again from the recording alone.

The bag is read back (:func:`baselines.record.ros_read.read_bag`: scene and per-step
poses, goals, caption and camera images) and drawn with the env's own overview
(:class:`cobot_envs.envs.render_view.SceneView`), no simulator involved. Frames are
taken every ``every`` steps and at the last step (:func:`draws`), the rule the live
video of ``cobot record --video`` follows, so a replay with the same ``every``
is the live video again (``tests/baselines/record/test_replay.py``: per-frame pixel
difference 0).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from cobot_envs.envs.render_view import SceneView


def draws(index: int, every: int, last: bool) -> bool:
    """Whether step ``index`` gets a frame: every ``every``-th step from step 0, and the last
    (the rule of the live video and of the replay)."""
    return index % every == 0 or last


def frame_steps(steps: list[int], every: int) -> list[int]:
    """Positions in ``steps`` (step indices, ascending) that get a frame: every ``every``-th
    step from step 0, and the last."""
    if every < 1:
        raise ValueError(f"every must be >= 1 step, got {every}")
    return [k for k, s in enumerate(steps) if draws(s, every, k == len(steps) - 1)]


def video_every(control_hz: int, fps: float, steps: int, max_frames: int | None) -> int:
    """Steps per frame: ``fps`` frames per simulated second, fewer when ``max_frames`` frames
    must cover ``steps`` steps (a time lapse)."""
    every = max(1, int(round(control_hz / fps)))
    if max_frames is not None:
        every = max(every, math.ceil(steps / max_frames))
    return every


def replay_frames(path: str | Path, width: int, height: int, every: int | None = None,
                  fps: float = 10.0, max_frames: int | None = None, until: float | None = None
                  ) -> tuple[list[np.ndarray], dict[str, Any]]:
    """The frames of a recorded episode (up to simulated time ``until`` when given) and a
    summary (task, steps, simulated seconds, steps per frame, each frame's time)."""
    from baselines.record.ros_read import read_bag

    rec = read_bag(path)
    if not rec.states:
        raise ValueError(f"{path}: the bag holds no steps")
    if every is None:
        every = video_every(rec.control_hz, fps, rec.steps[-1], max_frames)
    view = SceneView()
    chosen = frame_steps(rec.steps, every)
    if until is not None:
        chosen = [k for k in chosen if rec.states[k].time <= until + 1e-9] or chosen[:1]
    try:
        frames = [view.draw(rec.spec, rec.states[k], width, height) for k in chosen]
    finally:
        view.close()
    return frames, {"task": rec.spec.task, "steps": rec.steps[-1], "every": every,
                    "simulated_seconds": rec.states[-1].time, "control_hz": rec.control_hz,
                    "times": [rec.states[k].time for k in chosen]}
