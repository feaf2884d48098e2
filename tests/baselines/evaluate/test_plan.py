"""The plan of ``cobot evaluate`` comes from the registry: the built-in rows are pinned to the
values ``baselines/evaluate/plan.py`` hard-coded before they moved into the task specs."""

from __future__ import annotations

import dataclasses

import pytest

from baselines.evaluate import plan
from cobot_envs import registry

#: The built-in rows: (row, task, env config, scripted variant).
ROWS = [("navigation-1", "navigation", {"n_robots": 1}, None),
        ("navigation", "navigation", {"n_robots": 4}, None),
        ("approach", "approach", {}, None),
        ("grasp", "grasp", {}, None),
        ("transport-centralised", "transport", {"n_robots": 2}, "centralised"),
        ("transport-decentralised", "transport", {"n_robots": 2}, "decentralised"),
        ("placement", "placement", {}, None),
        ("unload", "unload", {"n_robots": 4, "n_loads": 3}, None)]

#: Scripted success targets per row.
SCRIPTED = {"navigation-1": 0.95, "navigation": 0.95, "approach": 0.95, "grasp": 0.95,
            "transport-centralised": 0.95, "transport-decentralised": 0.95, "placement": 0.95,
            "unload": 0.90}

#: Learned (success target, largest share of episodes with a robot collision) per row.
LEARNED = {"navigation-1": (0.95, None), "navigation": (0.80, 0.05), "approach": (0.80, None),
           "grasp": (None, None), "transport-centralised": (None, None),
           "transport-decentralised": (None, None), "placement": (None, None),
           "unload": (None, None)}

#: Default-size and ``--quick`` episodes per row (scripted = learned; random at most 20).
FULL = {"navigation-1": 50, "navigation": 50, "approach": 50, "grasp": 50,
        "transport-centralised": 50, "transport-decentralised": 50, "placement": 50, "unload": 20}
QUICK = {"navigation-1": 3, "navigation": 3, "approach": 3, "grasp": 3,
         "transport-centralised": 3, "transport-decentralised": 3, "placement": 3, "unload": 1}

#: Scheduling cost hints (s per scripted episode).
COST = {"unload": 18.0, "transport-decentralised": 5.0, "transport-centralised": 3.5,
        "placement": 1.6, "approach": 1.5, "navigation": 1.3, "grasp": 0.6, "navigation-1": 0.2}

#: The env config fields a learned policy brings from its manifest (every built-in task).
INTERFACE = ("action_mode", "control_hz", "physics_hz", "tracker_hz", "setpoint_position_scale",
             "setpoint_angle_scale", "velocity_scale", "rate_scale", "k_neighbors")


def builtin_rows() -> list[plan.Row]:
    """The rows of the built-in tasks (a test module may have registered more)."""
    names = {r[0] for r in ROWS}
    return [r for r in plan.eval_rows() if r[0] in names]


def test_the_builtin_rows_are_unchanged() -> None:
    rows = builtin_rows()
    assert rows == ROWS
    assert {r[0]: plan.targets(r[0], "scripted") for r in rows} == {
        k: (v, None) for k, v in SCRIPTED.items()}
    assert {r[0]: plan.targets(r[0], "learned") for r in rows} == LEARNED
    assert all(plan.targets(r[0], "random") == (None, None) for r in rows)
    assert plan.episodes_per_row(rows, quick=False, episodes=None) == {
        k: {"scripted": n, "learned": n, "random": min(n, 20)} for k, n in FULL.items()}
    assert plan.episodes_per_row(rows, quick=True, episodes=None) == {
        k: dict.fromkeys(plan.POLICIES, n) for k, n in QUICK.items()}
    assert {r[0]: plan.declaration(r[0]).cost_hint for r in rows} == COST
    assert {r[1]: registry.TASKS[r[1]].interface for r in rows} == {
        r[1]: INTERFACE + (("course_features", "course_horizon") if r[1] == "navigation" else ())
        for r in rows}  # navigation's opt-in observation block is a policy input


def test_a_row_name_that_is_no_row_gets_the_defaults() -> None:
    assert plan.targets("docking", "scripted") == (None, None)
    assert plan.declaration("docking") == registry.EvalRow()


def test_rows_must_name_a_scripted_variant_and_be_unique(monkeypatch) -> None:
    spec = registry.TASKS["transport"]
    monkeypatch.setitem(registry.TASKS, "transport", dataclasses.replace(
        spec, eval_rows=(registry.EvalRow(variant="sideways"),)))
    with pytest.raises(ValueError, match=r"task 'transport': eval_rows\[0\]\.variant='sideways' "
                                         r"is no scripted variant of it; variants: \['centralised'"):
        plan.eval_rows()
    # suffix and variant compose: <task><suffix>-<variant>
    monkeypatch.setitem(registry.TASKS, "transport", dataclasses.replace(spec, eval_rows=(
        registry.EvalRow(variant="centralised"), registry.EvalRow("-centralised", variant="decentralised"),
        registry.EvalRow(variant="decentralised"))))
    assert [r[0] for r in plan.eval_rows() if r[1] == "transport"] == [
        "transport-centralised", "transport-centralised-decentralised", "transport-decentralised"]
    monkeypatch.setitem(registry.TASKS, "transport", dataclasses.replace(spec, eval_rows=(
        registry.EvalRow(), registry.EvalRow(variant="decentralised"))))
    with pytest.raises(ValueError, match="'transport-decentralised' is declared twice"):
        plan.eval_rows()
