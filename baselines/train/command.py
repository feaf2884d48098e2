"""The ``cobot train`` sub-command: options -> :class:`baselines.train.sb3.TrainConfig` -> a run.

A quick first run: imitation of the scripted grasp, then two DAgger rounds (256 s of
CPU, one core), scored next to the random policy on the evaluation seeds::

    cobot train grasp --timesteps 0 --n-envs 1 --bc-episodes 30 --dagger-iterations 2 \
        --bc-epochs 20 --bc-weighting precision --eval-episodes 20 --out runs/first
    cobot evaluate --weights runs/first --tasks grasp --policy learned random --no-videos

Every count is checked as it is parsed (``--n-envs 0`` stops at once with one line);
``--help`` shows every default.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import fields
from typing import Any

from baselines.common.args import cli_value, field_values, non_negative_int, positive_int, seed_int
from baselines.common.extras import require
from baselines.train.sb3 import TrainConfig


def _override(base: dict[str, Any], items: list[str], flag: str) -> dict[str, Any]:
    """``base`` with ``KEY=VALUE`` items applied; ``a.b=v`` sets a nested key
    (e.g. ``policy_kwargs.log_std_init=-2``). Unknown top-level keys raise."""
    out = json.loads(json.dumps(base))
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--{flag} {item!r}: expected KEY=VALUE")
        path = key.split(".")
        if path[0] not in out:
            raise ValueError(f"--{flag} {key!r}: unknown key; known keys: {sorted(out)}")
        node = out
        for part in path[:-1]:
            node = node.setdefault(part, {})
        node[path[-1]] = cli_value(value)
    return out


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    """The run's typed config (validated: a bad value raises ``ValueError`` naming it)."""
    env_config: dict[str, Any] = {}
    if args.n_robots is not None:
        env_config["n_robots"] = args.n_robots
    if args.action_mode is not None:
        env_config["action_mode"] = args.action_mode
    env_config.update(field_values(args.env))
    extra: dict[str, Any] = {}
    for flag in ("ppo", "sac"):
        items = getattr(args, flag, None) or []
        if items:
            defaults = {f.name: f for f in fields(TrainConfig)}[flag].default_factory()  # type: ignore[misc]
            extra[flag] = _override(defaults, items, flag)
    cfg = TrainConfig(task=args.task, algo=args.algo, backend=args.backend,
                      timesteps=args.timesteps, iterations=args.iterations, n_envs=args.n_envs,
                      seed=args.seed, out=args.out or "", checkpoint_every=args.checkpoint_every,
                      env_config=env_config, num_env_runners=args.num_env_runners,
                      address=args.address, eval_episodes=args.eval_episodes,
                      init_from=args.init_from or "", central_critic=args.central_critic,
                      bc_episodes=args.bc_episodes, bc_epochs=args.bc_epochs,
                      dagger_iterations=args.dagger_iterations, bc_variant=args.bc_variant,
                      bc_weighting=args.bc_weighting, critic_warmup=args.critic_warmup,
                      freeze_obs_norm=args.freeze_obs_norm, bc_noise=args.bc_noise,
                      policy_arch=args.policy_arch, **extra)
    from cobot_envs import registry

    registry.make_task(cfg.task, **cfg.env_config)  # env config errors now, before any work
    return cfg


def marl_config_from_args(args: argparse.Namespace) -> Any:
    """``--backend benchmarl``: the run's :class:`baselines.marl.benchmarl.MarlConfig`."""
    from baselines.marl.benchmarl import MarlConfig

    env_config = config_from_args(argparse.Namespace(**{**vars(args), "backend": "sb3",
                                                        "algo": "ppo"})).env_config
    extra = _override(marl_defaults(), args.marl or [], "marl")
    return MarlConfig(task=args.task, algorithm=args.algorithm, env_config=env_config,
                      frames=args.timesteps, n_envs=args.n_envs, seed=args.seed,
                      out=args.out or "", checkpoint_every=args.checkpoint_every,
                      eval_episodes=args.eval_episodes, **extra)


#: The MarlConfig fields that ``--marl KEY=VALUE`` may set (their defaults are MarlConfig's).
MARL_TUNABLE: tuple[str, ...] = ("frames_per_batch", "minibatch_size", "minibatch_iters", "lr",
                                 "gamma", "hidden")


def marl_defaults() -> dict[str, Any]:
    """MarlConfig's own defaults of :data:`MARL_TUNABLE` (one copy of each value)."""
    from dataclasses import MISSING

    from baselines.marl.benchmarl import MarlConfig

    return {f.name: f.default if f.default is not MISSING else f.default_factory()  # type: ignore[misc]
            for f in fields(MarlConfig) if f.name in MARL_TUNABLE}


def run(args: argparse.Namespace) -> int:
    """Entry of ``cobot train``."""
    if args.backend == "benchmarl":
        require("cobot train --backend benchmarl", "benchmarl", "torchrl", "torch")
        from baselines.marl.benchmarl import train_benchmarl

        manifest = train_benchmarl(marl_config_from_args(args), resume=args.resume,
                                   argv=getattr(args, "argv", None))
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


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``cobot train``."""
    from baselines.train.imitation import WEIGHTINGS
    from cobot_envs import registry
    from cobot_envs.tasks.base import ACTION_MODES

    p = sub.add_parser("train", help="train a learned policy (SB3 PPO/SAC or RLlib PPO)",
                       description=__doc__)
    p.add_argument("task", choices=list(registry.TASKS))
    p.add_argument("--algo", choices=["ppo", "sac"], default="ppo", help="algorithm")
    p.add_argument("--backend", choices=["sb3", "rllib", "benchmarl"], default="sb3",
                   help="library (benchmarl: multi-robot MAPPO/IPPO/MASAC, the marl extra)")
    p.add_argument("--algorithm", choices=["mappo", "ippo", "masac"], default="mappo",
                   help="--backend benchmarl: MAPPO (centralised critic on state()), IPPO, MASAC")
    p.add_argument("--marl", action="append", metavar="KEY=VALUE",
                   help="--backend benchmarl override: frames_per_batch, minibatch_size, "
                        "minibatch_iters, lr, gamma, hidden")
    p.add_argument("--timesteps", type=non_negative_int, default=200_000,
                   help="env steps (summed over robots); 0 with --bc-episodes: imitation only")
    p.add_argument("--iterations", type=positive_int, default=10, help="RLlib training iterations")
    p.add_argument("--n-envs", type=positive_int, default=8, help="parallel env copies")
    p.add_argument("--n-robots", type=positive_int, default=None,
                   help="robots per env (default: the task's single-robot config)")
    p.add_argument("--action-mode", default=None, choices=list(ACTION_MODES),
                   help="action interface (default: the task's)")
    p.add_argument("--env", action="append", metavar="FIELD=VALUE", help="task config override")
    p.add_argument("--seed", type=seed_int, default=0, help="seed of policy and envs")
    p.add_argument("--out", default=None, help="run directory (default runs/TASK_ALGO_sSEED)")
    p.add_argument("--checkpoint-every", type=positive_int, default=50_000,
                   help="steps between checkpoints")
    p.add_argument("--eval-episodes", type=positive_int, default=50,
                   help="episodes of the final success-rate evaluation")
    p.add_argument("--resume", action="store_true", help="continue from the newest checkpoint")
    p.add_argument("--ppo", action="append", metavar="KEY=VALUE",
                   help="PPO hyper-parameter override, e.g. learning_rate=1e-4 or "
                        "policy_kwargs.log_std_init=-2 (saved in config.json)")
    p.add_argument("--sac", action="append", metavar="KEY=VALUE", help="SAC override")
    p.add_argument("--bc-episodes", type=non_negative_int, default=0, metavar="N",
                   help="start the actor by behaviour cloning of the scripted baseline "
                        "(N episodes of the training config)")
    p.add_argument("--bc-epochs", type=positive_int, default=30, help="epochs of each fit")
    p.add_argument("--bc-variant", default="", help="scripted variant to imitate")
    p.add_argument("--bc-weighting", choices=list(WEIGHTINGS), default="uniform",
                   help="imitation loss weighting (precision: small corrective actions "
                        "near goals weigh more)")
    p.add_argument("--bc-noise", type=float, default=0.0, metavar="SIGMA",
                   help="disturb the flown scripted demonstrations (labels stay clean) by a "
                        "correlated noise of this std (0-1); 0 = off")
    p.add_argument("--policy-arch", choices=["mlp", "phase_experts"], default="mlp",
                   help="phase_experts: one MLP per observed phase (imitation + DAgger only, "
                        "phased tasks such as unload)")
    p.add_argument("--dagger-iterations", type=non_negative_int, default=0, metavar="K",
                   help="DAgger rounds after the cloning (learner flies, scripted labels)")
    p.add_argument("--critic-warmup", type=non_negative_int, default=0, metavar="STEPS",
                   help="PPO: the first STEPS steps train only the critic (actor frozen), "
                        "e.g. after --bc-episodes or --init-from")
    p.add_argument("--freeze-obs-norm", action="store_true",
                   help="keep the observation statistics of the imitation / --init-from "
                        "source while PPO trains")
    p.add_argument("--central-critic", action="store_true",
                   help="multi-robot PPO: the critic also sees the global state()")
    p.add_argument("--init-from", default=None, metavar="WEIGHTS",
                   help="start the PPO actor from exported weights (path or shipped name, "
                        "e.g. navigation-1); inputs matched by observation slice")
    p.add_argument("--num-env-runners", type=non_negative_int, default=0,
                   help="RLlib env runners (0: sample in the driver)")
    p.add_argument("--address", default=None, help="Ray cluster address (RLlib)")
    p.set_defaults(func=run)
