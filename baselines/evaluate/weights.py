"""``cobot evaluate --weights PATH``: score your own weights like the shipped ones.

``PATH`` is a ``.safetensors`` file with its ``.json`` manifest beside it (what
:func:`agents.policies.learned.export_sb3` writes), or a ``cobot train`` run
directory (its ``policy.safetensors``). The manifest says which task and how many
robots the policy was trained for; the rows of that task with that many robots are
scored (``navigation`` with 1 robot: the ``navigation-1`` row), with the learned
cell's env taking the weights' interface fields exactly as for shipped weights
(:func:`baselines.evaluate.plan.learned_entry`), on the same seeds, next to the scripted
and random policies. Weights for a robot count no row uses get a row of their own,
``<task>-<n>``, in the task's default config with that many robots.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

Row = tuple[str, str, dict[str, Any], "str | None"]


def resolve_weights(path: str | Path) -> Path:
    """The ``.safetensors`` file ``path`` names (a file, or a run directory's policy).

    Raises:
        ValueError: nothing usable there (the message names ``--weights``).
    """
    p = Path(path)
    if p.is_dir():
        p = p / "policy.safetensors"
        if not p.is_file():
            raise ValueError(f"--weights {path}: the directory holds no policy.safetensors "
                             f"(is it a finished `cobot train` run?)")
    if p.suffix != ".safetensors" or not p.is_file():
        raise ValueError(f"--weights {path}: expected a .safetensors file or a `cobot train` run "
                         f"directory")
    if not p.with_suffix(".json").is_file():
        raise ValueError(f"--weights {path}: its manifest {p.with_suffix('.json').name} is missing")
    return p


def manifest_of(weights: Path) -> dict[str, Any]:
    """The JSON manifest beside ``weights`` (``ValueError`` naming it when unreadable)."""
    try:
        manifest: dict[str, Any] = json.loads(weights.with_suffix(".json").read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"--weights {weights}: manifest unreadable ({exc})") from None
    if not isinstance(manifest, dict) or "task" not in manifest:
        raise ValueError(f"--weights {weights}: the manifest names no task")
    return manifest


def rows_for_weights(weights: Path, rows: list[Row], all_rows: list[Row]) -> list[Row]:
    """The evaluation rows ``weights`` is scored on.

    Args:
        weights: The resolved ``.safetensors`` path.
        rows: Rows the user selected (``--tasks``; all rows when none was given).
        all_rows: Every row of the table (:func:`baselines.evaluate.plan.eval_rows`).
    """
    from cobot_envs import registry

    manifest = manifest_of(weights)
    task = str(manifest["task"])
    if task not in registry.TASKS:
        raise ValueError(f"--weights {weights}: task {task!r} is not registered")
    n = int(manifest.get("config", {}).get("env_config", {}).get("n_robots", 1))

    def robots(row: Row) -> int:
        return int(registry.make_task(row[1], **row[2]).config.n_robots)

    chosen = [r for r in rows if r[1] == task and robots(r) == n]
    if chosen:
        return chosen
    if any(r[1] == task and robots(r) == n for r in all_rows):
        raise ValueError(f"--weights {weights}: a {task} policy for {n} robot(s); --tasks "
                         f"selects no such row")
    return [(f"{task}-{n}", task, {"n_robots": n}, None)]
