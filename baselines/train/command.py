"""The ``cobot train`` sub-command: options -> a typed config -> a run.

The options are generated from the config dataclasses (:mod:`baselines.common.options`):
:class:`baselines.train.config.TrainConfig` (``--backend sb3`` and ``rllib``) and
:class:`baselines.marl.config.MarlConfig` (``--backend benchmarl``), so each option's name,
default, choices and help are written once, on its field. An option both configs have is
one option; where their defaults differ ``--help`` shows both and each backend keeps its
own. ``--timesteps`` and ``--checkpoint-every`` count robot steps for every backend
(BenchMARL's env steps are those divided by the robot count). Only the task's config
(``--n-robots``, ``--action-mode``, ``--env``) and ``--resume`` are not config fields.

Every count is checked as it is parsed (``--n-envs 0`` stops at once with one line);
``--help`` shows every default. A first run and its figures: docs/learning.md.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import fields
from typing import Any

from baselines.common.args import field_values, positive_int
from baselines.common.extras import require
from baselines.common.options import add_options, config_kwargs, default_of
from baselines.marl.config import MarlConfig
from baselines.train.config import BACKENDS, TrainConfig, task_env_config

#: ``--backend`` -> the config class of its runs (in ``--help`` order).
BACKEND_CONFIGS: dict[str, type] = {**dict.fromkeys(BACKENDS, TrainConfig), "benchmarl": MarlConfig}
#: The configs the options come from, labelled as ``--help`` names them.
CONFIGS: dict[str, type] = {"sb3, rllib": TrainConfig, "benchmarl": MarlConfig}


def env_config_from_args(args: argparse.Namespace) -> dict[str, Any]:
    """The task config of the run: the task's single-robot defaults, then ``--n-robots``,
    ``--action-mode`` and ``--env`` (checked now: a bad field raises ``ValueError`` naming it)."""
    from cobot_envs import registry

    overrides: dict[str, Any] = {}
    if args.n_robots is not None:
        overrides["n_robots"] = args.n_robots
    if args.action_mode is not None:
        overrides["action_mode"] = args.action_mode
    overrides.update(field_values(args.env))
    env_config = task_env_config(args.task, overrides)
    registry.make_task(args.task, **env_config)  # env config errors now, before any work
    return env_config


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    """``--backend sb3`` / ``rllib``: the run's typed config (validated: a bad value raises
    ``ValueError`` naming it)."""
    return TrainConfig(task=args.task, env_config=env_config_from_args(args),
                       **config_kwargs(args, TrainConfig))


def marl_config_from_args(args: argparse.Namespace) -> MarlConfig:
    """``--backend benchmarl``: the run's :class:`baselines.marl.config.MarlConfig`, its step
    budgets converted from robot steps (a count that does not divide raises ``ValueError``)."""
    env_config = env_config_from_args(args)
    robots = int(env_config.get("n_robots", 1))
    return MarlConfig(task=args.task, env_config=env_config,
                      **config_kwargs(args, MarlConfig, robots=robots))


def run(args: argparse.Namespace) -> int:
    """Entry of ``cobot train``."""
    if args.backend == "benchmarl":
        marl = marl_config_from_args(args)  # a bad value stops before the heavy imports
        require("cobot train --backend benchmarl", "benchmarl", "torchrl", "torch")
        from baselines.marl.benchmarl import train_benchmarl

        manifest = train_benchmarl(marl, resume=args.resume, argv=getattr(args, "argv", None))
        print(json.dumps({k: manifest[k] for k in manifest if k not in ("config", "platform")},
                         indent=2, default=str))
        return 0
    cfg = config_from_args(args)
    if cfg.backend == "rllib":
        require("cobot train --backend rllib", "ray", "torch")
        from baselines.train.rllib import train_rllib

        manifest = train_rllib(cfg)
    elif cfg.policy_arch == "phase_experts":
        from baselines.train.phase_experts import train_phase_experts

        manifest = train_phase_experts(cfg, argv=getattr(args, "argv", None))
    else:
        from baselines.train.sb3 import train_sb3

        manifest = train_sb3(cfg, resume=args.resume, argv=getattr(args, "argv", None))
    print(json.dumps({k: manifest[k] for k in manifest if k != "config"}, indent=2, default=str))
    return 0


def add_arguments(p: argparse.ArgumentParser) -> None:
    """``cobot train``'s arguments: the task, ``--backend``, the task config options,
    ``--resume`` and one option per config field (:data:`CONFIGS`)."""
    from cobot_envs import registry
    from cobot_envs.tasks.base import ACTION_MODES

    backend = {f.name: f for f in fields(TrainConfig)}["backend"]
    p.add_argument("task", choices=list(registry.TASKS))
    p.add_argument("--backend", choices=list(BACKEND_CONFIGS), default=default_of(backend),
                   help=backend.metadata["help"])
    p.add_argument("--n-robots", type=positive_int, default=None,
                   help="robots per env (default: the task's single-robot config)")
    p.add_argument("--action-mode", default=None, choices=list(ACTION_MODES),
                   help="action interface (default: the task's)")
    p.add_argument("--env", action="append", metavar="FIELD=VALUE", help="task config override")
    p.add_argument("--resume", action="store_true", help="continue from the newest checkpoint")
    add_options(p, CONFIGS, skip=("backend",))


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``cobot train``."""
    p = sub.add_parser("train", help="train a learned policy (SB3 PPO/SAC, RLlib PPO or "
                                     "BenchMARL MAPPO/IPPO/MASAC)", description=__doc__)
    add_arguments(p)
    p.set_defaults(func=run)
