"""The env classes' Gymnasium-style docstrings, with their space sections generated.

A task's docstring is written by hand except for what the code already states: its
``## Action Space`` section starts with the action modes of
:data:`~cobot_envs.envs.actions.ACTION_MODE_CLASSES` and its ``## Observation Space``
section with the table of the task's :class:`~cobot_envs.tasks.layout.ObsLayout`
(:meth:`ObsLayout.table`) for the default config. :func:`env_docstring` builds that text
once per task, when :func:`cobot_envs.registry.env_class` makes the task's env class (the
task module is imported then anyway), so ``help(cobot_envs.navigation_v0.raw_env)`` shows
sections that cannot drift from the code. A task docstring may leave a section out (it
is added in Gymnasium's order) or follow its heading with prose of its own (kept after
the generated part).
"""

from __future__ import annotations

import inspect
import textwrap

from cobot_envs.envs.actions import ACTION_MODE_CLASSES
from cobot_envs.envs.parallel import OBS_BOUND
from cobot_envs.tasks.base import Task

#: The sections of an env docstring, in Gymnasium's order.
SECTIONS: tuple[str, ...] = ("## Action Space", "## Observation Space", "## Rewards",
                             "## Starting State", "## Episode End", "## Arguments")
ACTION_HEADING, OBSERVATION_HEADING = SECTIONS[0], SECTIONS[1]
#: Line width of the generated prose.
WIDTH = 92


def action_section(task: Task) -> list[str]:
    """The generated lines of ``## Action Space``: the box and one line per action mode."""
    lines = _wrap(f"``Box(-1, 1, (6,), float32)`` per robot, clipped to the box; ``action_mode`` "
                  f"(default ``{task.config.action_mode}``) sets its meaning "
                  "(:mod:`cobot_envs.envs.actions`):") + [""]
    for name, cls in ACTION_MODE_CLASSES.items():
        summary = (inspect.getdoc(cls) or "").partition("\n")[0]  # "``name``: what it does."
        summary = summary.removeprefix(f"``{name}``: ")
        lines += _wrap(f"* ``{name}`` (:class:`~cobot_envs.envs.actions.{cls.__name__}`): "
                       f"{summary}", indent="  ")
    return lines


def observation_section(task: Task) -> list[str]:
    """The generated lines of ``## Observation Space``: the box and the layout's table."""
    return _wrap(f"``Box(-{OBS_BOUND:g}, {OBS_BOUND:g}, ({task.layout.size},), float32)`` per "
                 "robot, entries clipped (with ``camera`` set: ``Dict(vector=<this box>, "
                 "<image keys>)``). The blocks of ``observation_layout()`` for the default "
                 f"config, ``n_robots={task.config.n_robots}``: ``neighbors`` holds "
                 f"``k = min(k_neighbors, n_robots - 1)`` robots (here {task.k}), so the "
                 "slices after it move with ``n_robots`` (``env.observation_slices`` has a "
                 "built env's):") + ["", *task.layout.table().splitlines()]


def _wrap(text: str, indent: str = "") -> list[str]:
    return textwrap.wrap(text, WIDTH, subsequent_indent=indent, break_on_hyphens=False)


def _insert(lines: list[str], heading: str, generated: list[str]) -> list[str]:
    """``lines`` with ``generated`` right under ``heading`` (the heading added in
    :data:`SECTIONS` order when the docstring has none)."""
    if heading in lines:
        at = lines.index(heading) + 1
        rest = lines[at:]
        gap = [""] if rest and rest[0].strip() else []
        return lines[:at] + generated + gap + rest
    later = SECTIONS[SECTIONS.index(heading) + 1:]
    at = next((i for i, line in enumerate(lines) if line in later), len(lines))
    block = [heading, *generated, ""]
    if at == len(lines) and lines and lines[-1].strip():
        block = ["", *block]
    return lines[:at] + block + lines[at:]


def env_docstring(task_class: type[Task]) -> str:
    """The docstring of ``task_class``'s env class: its own docstring with the
    generated ``## Action Space`` and ``## Observation Space`` parts (default config)."""
    task = task_class()
    lines = inspect.cleandoc(task_class.__doc__ or task_class.__name__).splitlines()
    lines = _insert(lines, ACTION_HEADING, action_section(task))
    lines = _insert(lines, OBSERVATION_HEADING, observation_section(task))
    return "\n".join(lines).rstrip() + "\n"
