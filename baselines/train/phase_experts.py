"""``cobot train TASK --policy-arch phase_experts``: one small MLP per mission phase.

A phased task (``unload``) shows each robot its phase as a one-hot observation block
(``phase``). One shared MLP imitating the scripted phase-switched policy has to fit six
different controllers at once (hold a parking pose, fly to a standoff, close on a
grasp, carry a load by its PD, ...); on ``unload`` it settled on the at-rest data, did
not correct the drift of its parked and approaching robots and ended its episodes in
a contact within seconds (docs/learned_unload.md). Here every phase gets its own MLP
(same layer sizes, tanh, linear head), fitted only to that phase's samples; at run time
the phase one-hot picks the MLP (:class:`agents.policies.learned.LearnedPolicy` with
``"arch": "phase_experts"``). All of it is learned: the scripted policy only labels.

Training: behaviour cloning of ``bc_episodes`` scripted episodes, optionally with a
DART-style disturbance on the flown action (``--bc-noise``:
:func:`baselines.train.imitation.collect`) so the labels cover recoveries, then
``dagger_iterations`` DAgger rounds flown by the exported policy itself, each followed
by a refit on everything gathered (weights carried over). Episode seeds start at
:func:`demo_seed` of ``--seed`` (50000 for seed 0). ``--init-from`` a phase-experts
file continues it: its weights and its normaliser (kept fixed) are the start; the
source run's samples (``dataset.npz`` beside its policy, written by every run) are
refitted with the new ones, and where that file is missing only the new data is fitted
(an expert whose phase gets no new samples is then unchanged). Loss: the per-sample
weighting of :func:`baselines.train.imitation.sample_weights`. The run directory gets
``policy.safetensors`` + ``policy.json`` (the manifest: command, config, per-phase
sample counts and fit errors, DAgger rounds, wall time, platform, success rate).
"""

from __future__ import annotations

import json
import shlex
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from agents.policies.learned import normalise_observations
from baselines.common.seeds import DEMONSTRATION_SEED, DEMONSTRATION_STRIDE
from baselines.train.imitation import collect, fit_mean, sample_weights
from cobot_envs import atomic


def demo_seed(seed: int) -> int:
    """First episode seed of a run with ``--seed seed``: a continued run (``--init-from``)
    with another ``--seed`` flies new episodes instead of repeating its source's."""
    return DEMONSTRATION_SEED + DEMONSTRATION_STRIDE * int(seed)


def gate_columns(task: str, env_config: dict[str, Any]) -> tuple[int, int]:
    """The observation columns of the ``phase`` one-hot of ``task`` (``ValueError`` if none)."""
    from cobot_envs import registry

    env = registry.parallel_env(task, **env_config)
    try:
        slices = dict(env.observation_slices)
    finally:
        env.close()
    if "phase" not in slices:
        raise ValueError(f"--policy-arch phase_experts: task {task!r} has no 'phase' "
                         f"observation block (phased tasks only, e.g. unload)")
    return int(slices["phase"].start), int(slices["phase"].stop)


def build_experts(n_experts: int, obs_dim: int, act_dim: int, hidden: list[int],
                  seed: int) -> Any:
    """``n_experts`` tanh MLPs ``obs_dim -> hidden -> act_dim`` (torch, seeded init)."""
    import torch as th

    th.manual_seed(seed)
    nets = []
    for _ in range(n_experts):
        layers: list[Any] = []
        width = obs_dim
        for h in hidden:
            layers += [th.nn.Linear(width, h), th.nn.Tanh()]
            width = h
        layers.append(th.nn.Linear(width, act_dim))
        nets.append(th.nn.Sequential(*layers))
    return th.nn.ModuleList(nets)


def normaliser(observations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and variance of the data (what :class:`LearnedPolicy` normalises with)."""
    return observations.mean(axis=0), observations.var(axis=0)


def fit_experts(experts: Any, observations: np.ndarray, actions: np.ndarray,
                pick: np.ndarray, epochs: int, weighting: str = "uniform", seed: int = 0,
                batch_size: int = 256, learning_rate: float = 1e-3) -> list[dict[str, float]]:
    """Fit expert ``i`` to the rows with ``pick == i`` (weighted MSE, Adam); ``observations``
    are already normalised. Returns per expert its sample count and unweighted MSE
    (of the clipped mean) before and after."""
    import torch as th

    if not observations.shape[0] == actions.shape[0] == pick.shape[0] or observations.shape[0] == 0:
        raise ValueError(f"phase experts need matching, non-empty data; got {observations.shape[0]} "
                         f"observations, {actions.shape[0]} actions, {pick.shape[0]} phases")
    weights = sample_weights(actions, weighting)
    gen = th.Generator().manual_seed(seed)
    out = []
    for i, net in enumerate(experts):
        rows = np.flatnonzero(pick == i)
        if rows.size == 0:
            out.append({"samples": 0, "mse_before": float("nan"), "mse_after": float("nan")})
            continue
        xt = th.as_tensor(observations[rows], dtype=th.float32)
        yt = th.as_tensor(actions[rows], dtype=th.float32)
        wt = th.as_tensor(weights[rows], dtype=th.float32)[:, None]
        before, after = fit_mean(net, list(net.parameters()), xt, yt, wt, epochs, batch_size,
                                 learning_rate, gen)
        out.append({"samples": int(rows.size), "mse_before": before, "mse_after": after})
    return out


def export_experts(experts: Any, path: Path, manifest: dict[str, Any], mean: np.ndarray,
                   var: np.ndarray, gate: tuple[int, int], clip: float = 10.0) -> Path:
    """Write the experts as ``expert.<i>.pi.<k>`` / ``expert.<i>.action`` tensors with the
    shared normaliser (safetensors) and the manifest (``arch``, ``gate``) beside it."""
    from safetensors.numpy import save_file

    tensors: dict[str, np.ndarray] = {"obs_mean": mean.astype(np.float64),
                                      "obs_var": var.astype(np.float64)}
    for i, net in enumerate(experts):
        linear = [m for m in net if hasattr(m, "weight")]
        for k, layer in enumerate(linear):
            name = f"expert.{i}.action" if k == len(linear) - 1 else f"expert.{i}.pi.{k}"
            tensors[f"{name}.weight"] = layer.weight.detach().cpu().numpy().astype(np.float32)
            tensors[f"{name}.bias"] = layer.bias.detach().cpu().numpy().astype(np.float32)
    with atomic.atomic_path(path) as tmp:
        save_file({k: np.ascontiguousarray(v) for k, v in tensors.items()}, str(tmp))
    manifest = {**manifest, "arch": "phase_experts", "activation": "tanh", "squash": False,
                "clip_obs": clip, "gate": {"block": "phase", "start": gate[0], "stop": gate[1]}}
    atomic.write_json(path.with_suffix(".json"), manifest, indent=2)
    return path


def load_experts(experts: Any, path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Copy the weights of an exported phase-experts file into ``experts`` (same layer sizes)
    and return its normaliser, which the continued run keeps (``--init-from``): the experts
    that get no new samples keep working on the inputs they were fitted to."""
    import torch as th

    from agents.policies.learned import LearnedPolicy

    src = LearnedPolicy(path)
    if src.gate is None or len(src.experts) != len(experts) or src.obs_mean is None \
            or src.obs_var is None:
        raise ValueError(f"--init-from {path}: not a phase-experts file with {len(experts)} "
                         f"experts and a normaliser")
    with th.no_grad():
        for net, (layers, head) in zip(experts, src.experts, strict=True):
            linear = [m for m in net if hasattr(m, "weight")]
            pairs = [*layers, head]
            if [tuple(m.weight.shape) for m in linear] != [w.shape for w, _ in pairs]:
                raise ValueError(f"--init-from {path}: layer sizes {[w.shape for w, _ in pairs]} "
                                 f"differ from the run's {[tuple(m.weight.shape) for m in linear]}")
            for m, (w, b) in zip(linear, pairs, strict=True):
                m.weight.copy_(th.as_tensor(w))
                m.bias.copy_(th.as_tensor(b))
    return np.asarray(src.obs_mean, np.float64), np.asarray(src.obs_var, np.float64)


#: File of a run's imitation data (observations, labels; float32) beside its policy.
DATASET = "dataset.npz"


def save_dataset(run: Path, observations: np.ndarray, actions: np.ndarray) -> Path:
    """Store the run's samples so that a run continuing it (``--init-from``) refits on them too."""
    path = run / DATASET
    with atomic.atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, observations=observations.astype(np.float32),
                            actions=actions.astype(np.float32))
    return path


def load_dataset(weights: Path) -> tuple[np.ndarray, np.ndarray] | None:
    """The samples stored beside ``weights`` by :func:`save_dataset` (None: none stored)."""
    path = Path(weights).parent / DATASET
    if not path.is_file():
        return None
    with np.load(path) as data:
        return (np.asarray(data["observations"], np.float64),
                np.asarray(data["actions"], np.float64))


def hidden_sizes(cfg: Any) -> list[int]:
    """The experts' hidden layers: ``--ppo policy_kwargs.net_arch`` (its ``pi``) or 64, 64."""
    arch = cfg.ppo.get("policy_kwargs", {}).get("net_arch", [64, 64])
    sizes = arch.get("pi", [64, 64]) if isinstance(arch, dict) else arch
    return [int(h) for h in sizes]


def train_phase_experts(cfg: Any, argv: list[str] | None = None) -> dict[str, Any]:
    """Imitation + DAgger of one MLP per phase for ``cfg`` (a :class:`baselines.train.config.TrainConfig`
    with ``policy_arch='phase_experts'``); returns the manifest written beside the weights."""
    import torch
    from tqdm import tqdm

    from agents.policies.learned import LearnedPolicy
    from baselines.train.legs import begin_leg, finish_leg
    from baselines.train.records import platform_info, step_counts
    from baselines.train.sb3 import evaluate_success

    torch.set_num_threads(1)
    t_start = time.perf_counter()
    run = cfg.run_dir
    if (run / "policy.safetensors").exists():
        raise FileExistsError(f"run directory {run} already holds a policy: choose a new --out")
    run.mkdir(parents=True, exist_ok=True)
    atomic.write_json(run / "config.json", asdict(cfg), indent=2, default=str)
    command = "cobot " + " ".join(shlex.quote(a) for a in (argv or sys.argv[1:]))
    begin_leg(run, command, 0, resume=False)
    gate = gate_columns(cfg.task, cfg.env_config)
    variant = cfg.bc_variant or None
    bar = tqdm(total=cfg.bc_episodes * (1 + cfg.dagger_iterations),
               desc=f"phase experts {cfg.task}: scripted demos", unit="ep")
    first = demo_seed(cfg.seed)
    obs, act, scripted = collect(cfg.task, cfg.env_config, cfg.bc_episodes, seed=first,
                                 variant=variant, bar=bar, noise=cfg.bc_noise)
    earlier = load_dataset(Path(cfg.init_from)) if cfg.init_from else None
    if earlier is not None:  # the continued run's samples are refitted too (no forgetting)
        obs, act = np.concatenate([earlier[0], obs]), np.concatenate([earlier[1], act])
    experts = build_experts(gate[1] - gate[0], obs.shape[1], act.shape[1], hidden_sizes(cfg),
                            cfg.seed)
    frozen: tuple[np.ndarray, np.ndarray] | None = None
    source: dict[str, Any] = {}
    if cfg.init_from:
        frozen = load_experts(experts, Path(cfg.init_from))
        src = json.loads(Path(cfg.init_from).with_suffix(".json").read_text())
        # the run it continues, and that run's own source: the whole chain of commands
        source = {"weights": str(cfg.init_from),
                  **{k: src[k] for k in ("command", "history", "wall_time_total_s",
                                         "success_rate", "init_from") if k in src}}
    weights = run / "policy.safetensors"
    base = {"task": cfg.task, "algo": "imitation", "backend": "torch", "command": command,
            "config": asdict(cfg), "seed": cfg.seed, **step_counts(0, 0),
            **({"init_from": source} if source else {})}

    def refit(k: int) -> dict[str, Any]:
        mean, var = frozen if frozen is not None else normaliser(obs)
        pick = np.argmax(obs[:, gate[0]:gate[1]], axis=1)
        fit = fit_experts(experts, normalise_observations(obs, mean, var, 10.0), act, pick, cfg.bc_epochs,
                          cfg.bc_weighting, seed=cfg.seed + k)
        export_experts(experts, weights, base, mean, var, gate)
        return {"samples": int(obs.shape[0]), "experts": fit}

    bar.set_description(f"phase experts {cfg.task}: fit")
    record: dict[str, Any] = {"episodes": cfg.bc_episodes, "variant": variant,
                              "weighting": cfg.bc_weighting, "noise": cfg.bc_noise,
                              "scripted_success": scripted, "bc_samples": int(obs.shape[0]),
                              **refit(0), "dagger": []}
    for k in range(cfg.dagger_iterations):
        bar.set_description(f"phase experts {cfg.task}: DAgger {k + 1}/{cfg.dagger_iterations}")
        o, a, learner = collect(cfg.task, cfg.env_config, cfg.bc_episodes,
                                seed=first + (k + 1) * cfg.bc_episodes,
                                actor=LearnedPolicy(weights), variant=variant, bar=bar)
        obs, act = np.concatenate([obs, o]), np.concatenate([act, a])
        bar.set_description(f"phase experts {cfg.task}: fit {k + 1}/{cfg.dagger_iterations}")
        record["dagger"].append({"learner_success": learner, **refit(k + 1)})
    bar.close()
    record["samples"] = int(obs.shape[0])
    record["carried_samples"] = 0 if earlier is None else int(earlier[0].shape[0])
    save_dataset(run, obs, act)
    wall = time.perf_counter() - t_start
    record["wall_time_s"] = wall
    manifest: dict[str, Any] = {**base, "wall_time_s": wall, "platform": platform_info(),
                                "resumed_from": None, "behaviour_cloning": record}
    mean, var = frozen if frozen is not None else normaliser(obs)
    export_experts(experts, weights, manifest, mean, var, gate)
    manifest["success_rate"] = evaluate_success(cfg.task, cfg.env_config, LearnedPolicy(weights),
                                               cfg.eval_episodes)
    manifest["history"] = finish_leg(run, 0, wall, manifest["success_rate"], stopped=False)
    # the chain's wall time: this run plus the runs it continues
    manifest["wall_time_total_s"] = wall + float(source.get("wall_time_total_s", 0.0))
    export_experts(experts, weights, manifest, mean, var, gate)
    return manifest
