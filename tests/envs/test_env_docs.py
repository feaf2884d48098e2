"""The env docstrings' space sections are generated from the code and match the live envs."""

from __future__ import annotations

import re

import pytest

from cobot_envs import registry
from cobot_envs.envs.actions import ACTION_MODE_CLASSES
from cobot_envs.envs.docs import env_docstring

_ROW = re.compile(r"^\| (\d+):(\d+) \| (\w+) \| (\d+) \|", re.MULTILINE)


def section(doc: str, heading: str) -> str:
    """The text under ``heading`` up to the next ``## `` heading."""
    assert doc.count(heading + "\n") == 1, f"{heading!r} must appear once"
    body = doc.split(heading + "\n", 1)[1]
    return body.split("\n## ", 1)[0]


def documented_blocks(doc: str) -> dict[str, tuple[int, int, int]]:
    """``name -> (start, stop, size)`` of the table rows of the Observation Space section."""
    rows = _ROW.findall(section(doc, "## Observation Space"))
    return {name: (int(a), int(b), int(size)) for a, b, name, size in rows}


@pytest.mark.parametrize("task", list(registry.TASKS))
def test_observation_section_is_the_live_layout(task: str) -> None:
    doc = registry.env_class(task).__doc__
    env = registry.parallel_env(task)
    live = {name: (sl.start, sl.stop, sl.stop - sl.start)
            for name, sl in env.observation_slices.items()}
    assert documented_blocks(doc) == live
    size = env.observation_space(env.possible_agents[0]).shape[0]
    assert f"``Box(-1000, 1000, ({size},), float32)``" in section(doc, "## Observation Space")
    assert list(documented_blocks(doc)) == list(env.observation_slices)  # in layout order
    env.close()


@pytest.mark.parametrize("task", list(registry.TASKS))
def test_action_section_names_every_mode_and_the_default(task: str) -> None:
    text = " ".join(section(registry.env_class(task).__doc__, "## Action Space").split())
    for name, cls in ACTION_MODE_CLASSES.items():
        assert f"* ``{name}`` (:class:`~cobot_envs.envs.actions.{cls.__name__}`)" in text
    default = registry.task_class(task).config_class().action_mode
    assert f"(default ``{default}``)" in text


def test_a_layout_change_changes_the_section() -> None:
    """The section follows the layout: a task with one more block documents it, and the
    check above fails against the old layout."""
    from cobot_envs.tasks import layout
    from cobot_envs.tasks.navigation import NavigationTask

    class Wider(NavigationTask):
        """Navigation with one extra block.

        ## Observation Space
        The extra block is a test.

        ## Rewards
        As navigation.
        """

        def observation_layout(self) -> layout.ObsLayout:
            base = super().observation_layout().blocks
            return layout.ObsLayout([*base, ("extra", 2, "a test block")])

    doc = env_docstring(Wider)
    wide = documented_blocks(doc)
    narrow = documented_blocks(registry.env_class("navigation").__doc__)
    assert wide.pop("extra") == (52, 54, 2) and wide == narrow
    obs = section(doc, "## Observation Space")
    assert obs.index("| 51:52 | time_left |") < obs.index("The extra block is a test.")
    assert doc.index("## Action Space") < doc.index("## Observation Space") < doc.index("## Rewards")
