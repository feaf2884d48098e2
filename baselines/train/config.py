"""The typed config of a ``cobot train`` run on SB3 or RLlib (:class:`TrainConfig`).

Every field but ``task`` and ``env_config`` is also a ``cobot train`` option: its name, default,
choices and help are declared here once (:func:`baselines.common.options.option`), and the
command line is generated from them (:mod:`baselines.train.command`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from baselines.common.args import non_negative_int, positive_int, seed_int
from baselines.common.options import check_fields, option
from baselines.train.imitation import WEIGHTINGS

#: Algorithms of the SB3 backend (RLlib: PPO).
ALGOS: tuple[str, ...] = ("ppo", "sac")
#: Libraries a :class:`TrainConfig` trains with (BenchMARL runs: :mod:`baselines.marl.config`).
BACKENDS: tuple[str, ...] = ("sb3", "rllib")
#: Actor architectures: the SB3 MLP, or one MLP per observed phase (imitation only).
POLICY_ARCHS: tuple[str, ...] = ("mlp", "phase_experts")


def task_env_config(task: str, overrides: dict[str, Any]) -> dict[str, Any]:
    """``task``'s config fields for training: its single-robot defaults, then ``overrides``."""
    from cobot_envs import registry

    return {**dict(registry.TASKS[task].single_defaults), **overrides}


@dataclass(frozen=True)
class TrainConfig:
    """One training run (validated at construction: a bad value raises ``ValueError`` naming
    the field). Each field's meaning is its ``help`` (``cobot train --help``), except:

    Attributes:
        task: Registered task name.
        env_config: Task config fields (``--n-robots``, ``--action-mode``, ``--env``), over the
            task's single-robot defaults.
    """

    task: str
    algo: str = option("ppo", choices=ALGOS, help="algorithm: ppo (any task) or sac (single robot)")
    backend: str = option("sb3", choices=BACKENDS,
                          help="library (benchmarl: multi-robot MAPPO/IPPO/MASAC, the marl extra)")
    timesteps: int = option(
        200_000, type=non_negative_int,
        help="robot steps to train (a step of every robot counts: shared multi-robot policies "
             "sum over robots); 0 with --bc-episodes: imitation only; rllib trains --iterations")
    iterations: int = option(10, type=positive_int, help="RLlib training iterations")
    n_envs: int = option(8, type=positive_int, help="parallel env copies")
    seed: int = option(0, type=seed_int, help="seed of policy and envs")
    out: str = option("", help="run directory ('': runs/TASK_ALGO_sSEED)")
    checkpoint_every: int = option(50_000, type=positive_int, help="robot steps between checkpoints")
    env_config: dict[str, Any] = field(default_factory=dict)
    num_env_runners: int = option(0, type=non_negative_int,
                                  help="RLlib env runners (0: sample in the driver)")
    address: str | None = option(None, help="Ray cluster address to join (RLlib)")
    eval_episodes: int = option(50, type=positive_int,
                                help="episodes of the final success-rate check (seeds 10000+)")
    init_from: str = option(
        "", metavar="WEIGHTS",
        help="start the PPO actor from exported weights (path or shipped name, e.g. "
             "navigation-1), inputs matched by observation slice (baselines.train.warm_start)")
    central_critic: bool = option(
        False, help="multi-robot PPO: the critic also sees the global state() "
                    "(baselines.train.central_critic); the exported actor does not")
    bc_episodes: int = option(
        0, type=non_negative_int, metavar="N",
        help="start the actor by behaviour cloning of the scripted baseline over N episodes of "
             "the training config (baselines.train.imitation)")
    bc_epochs: int = option(30, type=positive_int, help="epochs of each imitation fit")
    dagger_iterations: int = option(
        0, type=non_negative_int, metavar="K",
        help="DAgger rounds after the cloning (the learner flies --bc-episodes episodes, the "
             "scripted policy labels them, refit)")
    bc_variant: str = option("", help="scripted variant to imitate ('': the task's default; "
                                      "decentralised suits a shared transport policy)")
    bc_weighting: str = option(
        "uniform", choices=WEIGHTINGS,
        help="imitation loss weighting (precision: small corrective actions near goals weigh "
             "more: baselines.train.imitation.sample_weights)")
    critic_warmup: int = option(
        0, type=non_negative_int, metavar="STEPS",
        help="PPO: the first STEPS robot steps train only the critic (actor frozen), e.g. after "
             "--bc-episodes or --init-from; counted in --timesteps")
    freeze_obs_norm: bool = option(
        False, help="keep the observation statistics of the imitation or --init-from source "
                    "while PPO trains (baselines.train.frozen_norm)")
    bc_noise: float = option(
        0.0, metavar="SIGMA",
        help="disturb the flown scripted demonstrations (labels stay clean) by a correlated "
             "noise of this std (0-1); 0 = off")
    policy_arch: str = option(
        "mlp", choices=POLICY_ARCHS,
        help="phase_experts: one MLP per observed phase (imitation + DAgger only, phased tasks "
             "such as unload: baselines.train.phase_experts)")
    ppo: dict[str, Any] = option(
        default_factory=lambda: {
            "n_steps": 256, "batch_size": 512, "n_epochs": 10, "learning_rate": 3e-4,
            "gamma": 0.99, "gae_lambda": 0.95, "ent_coef": 0.0, "clip_range": 0.2,
            "target_kl": None, "max_grad_norm": 0.5, "policy_kwargs": {"log_std_init": -1.0}},
        help="PPO hyper-parameter passed to SB3, e.g. learning_rate=1e-4 or "
             "policy_kwargs.log_std_init=-2 (saved in config.json)")
    sac: dict[str, Any] = option(
        default_factory=lambda: {
            "learning_rate": 3e-4, "buffer_size": 300_000, "batch_size": 256, "gamma": 0.99,
            "tau": 0.005, "learning_starts": 5_000, "train_freq": 1, "gradient_steps": 1},
        help="SAC hyper-parameter passed to SB3 (train_freq counts vector-env steps: one "
             "gradient step per n_envs env steps by default)")

    def __post_init__(self) -> None:
        from cobot_envs import registry

        if self.task not in registry.TASKS:
            raise ValueError(f"TrainConfig.task {self.task!r} is not registered; "
                             f"choose one of {list(registry.TASKS)}")
        object.__setattr__(self, "env_config", task_env_config(self.task, self.env_config))
        check_fields(self)
        if self.timesteps == 0 and not self.bc_episodes:
            raise ValueError("TrainConfig.timesteps must be >= 1 (0 only with bc_episodes: "
                             "imitation only)")
        if self.init_from and self.policy_arch == "mlp" and \
                (self.algo != "ppo" or self.backend != "sb3"):
            raise ValueError("TrainConfig.init_from needs algo='ppo' and backend='sb3'")
        if self.dagger_iterations and not self.bc_episodes:
            raise ValueError("TrainConfig.dagger_iterations needs bc_episodes")
        if self.policy_arch == "phase_experts" and (self.timesteps or not self.bc_episodes
                                                    or self.backend != "sb3"):
            raise ValueError("TrainConfig.policy_arch='phase_experts' is imitation only: it "
                             "needs bc_episodes > 0, timesteps=0 and the default backend")
        if not 0.0 <= float(self.bc_noise) <= 1.0 or (self.bc_noise and not self.bc_episodes):
            raise ValueError(f"TrainConfig.bc_noise must be in [0, 1] and needs bc_episodes, "
                             f"got {self.bc_noise!r}")
        if self.freeze_obs_norm and not (self.bc_episodes or self.init_from):
            raise ValueError("TrainConfig.freeze_obs_norm needs bc_episodes or init_from (the "
                             "statistics to keep)")
        if self.critic_warmup and self.algo != "ppo":
            raise ValueError(f"TrainConfig.critic_warmup needs algo='ppo', got {self.algo!r}")
        if self.bc_episodes and (self.algo != "ppo" or self.backend != "sb3"
                                 or self.central_critic):
            raise ValueError("TrainConfig.bc_episodes needs algo='ppo', backend='sb3' and no "
                             "central_critic")
        if self.central_critic and (self.algo != "ppo" or self.backend != "sb3"
                                    or self.n_robots < 2):
            raise ValueError("TrainConfig.central_critic needs algo='ppo', backend='sb3' and "
                             "n_robots >= 2")
        if self.algo == "sac" and self.n_robots != 1:
            raise ValueError("TrainConfig.algo='sac' needs a single-robot task (n_robots=1)")

    @property
    def n_robots(self) -> int:
        """Robots per environment (the task's single-robot default is 1)."""
        return int(self.env_config.get("n_robots", 1))

    @property
    def run_dir(self) -> Path:
        """Run directory (default ``runs/<task>_<algo>_s<seed>``)."""
        return Path(self.out or f"runs/{self.task}_{self.algo}_s{self.seed}")
