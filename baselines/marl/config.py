"""The typed config of a ``cobot train --backend benchmarl`` run (:class:`MarlConfig`).

Light on purpose (no torch, no BenchMARL): ``cobot train``'s options are generated from its
fields (:mod:`baselines.common.options`) whether or not the ``marl`` extra is installed. Its
budgets are BenchMARL's env steps ("frames": one step of one env moves all its robots); the
command line's ``--timesteps`` and ``--checkpoint-every`` are robot steps, divided by the
robot count on the way in (``per_robot``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from baselines.common.args import non_negative_int, positive_int, seed_int
from baselines.common.options import check_fields, option

#: BenchMARL algorithms a run may use.
ALGORITHMS: tuple[str, ...] = ("mappo", "ippo", "masac")


@dataclass
class MarlConfig:
    """A BenchMARL run (validated at construction; a bad value names the field). Each field's
    meaning is its ``help`` (``cobot train --help``), except:

    Attributes:
        task: Registered task name.
        env_config: Task config fields.
    """

    task: str
    algorithm: str = option("mappo", choices=ALGORITHMS,
                            help="--backend benchmarl: MAPPO (centralised critic on state()), "
                                 "IPPO, MASAC")
    env_config: dict[str, Any] = field(default_factory=dict)
    frames: int = option(200_000, type=positive_int, flag="timesteps", per_robot=True,
                         help="BenchMARL env steps to collect (--timesteps / robots)")
    n_envs: int = option(8, type=positive_int, help="envs stepped together by the collector")
    seed: int = option(0, type=seed_int, help="seed of BenchMARL (torch) and of the envs")
    out: str = option("", help="run directory ('': runs/TASK_ALGORITHM_sSEED)")
    frames_per_batch: int = option(
        4000, type=positive_int, via="marl", multiple_of="n_envs",
        help="env steps per iteration (on-policy) or collection (off-policy)")
    minibatch_size: int = option(800, type=positive_int, via="marl", help="env steps per minibatch")
    minibatch_iters: int = option(20, type=positive_int, via="marl",
                                  help="minibatch updates per iteration / optimiser steps")
    lr: float = option(3e-4, via="marl", help="Adam learning rate")
    gamma: float = option(0.99, via="marl",
                          help="discount factor (at 10 Hz 0.95 looks about 2 s ahead)")
    hidden: list[int] = option(default_factory=lambda: [256, 256], via="marl",
                               help="hidden layer sizes of actor and critic (tanh MLPs)")
    initial_std: float = option(
        1.0, via="marl",
        help="the actor's action std at initialisation (BenchMARL's scale_mapping "
             "biased_softplus_STD; its default 1.0 on actions in [-1, 1])")
    entropy_coef: float = option(0.0, via="marl",
                                 help="MAPPO/IPPO entropy bonus coefficient (BenchMARL default 0)")
    normalize_advantage: bool = option(
        False, via="marl",
        help="MAPPO/IPPO: standardise the advantages of each minibatch (TorchRL ClipPPOLoss's "
             "normalize_advantage, as the MAPPO paper's implementation does; BenchMARL builds "
             "its loss with it off)")
    obs_norm: bool = option(
        False, via="marl",
        help="normalise observations and state by statistics of random-action episodes, "
             "frozen (baselines.marl.obs_norm; the exported actor carries them)")
    cost: str = option(
        "", via="marl",
        help="MAPPO/IPPO: a Lagrangian on this per-robot cost of the numeric info (cost: "
             "collision onsets + steps closer than safe_separation + steps nearer than "
             "wall_clearance, the task's cost signal): batches are trained on reward - "
             "multiplier * cost, the multiplier follows the batch's mean cost per robot step "
             "against cost_limit (baselines.marl.lagrangian); '' = off")
    cost_limit: float = option(0.01, via="marl",
                               help="the Lagrangian's bound on the mean cost per robot step")
    cost_multiplier: float = option(1.0, via="marl", help="the Lagrangian's initial multiplier")
    cost_step: float = option(0.05, via="marl",
                              help="the Lagrangian's log-space step (a factor exp(step) at most "
                                   "per batch)")
    cost_start: int = option(0, type=non_negative_int, via="marl",
                             help="env steps (frames) trained on the reward alone before the "
                                  "Lagrangian starts")
    cost_max: float = option(100.0, via="marl", help="the Lagrangian's largest multiplier")
    learner_threads: int = option(
        1, type=positive_int, via="marl",
        help="torch threads of the update (collection keeps the process's own); more than 1 "
             "uses idle cores between collections, and changes the bits of the update")
    init_from: str = option(
        "", via="marl",
        help="a BenchMARL run directory whose newest checkpoint's actor and critic start this "
             "run (a curriculum stage: same task, algorithm, robots and hidden sizes; the env "
             "config may differ; its observation statistics are reused); '' = from scratch")
    checkpoint_every: int = option(
        40_000, type=positive_int, per_robot=True, multiple_of="frames_per_batch",
        help="env steps between checkpoints (--checkpoint-every / robots, a multiple of "
             "frames_per_batch)")
    eval_episodes: int = option(
        0, type=non_negative_int,
        help="episodes of the final check (greedy actor, seeds 10000+, the team's success, as "
             "SB3 runs); 0 = none (success_rate None)")

    def __post_init__(self) -> None:
        from cobot_envs import registry

        if self.task not in registry.TASKS:
            raise ValueError(f"MarlConfig.task {self.task!r} is not registered; "
                             f"tasks: {list(registry.TASKS)}")
        check_fields(self)
        if not 0 < self.lr < 1:
            raise ValueError(f"MarlConfig.lr must be in (0, 1), got {self.lr}")
        if not 0.01 < self.initial_std <= 10:
            raise ValueError(f"MarlConfig.initial_std must be in (0.01, 10], got {self.initial_std}")
        if not 0 <= self.entropy_coef < 1:
            raise ValueError(f"MarlConfig.entropy_coef must be in [0, 1), got {self.entropy_coef}")
        if self.normalize_advantage and self.algorithm == "masac":
            raise ValueError("MarlConfig.normalize_advantage is a MAPPO/IPPO option; MASAC has "
                             "no advantages")
        task = registry.make_task(self.task, **self.env_config)  # env config errors now
        if self.cost:
            from cobot_envs.envs.info_schema import numeric_keys
            from cobot_envs.tasks.safety import COST_COMPONENTS, KEY

            costs = tuple(k for k in numeric_keys(task.info_metrics)
                          if k in (*COST_COMPONENTS, KEY.cost))
            if self.cost not in costs:
                raise ValueError(f"MarlConfig.cost (--marl cost) must be a per-robot cost of "
                                 f"{self.task!r}'s numeric info, one of {costs}, got {self.cost!r}")
            if self.algorithm == "masac":
                raise ValueError("MarlConfig.cost (a Lagrangian) is a MAPPO/IPPO option: "
                                 "MASAC replays old batches")
            self.lagrangian()  # its bounds now
        if not 0 < self.gamma <= 1:
            raise ValueError(f"MarlConfig.gamma must be in (0, 1], got {self.gamma}")

    def lagrangian(self) -> Any:
        """The run's :class:`~baselines.marl.lagrangian.Lagrangian` (None without ``cost``)."""
        if not self.cost:
            return None
        from baselines.marl.lagrangian import Lagrangian

        return Lagrangian(self.cost, float(self.cost_limit), float(self.cost_multiplier),
                          float(self.cost_step), int(self.cost_start), float(self.cost_max))

    @property
    def run_dir(self) -> Path:
        """Run directory (default ``runs/<task>_<algorithm>_s<seed>``)."""
        return Path(self.out or f"runs/{self.task}_{self.algorithm}_s{self.seed}")
