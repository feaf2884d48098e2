"""The files of a BenchMARL run that outlive its process: checkpoints (which one ``--resume``
reads), curriculum stages (``--marl init_from=RUN``: which run and checkpoint a stage starts
from, and the networks it loads) and a stop (Ctrl-C / SIGTERM: the leg closed at the last whole
checkpoint). Used by :mod:`baselines.marl.benchmarl`; light (torch is imported where a
checkpoint is read).
"""

from __future__ import annotations

import json
import re
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any

from baselines.marl.config import MarlConfig
from baselines.train import legs
from baselines.train.checkpoints import zip_damage
from cobot_envs import atomic


def checkpoint_frames(path: Path) -> int:
    """The env steps of BenchMARL checkpoint ``checkpoint_<frames>.pt``."""
    return int(path.stem.split("_")[-1])


def newest_checkpoint(run: Path, skipped: list[str] | None = None) -> Path | None:
    """The newest whole BenchMARL checkpoint of a run (``None`` when there is none); each
    newer unreadable one is named in one line on stderr and appended to ``skipped``."""
    found = sorted((p for p in run.glob("benchmarl/*/checkpoints/checkpoint_*.pt")
                    if re.fullmatch(r"checkpoint_\d+", p.stem)), key=checkpoint_frames)
    for path in reversed(found):
        why = zip_damage(path, ("data.pkl",))  # torch.save's archive
        if why is None:
            return path
        print(f"--resume: skipping checkpoint {path} (unreadable: {why})", file=sys.stderr)
        if skipped is not None:
            skipped.append(path.name)
    return None



#: The fields a curriculum stage (``--marl init_from=RUN``) shares with its source run: the
#: config's and the env's resolved ones (the networks' shapes and the actions' meaning).
STAGE_FIELDS: tuple[str, ...] = ("task", "algorithm", "hidden", "obs_norm")
STAGE_ENV_FIELDS: tuple[str, ...] = ("n_robots", "k_neighbors", "action_mode")


def stage_source(cfg: MarlConfig) -> dict[str, Any]:
    """The source of a curriculum stage (``cfg.init_from``): its newest checkpoint, frames
    and manifest config; ValueError naming the run and the field when it cannot start
    ``cfg`` (no checkpoint, another task, algorithm, robot count, action mode, network,
    normalisation or observation layout)."""
    from cobot_envs import registry

    run = Path(cfg.init_from)
    try:
        source = json.loads((run / "manifest.json").read_text())["config"]
    except (OSError, ValueError, KeyError) as e:
        raise ValueError(f"--marl init_from={run}: no readable BenchMARL manifest.json ({e})") \
            from None
    checkpoint = newest_checkpoint(run)
    if checkpoint is None:
        raise ValueError(f"--marl init_from={run}: the run holds no readable BenchMARL checkpoint")
    mine = asdict(cfg)
    for key in STAGE_FIELDS:
        if source.get(key) != mine[key]:
            raise ValueError(f"--marl init_from={run}: its {key} is {source.get(key)!r}, this "
                             f"run's {mine[key]!r}; a stage keeps {STAGE_FIELDS}")
    their_task = registry.make_task(source["task"], **source["env_config"])
    our_task = registry.make_task(cfg.task, **cfg.env_config)
    theirs, ours = their_task.config, our_task.config
    for key in STAGE_ENV_FIELDS:
        if getattr(theirs, key) != getattr(ours, key):
            raise ValueError(f"--marl init_from={run}: its env {key} is {getattr(theirs, key)!r}, "
                             f"this run's {getattr(ours, key)!r}; a stage keeps {STAGE_ENV_FIELDS}")
    theirs_b = [b[:2] for b in their_task.layout.blocks]
    ours_b = [b[:2] for b in our_task.layout.blocks]
    if theirs_b != ours_b:  # an opt-in block (e.g. navigation's course_features) differs
        raise ValueError(f"--marl init_from={run}: its observation blocks (name, size) "
                         f"{[b for b in theirs_b if b not in ours_b]} and this run's "
                         f"{[b for b in ours_b if b not in theirs_b]} differ; a stage keeps "
                         "the observation")
    return {"run": str(run), "checkpoint": checkpoint.name, "path": checkpoint,
            "frames": checkpoint_frames(checkpoint), "env_config": source["env_config"]}


def stop_at_checkpoint(run: Path, manifest: dict[str, Any]) -> dict[str, Any]:
    """A run ended by Ctrl-C / SIGTERM: its leg closed ``stopped`` at the last checkpoint it
    wrote (what ``--resume`` continues from; the exported actor and ``progress.csv`` may be a
    batch or a few past it), the manifest saying so."""
    last = legs.read_legs(run)[-1]
    manifest["history"] = legs.finish_leg(run, int(last["to_timesteps"]),
                                          float(last["wall_time_s"]), None, stopped=True)
    manifest["stopped"] = True
    on_disk = run / "manifest.json"
    if on_disk.is_file():  # the last export's counts stay; the legs and the stop are added
        manifest = {**json.loads(on_disk.read_text()), "history": manifest["history"],
                    "stopped": True}
    atomic.write_json(on_disk, manifest, indent=2, default=str)
    return manifest


def previous_init(run: Path) -> Any:
    """The ``init_from`` record of ``run``'s own manifest (None when it has none)."""
    try:
        return json.loads((run / "manifest.json").read_text()).get("init_from")
    except (OSError, ValueError):
        return None


def load_networks(experiment: Any, checkpoint: Path) -> None:
    """The actor and critic of every group from ``checkpoint`` (BenchMARL's ``loss_GROUP``
    state: the networks the collector's policy shares); the optimisers, buffer, collector
    and frame counters stay fresh."""
    import torch

    state = torch.load(checkpoint, map_location="cpu", weights_only=False)
    for group, loss in experiment.losses.items():
        try:
            loss.load_state_dict(state[f"loss_{group}"])
        except (KeyError, RuntimeError) as e:
            raise ValueError(f"--marl init_from: {checkpoint} does not fit group {group!r}'s "
                             f"networks ({str(e).splitlines()[0]})") from None
