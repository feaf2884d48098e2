"""Scripted policy per task: ``make_scripted(task, env)`` and the action mode each expects."""

from __future__ import annotations

import importlib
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
