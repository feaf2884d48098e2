"""A BenchMARL run's frozen observation normaliser (``--marl obs_norm=true``).

BenchMARL feeds the actor and the critic raw observations; the suite's are in metres in
the station frame (a robot's own position is about 8-10 m along the module), which
saturates a tanh network's first layer. SB3 runs normalise with ``VecNormalize``; a
BenchMARL run with ``obs_norm`` gets the same map, frozen: the mean and variance of the
observation rows and of the critic's ``state`` rows over random-action episodes played
before training (:func:`observation_statistics`; seeds
:data:`~baselines.common.seeds.OBSERVATION_STATISTICS_SEED` + ``seed *``
:data:`~baselines.common.seeds.DEMONSTRATION_STRIDE`), each variance at least
:data:`VARIANCE_FLOOR` (a feature that never moved in those episodes, e.g. a neighbour's
valid flag, maps to a bounded value rather than a huge one). The adapter
(:class:`~baselines.marl.env.CobotTorchEnv`) applies
:func:`agents.policies.learned.normalise_observations` (the formula of SB3's
``VecNormalize`` and of :class:`~agents.policies.learned.LearnedPolicy`, clip
:data:`baselines.marl.env.CLIP`), the statistics are stored in ``RUN/obs_statistics.safetensors`` (a resumed
run reads them back) and the exported actor carries the observation half as ``obs_mean`` /
``obs_var``, so ``cobot evaluate`` normalises exactly as training did.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from cobot_envs import atomic

#: Smallest variance kept (std 0.1 in the feature's units).
VARIANCE_FLOOR = 1e-2
#: The keys of the statistics: actor observation rows and critic state rows.
KEYS: tuple[str, ...] = ("obs_mean", "obs_var", "state_mean", "state_var")
#: The statistics file of a run directory.
FILE = "obs_statistics.safetensors"


def observation_statistics(task: str, env_config: dict[str, Any], seed: int,
                           num_envs: int = 8, steps: int = 400) -> dict[str, np.ndarray]:
    """Mean and variance (floored) of the observation and state rows that ``num_envs`` envs
    of ``task`` give over ``steps`` steps of uniform random actions (ended worlds reset),
    the first reset with ``seed`` (env b: ``seed + b``), float32."""
    import torch

    from baselines.marl.env import GROUP, CobotTorchEnv

    env = CobotTorchEnv(task, env_config, num_envs=num_envs, seed=seed)
    try:
        torch.manual_seed(seed)
        data = env.rollout(steps, break_when_any_done=False)
    finally:
        env.close()
    obs = data.get((GROUP, "observation")).reshape(-1, env.obs_dim).double().numpy()
    state = data.get("state").reshape(-1, env.state_dim).double().numpy()
    out: dict[str, np.ndarray] = {}
    for name, rows in (("obs", obs), ("state", state)):
        out[f"{name}_mean"] = rows.mean(axis=0).astype(np.float32)
        out[f"{name}_var"] = np.maximum(rows.var(axis=0), VARIANCE_FLOOR).astype(np.float32)
    return out


def save_statistics(run: Path, stats: dict[str, np.ndarray]) -> Path:
    """Write ``stats`` to ``run / FILE`` (atomically)."""
    from safetensors.numpy import save_file

    path = run / FILE
    with atomic.atomic_path(path) as tmp:
        save_file({k: np.ascontiguousarray(stats[k]) for k in KEYS}, str(tmp))
    return path


def load_statistics(run: Path) -> dict[str, np.ndarray]:
    """The statistics of ``run / FILE``; ValueError naming the file when it is missing or
    lacks a key."""
    from safetensors.numpy import load_file

    path = run / FILE
    if not path.is_file():
        raise ValueError(f"{path}: no observation statistics (the run was started with "
                         f"obs_norm=true; its {FILE} is missing)")
    stats = load_file(str(path))
    missing = [k for k in KEYS if k not in stats]
    if missing:
        raise ValueError(f"{path}: lacks {missing}")
    return stats
