"""``cobot train TASK``: PPO (or SAC) with stable-baselines3, or PPO on Ray RLlib.

SB3 backend. Single-robot configs (``--n-robots 1``) train on the Gymnasium
adapter through a ``DummyVecEnv`` (faster than ``SubprocVecEnv`` for cheap
envs on 2 cores). Multi-robot configs share one policy across robots through
:class:`baselines.shared_vec_env.SharedPolicyVecEnv` (black-death semantics,
agents may finish at different times; SuperSuit 3.11's ``black_death_v3``
never ends an episode on a time limit, see that module). Observations
and rewards are normalised by ``VecNormalize``. Every run directory holds
``config.json`` (the typed :class:`TrainConfig`), TensorBoard logs,
``checkpoints/`` (every ``--checkpoint-every`` steps; ``--resume`` continues
from the newest), ``progress.csv`` (learning curve) and, at the end, the
exported actor ``policy.safetensors`` + ``policy.json`` manifest.

Envs are seeded by us (SB3's ``seed=`` fails on SuperSuit vector envs).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import re
import shlex
import sys
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class TrainConfig:
    """One training run.

    Attributes:
        task: Registered task name.
        algo: ``ppo`` (any task) or ``sac`` (single-robot only).
        backend: ``sb3`` or ``rllib``.
        timesteps: Environment steps to train for (SB3), summed over robots for
            shared multi-robot policies (0 with ``bc_episodes``: imitation only, no PPO).
        iterations: RLlib training iterations.
        n_envs: Parallel environment copies.
        seed: Seed of the policy and of the environments.
        out: Run directory.
        checkpoint_every: Steps between checkpoints.
        env_config: Task config overrides (n_robots, action_mode, ...).
        num_env_runners: RLlib env runners (0 = sample in the driver).
        address: Ray cluster address to join (RLlib).
        eval_episodes: Episodes of the final success-rate evaluation.
        central_critic: Multi-robot PPO: the critic also sees the env's global
            ``state()`` (:mod:`baselines.central_critic`); the exported actor does not.
        bc_episodes: Start the PPO actor by behaviour cloning of the task's scripted
            baseline over this many episodes of the training config
            (:mod:`baselines.behaviour_cloning`); 0 = off.
        bc_epochs: Epochs of that fit.
        bc_variant: Scripted variant used as the teacher (``""`` = the task's default;
            ``decentralised`` suits a shared transport policy).
        bc_weighting: Sample weighting of the imitation fit: ``uniform`` or ``precision``
            (small corrective actions near goals weigh more; see
            :func:`baselines.behaviour_cloning.sample_weights`).
        critic_warmup: The first this many PPO steps update only the critic (the actor
            is frozen: :func:`frozen_actor`), so an imitation or warm-started actor is not
            pushed around by the advantages of a random critic; counted in ``timesteps``.
        freeze_obs_norm: Keep ``VecNormalize``'s observation statistics as they are when
            PPO starts (those of the imitation data or of ``init_from``):
            :mod:`baselines.frozen_norm`.
        dagger_iterations: DAgger rounds after the cloning (each flies ``bc_episodes``
            episodes with the learner, labelled by the scripted policy, and refits).
        init_from: Start the PPO actor from these exported weights (a ``.safetensors``
            path or a shipped row name such as ``navigation-1``), matching inputs by
            observation slice (:mod:`baselines.warm_start`); ``""`` = random init.
        ppo: PPO hyper-parameters passed to SB3.
        sac: SAC hyper-parameters passed to SB3 (``train_freq`` counts vector-env steps:
            one gradient step per ``n_envs`` env steps by default).
    """

    task: str
    algo: str = "ppo"
    backend: str = "sb3"
    timesteps: int = 200_000
    iterations: int = 10
    n_envs: int = 8
    seed: int = 0
    out: str = ""
    checkpoint_every: int = 50_000
    env_config: dict[str, Any] = field(default_factory=dict)
    num_env_runners: int = 0
    address: str | None = None
    eval_episodes: int = 50
    init_from: str = ""
    central_critic: bool = False
    bc_episodes: int = 0
    bc_epochs: int = 30
    dagger_iterations: int = 0
    bc_variant: str = ""
    bc_weighting: str = "uniform"
    critic_warmup: int = 0
    freeze_obs_norm: bool = False
    ppo: dict[str, Any] = field(default_factory=lambda: {
        "n_steps": 256, "batch_size": 512, "n_epochs": 10, "learning_rate": 3e-4,
        "gamma": 0.99, "gae_lambda": 0.95, "ent_coef": 0.0, "clip_range": 0.2,
        "policy_kwargs": {"log_std_init": -1.0}})
    sac: dict[str, Any] = field(default_factory=lambda: {
        "learning_rate": 3e-4, "buffer_size": 300_000, "batch_size": 256, "gamma": 0.99,
        "tau": 0.005, "learning_starts": 5_000, "train_freq": 1, "gradient_steps": 1})

    def __post_init__(self) -> None:
        from cobot_envs import registry

        if self.task not in registry.TASKS:
            raise ValueError(f"TrainConfig.task {self.task!r} is not registered; "
                             f"choose one of {list(registry.TASKS)}")
        if self.algo not in ("ppo", "sac"):
            raise ValueError(f"TrainConfig.algo must be 'ppo' or 'sac', got {self.algo!r}")
        if self.backend not in ("sb3", "rllib"):
            raise ValueError(f"TrainConfig.backend must be 'sb3' or 'rllib', got {self.backend!r}")
        for name in ("timesteps", "iterations", "n_envs", "checkpoint_every", "eval_episodes"):
            if int(getattr(self, name)) < 1 and not (name == "timesteps" and self.timesteps == 0
                                                     and self.bc_episodes > 0):
                raise ValueError(f"TrainConfig.{name} must be >= 1 (timesteps may be 0 with "
                                 f"bc_episodes: imitation only), got {getattr(self, name)}")
        # the task's single-robot defaults apply unless overridden
        merged = {**dict(registry.TASKS[self.task].single_defaults), **self.env_config}
        object.__setattr__(self, "env_config", merged)
        if self.init_from and (self.algo != "ppo" or self.backend != "sb3"):
            raise ValueError("TrainConfig.init_from needs algo='ppo' and backend='sb3'")
        if self.dagger_iterations < 0 or (self.dagger_iterations and not self.bc_episodes):
            raise ValueError("TrainConfig.dagger_iterations must be >= 0 and needs bc_episodes")
        if self.bc_episodes < 0 or self.bc_epochs < 1:
            raise ValueError(f"TrainConfig.bc_episodes must be >= 0 and bc_epochs >= 1, got "
                             f"{self.bc_episodes} and {self.bc_epochs}")
        from baselines.behaviour_cloning import WEIGHTINGS

        if self.bc_weighting not in WEIGHTINGS:
            raise ValueError(f"TrainConfig.bc_weighting must be one of {WEIGHTINGS}, "
                             f"got {self.bc_weighting!r}")
        if self.freeze_obs_norm and not (self.bc_episodes or self.init_from):
            raise ValueError("TrainConfig.freeze_obs_norm needs bc_episodes or init_from (the "
                             "statistics to keep)")
        if self.critic_warmup < 0 or (self.critic_warmup and self.algo != "ppo"):
            raise ValueError(f"TrainConfig.critic_warmup must be >= 0 and needs algo='ppo', "
                             f"got {self.critic_warmup} with {self.algo!r}")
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


def make_vec_env(cfg: TrainConfig, n_envs: int | None = None, seed: int | None = None,
                 subproc: bool = False) -> Any:
    """SB3 vector env of ``cfg``'s task: Gymnasium adapter or shared-policy multi-robot adapter.

    Args:
        cfg: The run.
        n_envs: Env copies (default ``cfg.n_envs``).
        seed: Base seed (default ``cfg.seed``); copy ``i`` gets ``seed + i``.
        subproc: Single-robot only: one process per copy (``SubprocVecEnv``) instead of
            ``DummyVecEnv`` (used by ``cobot bench train``).
    """
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

    from cobot_envs import registry

    n = n_envs or cfg.n_envs
    base_seed = cfg.seed if seed is None else seed
    if cfg.n_robots == 1:
        from cobot_envs.envs.single import CobotEnv

        def factory(i: int) -> Any:
            def make() -> Any:
                env = CobotEnv(cfg.task, **cfg.env_config)
                env.reset(seed=base_seed + i)
                env.action_space.seed(base_seed + i)
                return env
            return make

        vec = (SubprocVecEnv if subproc else DummyVecEnv)([factory(i) for i in range(n)])
        vec.seed(base_seed)
        return VecMonitor(vec)
    from baselines.shared_vec_env import SharedPolicyVecEnv

    vec = SharedPolicyVecEnv(lambda: registry.parallel_env(cfg.task, **cfg.env_config), n,
                             seed=base_seed, central_state=cfg.central_critic)
    return VecMonitor(vec)


def _latest_checkpoint(run: Path) -> tuple[Path, int] | None:
    best = None
    for p in (run / "checkpoints").glob("model_*_steps.zip"):
        m = re.match(r"model_(\d+)_steps", p.stem)
        if m and (best is None or int(m.group(1)) > best[1]):
            best = (p, int(m.group(1)))
    return best


def _callbacks(cfg: TrainConfig, run: Path, total: int, start: int) -> Any:
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList
    from tqdm import tqdm

    class Progress(BaseCallback):
        """tqdm bar, learning curve CSV and periodic checkpoints (model + normaliser)."""

        def _on_training_start(self) -> None:
            self.bar = tqdm(total=total, initial=start, desc=f"train {cfg.task}", unit="step")
            self.last = self.num_timesteps
            self.next_ckpt = (self.num_timesteps // cfg.checkpoint_every + 1) * cfg.checkpoint_every
            self.curve = open(run / "progress.csv", "a", newline="")  # noqa: SIM115
            self.writer = csv.writer(self.curve)
            self.t0 = time.perf_counter()

        def _on_step(self) -> bool:
            self.bar.update(self.num_timesteps - self.last)
            self.last = self.num_timesteps
            for info in self.locals.get("infos", []):
                ep = info.get("episode")
                if ep is not None:
                    self.writer.writerow([self.num_timesteps, ep["r"], ep["l"],
                                          int(bool(info.get("success", False)))])
                    self.curve.flush()
            if self.num_timesteps >= self.next_ckpt:
                self.next_ckpt += cfg.checkpoint_every
                save_checkpoint(self.model, run)
            return True

        def _on_training_end(self) -> None:
            self.bar.close()
            self.curve.close()

    return CallbackList([Progress()])


@contextlib.contextmanager
def frozen_actor(model: Any) -> Iterator[None]:
    """Within the block PPO updates only the critic: the actor's layers, action head and
    ``log_std`` get no gradient (Adam skips them), so a behaviour-cloned or warm-started
    actor is kept while the value function catches up with it (``--critic-warmup``)."""
    policy = model.policy
    params = [*policy.mlp_extractor.policy_net.parameters(), *policy.action_net.parameters()]
    if getattr(policy, "log_std", None) is not None:
        params.append(policy.log_std)
    flags = [p.requires_grad for p in params]
    for p in params:
        p.requires_grad_(False)
    try:
        yield
    finally:
        for p, flag in zip(params, flags, strict=True):
            p.requires_grad_(flag)


def save_checkpoint(model: Any, run: Path) -> Path:
    """Save model and VecNormalize statistics as ``checkpoints/model_<steps>_steps``."""
    ck = run / "checkpoints"
    ck.mkdir(parents=True, exist_ok=True)
    path = ck / f"model_{model.num_timesteps}_steps.zip"
    model.save(path)
    env = model.get_env()
    if env is not None and hasattr(env, "obs_rms"):
        env.save(str(ck / f"vecnormalize_{model.num_timesteps}_steps.pkl"))
    return path


def evaluate_success(cfg: TrainConfig, policy: Any, episodes: int, seed: int = 10_000) -> float:
    """Success rate of ``policy`` (``predict`` like SB3) over seeded episodes (per robot)."""
    from cobot_envs import registry

    wins, total = 0, 0
    env = registry.parallel_env(cfg.task, **cfg.env_config)
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        last: dict[str, dict[str, Any]] = {}
        while env.agents:
            act, _ = policy.predict({a: obs[a] for a in env.agents})
            obs, _, term, trunc, infos = env.step(act)
            last.update(infos)
        wins += sum(int(bool(i.get("success"))) for i in last.values())
        total += len(last)
    env.close()
    return wins / max(total, 1)


def train_sb3(cfg: TrainConfig, resume: bool = False, argv: list[str] | None = None) -> dict[str, Any]:
    """Train with SB3 and export the actor; returns the manifest."""
    import torch
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.policies.learned import LearnedPolicy, export_sb3

    torch.set_num_threads(1)
    t_start = time.perf_counter()  # wall time counts the imitation phase too
    pretrain = 0.0
    run = cfg.run_dir
    stale = [n for n in ("checkpoints", "progress.csv", "history.json") if (run / n).exists()]
    if stale and not resume:
        raise FileExistsError(f"run directory {run} already holds another run ({', '.join(stale)}):"
                              f" pass --resume to continue it, or choose a new --out")
    run.mkdir(parents=True, exist_ok=True)
    (run / "config.json").write_text(json.dumps(asdict(cfg), indent=2, default=str))
    venv = make_vec_env(cfg)
    start = 0
    latest = _latest_checkpoint(run) if resume else None
    algo_cls = PPO if cfg.algo == "ppo" else SAC
    if latest is not None:
        path, start = latest
        norm = run / "checkpoints" / f"vecnormalize_{start}_steps.pkl"
        venv = VecNormalize.load(str(norm), venv) if norm.exists() else VecNormalize(venv)
        model = algo_cls.load(path, env=venv, device="cpu")
    else:
        venv = VecNormalize(venv, norm_obs=True, norm_reward=True, clip_obs=10.0)
        kwargs = cfg.ppo if cfg.algo == "ppo" else cfg.sac
        # envs are seeded in make_vec_env; SB3's seed= would reseed them through venv.seed()
        from stable_baselines3.common.utils import set_random_seed

        set_random_seed(cfg.seed)
        policy: Any = "MlpPolicy"
        if cfg.central_critic:
            from baselines.central_critic import CentralCriticPolicy

            policy = CentralCriticPolicy
            kwargs = {**kwargs, "policy_kwargs": {**kwargs.get("policy_kwargs", {}),
                                                  "actor_dim": venv.venv.actor_dim}}
        model = algo_cls(policy, venv, device="cpu", verbose=0,
                         tensorboard_log=str(run / "tb"), **kwargs)
        if cfg.init_from:
            init_info = _warm_start(cfg, model, venv)
            (run / "init_from.json").write_text(json.dumps(init_info, indent=2))
        if cfg.bc_episodes:
            from baselines.behaviour_cloning import dagger

            bc = dagger(model, venv, cfg.task, cfg.env_config, cfg.bc_episodes,
                        cfg.dagger_iterations, epochs=cfg.bc_epochs, seed=cfg.seed,
                        variant=cfg.bc_variant or None, weighting=cfg.bc_weighting)
            pretrain = time.perf_counter() - t_start
            bc["wall_time_s"] = pretrain
            (run / "behaviour_cloning.json").write_text(json.dumps(bc, indent=2))
            save_checkpoint(model, run)  # model_0_steps: the imitation alone
    if cfg.freeze_obs_norm:
        from baselines.frozen_norm import freeze_observation_statistics

        freeze_observation_statistics(venv)
    t0 = time.perf_counter()
    fresh = latest is None
    # the critic warm-up (actor frozen: the critic learns the imitation's values first),
    # then PPO proper; a resumed run skips what it has done already
    for end, phase in ((min(cfg.critic_warmup, cfg.timesteps), frozen_actor),
                       (cfg.timesteps, None)):
        done = int(model.num_timesteps)
        if end <= done:
            continue
        with phase(model) if phase else contextlib.nullcontext():
            model.learn(end - done, callback=_callbacks(cfg, run, cfg.timesteps, done),
                        reset_num_timesteps=fresh, tb_log_name=cfg.algo)
        fresh = False
    wall = time.perf_counter() - t0 + pretrain
    save_checkpoint(model, run)
    manifest: dict[str, Any] = {
        "task": cfg.task, "algo": cfg.algo, "backend": "sb3",
        "command": "cobot " + " ".join(shlex.quote(a) for a in (argv or sys.argv[1:])),
        "config": asdict(cfg), "seed": cfg.seed, "timesteps": int(model.num_timesteps),
        "wall_time_s": wall, "machine": "2-core development machine",
        "resumed_from": start if latest is not None else None,
    }
    for key, name in (("init_from", "init_from.json"), ("behaviour_cloning", "behaviour_cloning.json")):
        if (run / name).exists():
            manifest[key] = json.loads((run / name).read_text())
    weights = run / "policy.safetensors"
    export_sb3(model, weights, manifest, vec_normalize=venv)
    policy = LearnedPolicy(weights)
    manifest["success_rate"] = evaluate_success(cfg, policy, cfg.eval_episodes)
    manifest["history"] = _append_history(run, manifest, start)
    manifest["wall_time_total_s"] = sum(leg["wall_time_s"] for leg in manifest["history"])
    export_sb3(model, weights, manifest, vec_normalize=venv)
    venv.close()
    return manifest


def _value(text: str) -> Any:
    """A command-line value: JSON when it looks like a number, bool, null, list or dict."""
    return json.loads(text) if text[:1] in "[{0123456789-tfn" else text


def _override(base: dict[str, Any], items: list[str], flag: str) -> dict[str, Any]:
    """``base`` with ``KEY=VALUE`` items applied; ``a.b=v`` sets a nested key
    (e.g. ``policy_kwargs.log_std_init=-2``). Unknown top-level keys raise."""
    out = json.loads(json.dumps(base))
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise SystemExit(f"--{flag} {item!r}: expected KEY=VALUE")
        path = key.split(".")
        if path[0] not in out:
            raise SystemExit(f"--{flag} {key!r}: unknown key; known keys: {sorted(out)}")
        node = out
        for part in path[:-1]:
            node = node.setdefault(part, {})
        node[path[-1]] = _value(value)
    return out


def _append_history(run: Path, manifest: dict[str, Any], start: int) -> list[dict[str, Any]]:
    """The run's legs so far (``history.json``): a fresh run starts it, each ``--resume``
    adds its command, step range, wall time and success rate."""
    path = run / "history.json"
    legs = json.loads(path.read_text()) if (start and path.exists()) else []
    legs.append({"command": manifest["command"], "from_timesteps": start,
                 "to_timesteps": manifest["timesteps"], "wall_time_s": manifest["wall_time_s"],
                 "success_rate": manifest["success_rate"]})
    path.write_text(json.dumps(legs, indent=2))
    return legs


def _warm_start(cfg: TrainConfig, model: Any, venv: Any) -> dict[str, Any]:
    from agents.policies.learned import shipped_weights
    from baselines.warm_start import warm_start
    from cobot_envs import registry

    path = Path(cfg.init_from)
    if not path.exists() and path.suffix != ".safetensors":
        path = shipped_weights(cfg.init_from)
    if not path.exists():
        raise SystemExit(f"--init-from {cfg.init_from!r}: no such weights file or shipped "
                         f"policy ({path})")
    env = registry.parallel_env(cfg.task, **cfg.env_config)
    try:
        return warm_start(model, venv, path, dict(env.observation_slices))
    finally:
        env.close()


def run(args: argparse.Namespace) -> int:
    """Entry of ``cobot train``."""
    env_config: dict[str, Any] = {}
    if args.n_robots is not None:
        env_config["n_robots"] = args.n_robots
    if args.action_mode is not None:
        env_config["action_mode"] = args.action_mode
    for item in args.env or []:
        key, _, value = item.partition("=")
        env_config[key] = _value(value)
    extra: dict[str, Any] = {}
    for flag, name in (("ppo", "ppo"), ("sac", "sac")):
        items = getattr(args, flag, None) or []
        if items:
            defaults = {f.name: f for f in fields(TrainConfig)}[name].default_factory()
            extra[name] = _override(defaults, items, flag)
    cfg = TrainConfig(task=args.task, algo=args.algo, backend=args.backend,
                      timesteps=args.timesteps, iterations=args.iterations, n_envs=args.n_envs,
                      seed=args.seed, out=args.out or "", checkpoint_every=args.checkpoint_every,
                      env_config=env_config, num_env_runners=args.num_env_runners,
                      address=args.address, eval_episodes=args.eval_episodes,
                      init_from=args.init_from or "", central_critic=args.central_critic,
                      bc_episodes=args.bc_episodes, bc_epochs=args.bc_epochs,
                      dagger_iterations=args.dagger_iterations, bc_variant=args.bc_variant,
                      bc_weighting=args.bc_weighting, critic_warmup=args.critic_warmup,
                      freeze_obs_norm=args.freeze_obs_norm, **extra)
    if cfg.backend == "rllib":
        from baselines.train_rllib import train_rllib

        manifest = train_rllib(cfg)
    else:
        try:
            manifest = train_sb3(cfg, resume=args.resume, argv=getattr(args, "argv", None))
        except FileExistsError as exc:
            raise SystemExit(f"cobot train: {exc}") from None
        except ImportError as exc:
            raise SystemExit(f"cobot train needs the 'train' extra ({exc.name} is missing): "
                             "pip install torch==2.13.0 && pip install -e '.[train]'") from None
    print(json.dumps({k: manifest[k] for k in manifest if k != "config"}, indent=2, default=str))
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``cobot train``."""
    from baselines.behaviour_cloning import WEIGHTINGS
    from cobot_envs import registry
    from cobot_envs.tasks.base import ACTION_MODES

    p = sub.add_parser("train", help="train a learned policy (SB3 PPO/SAC or RLlib PPO)")
    p.add_argument("task", choices=list(registry.TASKS))
    p.add_argument("--algo", choices=["ppo", "sac"], default="ppo")
    p.add_argument("--backend", choices=["sb3", "rllib"], default="sb3")
    p.add_argument("--timesteps", type=int, default=200_000)
    p.add_argument("--iterations", type=int, default=10, help="RLlib training iterations")
    p.add_argument("--n-envs", type=int, default=8)
    p.add_argument("--n-robots", type=int, default=None)
    p.add_argument("--action-mode", default=None, choices=list(ACTION_MODES))
    p.add_argument("--env", action="append", metavar="FIELD=VALUE", help="task config override")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="run directory")
    p.add_argument("--checkpoint-every", type=int, default=50_000)
    p.add_argument("--eval-episodes", type=int, default=50)
    p.add_argument("--resume", action="store_true", help="continue from the newest checkpoint")
    p.add_argument("--ppo", action="append", metavar="KEY=VALUE",
                   help="PPO hyper-parameter override, e.g. learning_rate=1e-4 or "
                        "policy_kwargs.log_std_init=-2 (saved in config.json)")
    p.add_argument("--sac", action="append", metavar="KEY=VALUE", help="SAC override")
    p.add_argument("--bc-episodes", type=int, default=0, metavar="N",
                   help="start the actor by behaviour cloning of the scripted baseline "
                        "(N episodes of the training config)")
    p.add_argument("--bc-epochs", type=int, default=30)
    p.add_argument("--bc-variant", default="", help="scripted variant to imitate")
    p.add_argument("--bc-weighting", choices=list(WEIGHTINGS), default="uniform",
                   help="imitation loss weighting (precision: small corrective actions "
                        "near goals weigh more)")
    p.add_argument("--dagger-iterations", type=int, default=0, metavar="K",
                   help="DAgger rounds after the cloning (learner flies, scripted labels)")
    p.add_argument("--critic-warmup", type=int, default=0, metavar="STEPS",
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
    p.add_argument("--num-env-runners", type=int, default=0)
    p.add_argument("--address", default=None, help="Ray cluster address (RLlib)")
    p.set_defaults(func=run)
