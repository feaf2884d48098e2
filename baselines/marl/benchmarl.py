"""``cobot train --backend benchmarl``: MAPPO, IPPO or MASAC from BenchMARL on a suite task.

The task enters BenchMARL as a custom ``TaskClass`` (:class:`CobotTaskClass`, the shape of
BenchMARL's VMAS / PettingZoo task families) whose env is
:class:`baselines.marl.env.CobotTorchEnv`: one agent group ``robot``, the global
``state()`` for centralised critics. The algorithms are BenchMARL's own:

* ``mappo``: shared actor on each robot's observation, centralised critic on ``state``;
* ``ippo``: shared actor, critic on each robot's own observation;
* ``masac``: off-policy, centralised Q critics.

A run directory holds ``benchmarl/`` (BenchMARL's checkpoints and CSV logs),
``progress.csv`` (the columns of every backend, :data:`baselines.train.records.PROGRESS_COLUMNS`:
robot and env steps, wall time, the training episodes' return, success and collision-episode
rate, the mean step reward), ``policy.safetensors`` + ``policy.json`` (the actor in
the format of :mod:`agents.policies.learned`, rewritten at every checkpoint, so
``cobot evaluate --weights RUN`` scores a run while it trains), ``manifest.json`` and
``history.json`` (the run's legs: :mod:`baselines.train.legs`). Our files and BenchMARL's
checkpoints are written atomically (:mod:`cobot_envs.atomic`; BenchMARL's own CSV logs and
``config.pkl`` are written by BenchMARL, in place). ``--resume`` continues from the newest
whole BenchMARL checkpoint (an unreadable one is named on stderr and skipped).
"""

from __future__ import annotations

import re
import shlex
import sys
import time
from collections import deque
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch
from benchmarl.experiment import Experiment, ExperimentConfig
from benchmarl.experiment.callback import Callback
from tensordict import TensorDictBase

from baselines.common.seeds import DEMONSTRATION_STRIDE, OBSERVATION_STATISTICS_SEED
from baselines.marl import obs_norm
from baselines.marl.config import ALGORITHMS, MarlConfig
from baselines.marl.env import CLIP, GROUP
from baselines.marl.lagrangian import Lagrangian
from baselines.marl.run_files import (
    checkpoint_frames,
    load_networks,
    newest_checkpoint,
    previous_init,
    stage_source,
    stop_at_checkpoint,
)
from baselines.marl.task import CobotTaskClass
from baselines.train import legs
from baselines.train.records import ProgressLog, platform_info, step_counts
from cobot_envs import atomic

__all__ = ["ALGORITHMS", "CobotTaskClass", "MarlConfig", "RunRecorder", "build_experiment",
           "export_actor", "newest_checkpoint", "train_benchmarl"]

MARL_PACKAGES: tuple[str, ...] = ("benchmarl", "torchrl", "tensordict", "torch")


def algorithm_config(name: str, initial_std: float = 1.0, entropy_coef: float = 0.0) -> Any:
    """BenchMARL's config of ``name``: its shipped YAML defaults (IPPO and MAPPO differ only
    in the critic's input) with the actor's initial std (``scale_mapping``
    ``biased_softplus_STD``, YAML default 1.0) and, for MAPPO/IPPO, the entropy coefficient
    (YAML default 0)."""
    from benchmarl.algorithms import IppoConfig, MappoConfig, MasacConfig

    config = {"mappo": MappoConfig, "ippo": IppoConfig, "masac": MasacConfig}[name].get_from_yaml()
    config.scale_mapping = f"biased_softplus_{float(initial_std)}"
    if name != "masac":
        config.entropy_coef = float(entropy_coef)
    return config


def actor_layers(experiment: Any) -> list[torch.nn.Linear]:
    """The shared actor's linear layers, input to output (the last one gives loc and scale)."""
    from torchrl.modules import MultiAgentMLP

    policy = experiment.algorithm.get_policy_for_loss(GROUP)
    nets = [m for m in policy.modules() if isinstance(m, MultiAgentMLP)]
    if len(nets) != 1 or not nets[0].share_params:
        raise RuntimeError("expected one shared-parameter MultiAgentMLP in the BenchMARL actor")
    net = nets[0].get_stateful_net(copy=True)
    return [m for m in net.modules() if isinstance(m, torch.nn.Linear)]


def export_actor(experiment: Any, path: Path, manifest: dict[str, Any],
                 obs_statistics: dict[str, np.ndarray] | None = None) -> Path:
    """The BenchMARL actor as :class:`agents.policies.learned.LearnedPolicy` weights: tanh
    hidden layers, the ``loc`` half of the last layer as the mean head, ``tanh`` squashing
    (BenchMARL's ``TanhNormal`` with bounds [-1, 1]; its deterministic action); with
    ``obs_statistics`` (:mod:`baselines.marl.obs_norm`), its observation normaliser too."""
    from safetensors.numpy import save_file

    layers = actor_layers(experiment)
    tensors: dict[str, np.ndarray] = {}
    for k, layer in enumerate(layers[:-1]):
        tensors[f"pi.{k}.weight"] = layer.weight.detach().cpu().numpy().astype(np.float32)
        tensors[f"pi.{k}.bias"] = layer.bias.detach().cpu().numpy().astype(np.float32)
    head = layers[-1]
    half = head.weight.shape[0] // 2  # NormalParamExtractor: [loc, scale]
    tensors["action.weight"] = head.weight.detach().cpu().numpy()[:half].astype(np.float32)
    tensors["action.bias"] = head.bias.detach().cpu().numpy()[:half].astype(np.float32)
    extra: dict[str, Any] = {}
    if obs_statistics is not None:
        tensors["obs_mean"] = np.asarray(obs_statistics["obs_mean"], np.float32)
        tensors["obs_var"] = np.asarray(obs_statistics["obs_var"], np.float32)
        extra["clip_obs"] = CLIP
    with atomic.atomic_path(path) as tmp:
        save_file({k: np.ascontiguousarray(v) for k, v in tensors.items()}, str(tmp))
    full = {**manifest, "activation": "tanh", "squash": True, **extra}
    atomic.write_json(path.with_suffix(".json"), full, indent=2, default=str)
    return path


def versions() -> dict[str, str]:
    """Installed versions of the MARL stack."""
    from importlib import metadata

    return {name: metadata.version(name) for name in MARL_PACKAGES}


class RunRecorder(Callback):
    """Training-episode statistics to ``progress.csv``; actor and manifest at checkpoints;
    each checkpoint moves the run's running leg (:func:`baselines.train.legs.checkpoint_leg`)."""

    def __init__(self, cfg: MarlConfig, run: Path, manifest: dict[str, Any], start: float,
                 wall_before: float) -> None:
        super().__init__()
        self.cfg, self.run, self.manifest = cfg, run, manifest
        #: The run's frozen observation normaliser (exported with the actor), or None.
        self.obs_statistics: dict[str, np.ndarray] | None = None
        self.start, self.wall_before = start, wall_before
        self.progress: ProgressLog | None = None
        self._next_export = 0
        #: The run's :func:`baselines.train.legs.stoppable` stop, taken between batches.
        self.stop: legs.Stop | None = None
        #: Torch threads while collecting (the process's own; ``learner_threads`` updates).
        self.collection_threads = torch.get_num_threads()
        #: The run's Lagrangian on a cost (``--marl cost``), or None.
        self.lagrangian: Lagrangian | None = cfg.lagrangian()

    def wall(self) -> float:
        """Training wall time so far (s), earlier sessions of a resumed run included."""
        return self.wall_before + self.leg_wall()

    def leg_wall(self) -> float:
        """Training wall time of this session (s)."""
        return time.perf_counter() - self.start

    def on_checkpoint(self, frames: int) -> None:
        """BenchMARL wrote a whole checkpoint at ``frames`` (:class:`AtomicExperiment`)."""
        n_robots = len(self.experiment.group_map[GROUP])
        legs.checkpoint_leg(self.run, frames * n_robots, self.leg_wall())

    def on_batch_collected(self, batch: TensorDictBase) -> None:
        """One row of ``progress.csv`` per collected batch (the schema of every backend:
        :data:`baselines.train.records.PROGRESS_COLUMNS`; episodes end for all robots at once).
        An asked-for stop is taken here, before the batch is logged or trained on."""
        if self.stop is not None:
            self.stop.check()
        frames = int(self.experiment.total_frames)  # already counts this batch
        robots = len(self.experiment.group_map[GROUP])
        done = batch.get(("next", "done")).reshape(-1).numpy()
        info = batch.get(("next", GROUP, "info"))
        # team values (every live robot carries them; a robot that finished early reads 0,
        # so the max over robots): success, collisions so far and navigation's at_goal, the
        # share of robots at their goals as the episode ended ("arrived"; parked ones are there)
        def team(key: str) -> Any:
            return info.get(key).amax(-1).reshape(-1).numpy()[done]

        success, coll = team("success"), team("robot_collisions")
        arrived = team("at_goal") if "at_goal" in info.keys() else None
        # BenchMARL's RewardSum: each robot's return so far; the mean over robots at the end
        returns = batch.get(("next", GROUP, "episode_reward")).mean(-2).reshape(-1).numpy()[done]
        ended = bool(done.any())
        if self.progress is None:
            self.progress = ProgressLog(self.run, robots)
        self.progress.append({
            "robot_steps": frames * robots, "env_steps": frames, "wall_seconds": self.wall(),
            "episodes": int(done.sum()) * robots,
            "return": float(returns.mean()) if ended else None,
            "success": float(success.mean()) if ended else None,
            "arrived": float(arrived.mean()) if ended and arrived is not None else None,
            "collision_episodes": float((coll > 0).mean()) if ended else None,
            "step_reward": float(batch.get(("next", GROUP, "reward")).mean())})
        if self.lagrangian is not None:  # after the row: progress.csv logs the task's rewards
            self.penalise(batch, frames)
        if self.cfg.learner_threads != self.collection_threads:  # the update comes next
            torch.set_num_threads(self.cfg.learner_threads)
        if frames >= self._next_export:
            self._next_export = frames + self.cfg.checkpoint_every
            self.save(frames)

    def on_train_end(self, training_td: TensorDictBase, group: str) -> None:
        """The update is over: collection goes back to the process's own torch threads."""
        if torch.get_num_threads() != self.collection_threads:
            torch.set_num_threads(self.collection_threads)

    def penalise(self, batch: TensorDictBase, frames: int) -> None:
        """The Lagrangian's step (:mod:`baselines.marl.lagrangian`): the batch's rewards
        become ``reward - multiplier * cost`` (once it is active; the advantages are computed
        after this callback, from these rewards; the logged returns stay the task's), the
        multiplier follows the batch's cost rate, the row goes to ``RUN/lagrangian.csv``."""
        lag = self.lagrangian
        assert lag is not None
        cost = batch.get(("next", GROUP, "info", lag.key)).to(torch.float32)
        if lag.active(frames):
            key = ("next", GROUP, "reward")
            batch.set(key, batch.get(key) - lag.multiplier * cost.unsqueeze(-1))
        row = lag.row(frames, float(cost.mean()))
        lag.append(self.run, row)

    def save(self, frames: int, wall: float | None = None) -> None:
        """Export the actor and rewrite the manifest (training wall time ``wall``, default:
        now)."""
        n_robots = len(self.experiment.group_map[GROUP])
        wall_s = round(self.wall() if wall is None else wall, 1)
        # the keys every cobot train manifest has: robot steps (SB3's unit) and env steps
        self.manifest.update({**step_counts(frames * n_robots, frames), "wall_seconds": wall_s,
                              "wall_time_s": wall_s})
        export_actor(self.experiment, self.run / "policy.safetensors", self.manifest,
                     self.obs_statistics)
        atomic.write_json(self.run / "manifest.json", self.manifest, indent=2, default=str)


class AtomicExperiment(Experiment):
    """BenchMARL's ``Experiment`` whose checkpoints are written atomically (a temporary name,
    fsync, rename), the oldest beyond ``keep_checkpoints_num`` deleted only once the new one
    is whole (BenchMARL deletes first, then writes in place), the kept ones counted across
    ``--resume`` legs; callbacks with an ``on_checkpoint(frames)`` method hear of each."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        folder = self.folder_name / "checkpoints"
        if self.config.restore_file is not None and folder.is_dir():
            older = [p for p in folder.glob("checkpoint_*.pt") if re.fullmatch(r"checkpoint_\d+", p.stem)
                     and checkpoint_frames(p) <= self.total_frames]
            self._checkpointed_files = deque(sorted(older, key=checkpoint_frames))

    def _save_experiment(self) -> None:
        folder = self.folder_name / "checkpoints"
        folder.mkdir(parents=False, exist_ok=True)
        path = folder / f"checkpoint_{self.total_frames}.pt"
        with atomic.atomic_path(path) as tmp:
            torch.save(self.state_dict(), tmp)
        if path not in self._checkpointed_files:
            self._checkpointed_files.append(path)
        keep = self.config.keep_checkpoints_num
        while keep is not None and len(self._checkpointed_files) > keep:
            self._checkpointed_files.popleft().unlink(missing_ok=True)
        for callback in self.callbacks:
            if hasattr(callback, "on_checkpoint"):
                callback.on_checkpoint(int(self.total_frames))


#: The algorithms whose replay buffer is refilled every iteration.
ON_POLICY: tuple[str, ...] = ("mappo", "ippo")

def build_experiment(cfg: MarlConfig, run: Path, callbacks: list[Callback],
                     restore: Path | None = None,
                     obs_statistics: dict[str, np.ndarray] | None = None) -> AtomicExperiment:
    """BenchMARL's ``Experiment`` for ``cfg`` (CSV logging only, no rendering; the envs
    normalised by ``obs_statistics`` when given)."""
    from benchmarl.models.mlp import MlpConfig

    exp = ExperimentConfig.get_from_yaml()
    exp.loggers, exp.render, exp.create_json = ["csv"], False, True
    exp.save_folder = str(run / "benchmarl")
    exp.max_n_frames = int(cfg.frames)
    exp.lr = float(cfg.lr)
    exp.gamma = float(cfg.gamma)
    exp.on_policy_collected_frames_per_batch = exp.off_policy_collected_frames_per_batch = \
        int(cfg.frames_per_batch)
    exp.on_policy_n_envs_per_worker = exp.off_policy_n_envs_per_worker = int(cfg.n_envs)
    exp.on_policy_minibatch_size = exp.off_policy_train_batch_size = int(cfg.minibatch_size)
    exp.on_policy_n_minibatch_iters = exp.off_policy_n_optimizer_steps = int(cfg.minibatch_iters)
    exp.checkpoint_interval = int(cfg.checkpoint_every)
    exp.keep_checkpoints_num = 2
    # an on-policy buffer holds the batch just used and is overwritten by the next one: a
    # checkpoint without it resumes the same (28 MB less for the 4-robot recipe's 6,400 frames)
    exp.exclude_buffer_from_checkpoint = cfg.algorithm in ON_POLICY
    exp.evaluation = False
    exp.restore_file = str(restore) if restore is not None else None
    model = MlpConfig.get_from_yaml()
    model.num_cells = list(cfg.hidden)
    critic = MlpConfig.get_from_yaml()
    critic.num_cells = list(cfg.hidden)
    (run / "benchmarl").mkdir(parents=True, exist_ok=True)
    experiment = AtomicExperiment(
        task=CobotTaskClass(cfg.task, dict(cfg.env_config), obs_statistics,
                            (cfg.cost,) if cfg.cost else ()),
        algorithm_config=algorithm_config(cfg.algorithm, cfg.initial_std, cfg.entropy_coef),
        model_config=model, critic_model_config=critic, seed=int(cfg.seed), config=exp,
        callbacks=callbacks)
    if cfg.normalize_advantage:  # read by ClipPPOLoss.forward at every minibatch
        for loss in experiment.losses.values():
            loss.normalize_advantage = True
    return experiment


def train_benchmarl(cfg: MarlConfig, resume: bool = False,
                    argv: list[str] | None = None) -> dict[str, Any]:
    """Train ``cfg`` with BenchMARL; returns the manifest (also in ``RUN/manifest.json``).

    ``resume`` continues from the newest whole checkpoint: the rows of ``progress.csv``
    after it are dropped (trained again) and a new leg opens in ``history.json`` (a killed
    leg before it is marked so: :mod:`baselines.train.legs`)."""
    from cobot_envs import registry

    run = cfg.run_dir
    run.mkdir(parents=True, exist_ok=True)
    skipped: list[str] = []
    restore = newest_checkpoint(run, skipped) if resume else None
    if resume and restore is None:
        raise ValueError(f"--resume: {run} holds no readable BenchMARL checkpoint")
    frames0 = checkpoint_frames(restore) if restore is not None else 0
    source = stage_source(cfg) if cfg.init_from and restore is None else None
    n_robots = int(registry.make_task(cfg.task, **cfg.env_config).config.n_robots)
    command = "cobot " + shlex.join(argv if argv is not None else sys.argv[1:])
    # progress.csv's first column is robot steps (records.PROGRESS_COLUMNS)
    history = legs.begin_leg(run, command, frames0 * n_robots, resume, skipped,
                             progress_until=frames0 * n_robots)
    manifest: dict[str, Any] = {
        "task": cfg.task, "algo": cfg.algorithm, "backend": "benchmarl",
        "command": command, "commands": [leg["command"] for leg in history],
        "seed": cfg.seed, "success_rate": None,
        "config": {**asdict(cfg), "backend": "benchmarl"}, "seeds": {"torch": cfg.seed,
                                                                      "envs": cfg.seed},
        "init_from": None, "stopped": False,
        "library_versions": versions(), "platform": platform_info(),
        "resumed_from": frames0 * n_robots if restore is not None else None,
        "critic": {"mappo": "centralised on state()", "ippo": "own observation",
                   "masac": "centralised Q on state()"}[cfg.algorithm]}
    stats = None
    if cfg.obs_norm:  # frozen: computed once, before the first leg; a resumed leg reads it
        if restore is not None:
            stats = obs_norm.load_statistics(run)
        elif source is not None:  # the source's networks expect its normaliser
            stats = obs_norm.load_statistics(Path(source["run"]))
            obs_norm.save_statistics(run, stats)
        else:
            stats = obs_norm.observation_statistics(
                cfg.task, cfg.env_config, OBSERVATION_STATISTICS_SEED + cfg.seed * DEMONSTRATION_STRIDE)
            obs_norm.save_statistics(run, stats)
    torch.manual_seed(cfg.seed)
    recorder = RunRecorder(cfg, run, manifest, time.perf_counter(), legs.wall_before(history))
    recorder.obs_statistics = stats
    if recorder.lagrangian is not None:  # a resumed leg goes on from its checkpoint's multiplier
        if restore is not None:
            recorder.lagrangian.restore(run, frames0)
        else:
            (run / "lagrangian.csv").unlink(missing_ok=True)
    experiment = build_experiment(cfg, run, [recorder], restore, stats)
    if source is not None:
        load_networks(experiment, source["path"])
        manifest["init_from"] = {k: v for k, v in source.items() if k != "path"}
    elif restore is not None:  # a resumed stage keeps what it started from
        manifest["init_from"] = previous_init(run)
    with legs.stoppable() as stop:
        recorder.stop = stop
        experiment.run()
    if stop.stopped:  # Ctrl-C / SIGTERM: the run stands at its last whole checkpoint
        return stop_at_checkpoint(run, manifest)
    wall, leg_wall = recorder.wall(), recorder.leg_wall()  # training only: not the check below
    frames = int(experiment.total_frames)
    recorder.save(frames, wall)
    if cfg.eval_episodes:
        from agents.policies.learned import LearnedPolicy
        from baselines.train.sb3 import evaluate_success

        policy = LearnedPolicy(run / "policy.safetensors")
        manifest["success_rate"] = evaluate_success(cfg.task, cfg.env_config, policy,
                                                    cfg.eval_episodes)
    manifest["history"] = legs.finish_leg(run, frames * n_robots, leg_wall,
                                          manifest["success_rate"], stopped=False)
    recorder.save(frames, wall)  # the manifests again, with the check and the legs
    return manifest
