"""``cobot train --init-from WEIGHTS``: start a PPO actor from exported weights.

Curriculum by transfer: a policy trained on an easier configuration (one
robot, no neighbours) becomes the starting actor of a harder one (four
robots with ``k`` neighbours in the observation). Inputs are matched by the
observation's *named slices* (:attr:`CobotParallelEnv.observation_slices`):
a slice present in both with the same size keeps its weights and its
normalisation statistics; a slice that grew (the ``neighbors`` block of a
two-robot source, one neighbour, in a four-robot run with three, nearest
first) keeps them on its leading columns; a slice that is new (or shrank) gets zero
input weights, so the warm-started actor at first ignores it and behaves
exactly like the source policy on the inputs they share. The critic starts
fresh. Only safetensors (no pickle) are read, through :class:`LearnedPolicy`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from agents.policies.learned import LearnedPolicy, WeightsError

#: Count given to the copied observation statistics: large enough that the first
#: batches do not swamp them, small enough that new inputs' statistics settle quickly.
STATS_COUNT = 1e4


def source_slices(policy: LearnedPolicy) -> dict[str, slice]:
    """Observation slices of the configuration ``policy`` was trained on (from its manifest)."""
    from cobot_envs import registry

    cfg = policy.manifest.get("config") or {}
    task = policy.manifest.get("task")
    if task not in registry.TASKS:
        raise WeightsError(f"manifest of {policy.path} names no registered task (task={task!r})")
    env = registry.parallel_env(task, **dict(cfg.get("env_config") or {}))
    try:
        return dict(env.observation_slices)
    finally:
        env.close()


def column_map(target: dict[str, slice], source: dict[str, slice]
               ) -> tuple[np.ndarray, np.ndarray, list[str], list[str]]:
    """Target and source observation columns of the slices both share (same name; a slice
    that grew shares its leading ``len(source slice)`` columns), the names of the target
    slices that start from zero weights, and those that grew."""
    tgt: list[int] = []
    src: list[int] = []
    new: list[str] = []
    grown: list[str] = []
    for name, sl in target.items():
        other = source.get(name)
        size, theirs = sl.stop - sl.start, 0 if other is None else other.stop - other.start
        if other is not None and 0 < theirs <= size:
            tgt += range(sl.start, sl.start + theirs)
            src += range(other.start, other.stop)
            if theirs < size:
                grown.append(name)
        elif size > 0:
            new.append(name)
    return np.array(tgt, dtype=int), np.array(src, dtype=int), new, grown


def warm_start(model: Any, vec_normalize: Any, weights: str | Path,
               target_slices: dict[str, slice]) -> dict[str, Any]:
    """Copy the actor in ``weights`` into SB3 PPO ``model`` (and its observation statistics
    into ``vec_normalize``); returns what was done, for the manifest.

    Raises:
        WeightsError: The file is not a tanh PPO actor, or its hidden layers differ from
            the model's.
    """
    import torch

    src = LearnedPolicy(weights)
    if len(src.experts) != 1:
        raise WeightsError(f"--init-from {src.path}: a {src.manifest.get('arch')!r} file "
                           f"({len(src.experts)} experts) cannot start one PPO actor; "
                           "continue it with --policy-arch phase_experts --init-from")
    if src.squash or src.manifest.get("activation", "tanh") != "tanh":
        raise WeightsError(f"--init-from {src.path}: only PPO (tanh, unsquashed) actors can "
                           f"start a PPO run")
    hidden = [m for m in model.policy.mlp_extractor.policy_net if hasattr(m, "weight")]
    shapes = [tuple(m.weight.shape) for m in hidden]
    theirs = [w.shape for w, _ in src.layers]
    if len(shapes) != len(theirs) or any(a[0] != b[0] for a, b in zip(shapes, theirs)) \
            or any(a != b for a, b in zip(shapes[1:], theirs[1:])):
        raise WeightsError(f"--init-from {src.path}: hidden layers {theirs} do not match the "
                           f"new policy's {shapes}")
    tgt_cols, src_cols, new, grown = column_map(target_slices, source_slices(src))
    obs_dim = shapes[0][1]
    with torch.no_grad():
        first = np.zeros((shapes[0][0], obs_dim))
        first[:, tgt_cols] = src.layers[0][0][:, src_cols]
        hidden[0].weight.copy_(torch.as_tensor(first, dtype=hidden[0].weight.dtype))
        hidden[0].bias.copy_(torch.as_tensor(src.layers[0][1]))
        for layer, (w, b) in zip(hidden[1:], src.layers[1:]):
            layer.weight.copy_(torch.as_tensor(w))
            layer.bias.copy_(torch.as_tensor(b))
        head = model.policy.action_net
        head.weight.copy_(torch.as_tensor(src.head[0]))
        head.bias.copy_(torch.as_tensor(src.head[1]))
    if vec_normalize is not None and src.obs_mean is not None and src.obs_var is not None:
        rms = vec_normalize.obs_rms
        mean, var = np.zeros(obs_dim), np.ones(obs_dim)
        mean[tgt_cols] = src.obs_mean[src_cols]
        var[tgt_cols] = src.obs_var[src_cols]
        rms.mean, rms.var, rms.count = mean, var, STATS_COUNT
        vec_normalize.clip_obs = src.clip_obs
    return {"weights": str(src.path), "command": src.manifest.get("command"),
            "timesteps": src.manifest.get("timesteps"),
            "success_rate": src.manifest.get("success_rate"),
            # the source's own cost and recipe: the pipeline's wall time is both runs'
            "wall_time_total_s": src.manifest.get("wall_time_total_s",
                                                  src.manifest.get("wall_time_s")),
            "behaviour_cloning": src.manifest.get("behaviour_cloning"),
            "copied_inputs": int(len(tgt_cols)), "new_slices": new, "grown_slices": grown}
