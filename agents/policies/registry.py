"""Scripted policy per task: ``make_scripted(task, env)`` and the action mode each expects.

A task defined outside the package adds its expert with :func:`register_scripted`; the
evaluator's rows (:mod:`baselines.evaluate.plan`) take every task's variants from here.
"""

from __future__ import annotations

import importlib
import re
from typing import Any

#: task -> (variant -> "module:callable"); the first variant is the default.
SCRIPTED: dict[str, dict[str, str]] = {
    "navigation": {"default": "agents.policies.navigation:NavigationPolicy"},
    "approach": {"default": "agents.policies.approach:ApproachPolicy"},
    "grasp": {"default": "agents.policies.approach:grasp_policy"},
    "transport": {"centralised": "agents.policies.transport:CentralisedTransportPolicy",
                  "decentralised": "agents.policies.transport:DecentralisedTransportPolicy"},
    "placement": {"default": "agents.policies.placement:PlacementPolicy"},
    "unload": {"default": "agents.policies.unload:UnloadPolicy"},
}

#: The action mode the scripted policies are evaluated in (they support the others too).
SCRIPTED_MODE: dict[str, str] = {"navigation": "wrench", "approach": "wrench", "grasp": "wrench",
                                 "transport": "wrench", "placement": "wrench", "unload": "wrench"}


def register_scripted(task: str, variants: dict[str, str], action_mode: str = "wrench") -> None:
    """Add the scripted policy of ``task``.

    Args:
        task: The registered task's name.
        variants: ``variant -> "module:callable"`` (``callable(env)`` returns an object with
            SB3's ``predict``); the first is the default. One variant: name it ``default``.
        action_mode: The action mode the policy is evaluated in.

    Raises:
        ValueError: On a task that already has one, no variants or a malformed entry.
    """
    if task in SCRIPTED:
        raise ValueError(f"task {task!r} already has a scripted policy: {SCRIPTED[task]}")
    if not variants:
        raise ValueError(f"register_scripted({task!r}) needs at least one variant")
    for name, entry in variants.items():
        if not re.fullmatch(r"[\w.]+:\w+", entry):
            raise ValueError(f"variant {name!r} of {task!r} must be 'module:callable', got {entry!r}")
    SCRIPTED[task] = dict(variants)
    SCRIPTED_MODE[task] = action_mode


def make_scripted(task: str, env: Any, variant: str | None = None) -> Any:
    """The scripted policy of ``task`` for ``env`` (``variant``: e.g. 'decentralised')."""
    if task not in SCRIPTED:
        raise ValueError(f"no scripted policy for task {task!r}; tasks: {list(SCRIPTED)}")
    table = SCRIPTED[task]
    name = variant or next(iter(table))
    if name not in table:
        raise ValueError(f"unknown variant {name!r} for {task!r}; variants: {list(table)}")
    module, attr = table[name].split(":")
    return getattr(importlib.import_module(module), attr)(env)
