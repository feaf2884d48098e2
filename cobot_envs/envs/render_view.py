"""What an env's ``rgb_array`` frame shows: the robots, labelled, with their goals and targets.

:func:`render_frame` reads the task's goals and targets and hands them to
:func:`cobot_envs.world.render.render_scene`, whose camera follows the robots and
which draws the markers as pixels (no bodies: drawing never changes a rollout):

* robot goals (``task.goal_position``, one row per robot: navigation): a ring in the
  robot's label colour;
* load targets (``task.target_position``: transport, placement; every job's ``slot``:
  unload): a gold square;
* a task with loads but no target of its own (approach, grasp): the load itself is
  the target, boxed in gold.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cobot_envs.tasks.base import Frame, Task, TaskConfig
from cobot_envs.world import render as rd


def scene_markers(task: Task, frame: Frame) -> list[rd.Marker]:
    """The goals and targets of ``task`` at ``frame`` (see the module doc)."""
    markers: list[rd.Marker] = []
    goals = getattr(task, "goal_position", None)
    if goals is not None:
        for i, p in enumerate(np.asarray(goals, dtype=float).reshape(-1, 3)):
            markers.append(rd.Marker(tuple(p), rd.PALETTE[i % len(rd.PALETTE)], "ring"))
    targets: list[Any] = []
    if getattr(task, "target_position", None) is not None:
        targets.append(task.target_position)  # type: ignore[attr-defined]
    targets += [job.slot for job in getattr(task, "jobs", ())]
    if not targets and goals is None:  # approach, grasp: the load is the target
        targets = [s.position for s in frame.loads]
    markers += [rd.Marker(tuple(np.asarray(p, dtype=float)), rd.TARGET_COLOUR, "square", 0.25)
                for p in targets]
    return markers


def render_frame(task: Task, frame: Frame | None, client: int, config: TaskConfig) -> np.ndarray:
    """The env's ``rgb_array`` frame ((H, W, 3) uint8, ``config.render_width`` x
    ``render_height``): the camera frames the robots' bounding box from inside the module
    that holds them (both when they straddle the hatch), looking from them
    towards their goals and targets along the station's axis."""
    st = task.station.config
    m = 0.15  # the camera keeps this far from the walls
    x_lo, x_hi = m, st.length - m
    robots = (np.empty((0, 3)) if frame is None
              else np.asarray(frame.robots.position, dtype=float))
    if len(robots) and (robots[:, 0] > st.hatch_x).all():
        x_lo = st.hatch_x + m  # every robot in the logistics module: the camera too
    elif len(robots) and (robots[:, 0] < st.hatch_x).all():
        x_hi = st.hatch_x - m  # every robot in the station module: the camera too
    box = ((x_lo, -st.half_width + m, -st.half_width + m),
           (x_hi, st.half_width - m, st.half_width - m))
    if frame is None:
        return rd.render_scene(client, config.render_width, config.render_height, robots, box=box)
    markers = scene_markers(task, frame)
    ahead = 1
    if markers:  # look from the robots towards their goals and targets
        ahead = 1 if np.mean([mk.position[0] for mk in markers]) >= robots[:, 0].mean() else -1
    return rd.render_scene(client, config.render_width, config.render_height, robots, markers,
                           box=box, direction=ahead)
