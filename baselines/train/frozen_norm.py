"""``cobot train --freeze-obs-norm``: keep the observation statistics an actor was fitted with.

``VecNormalize`` keeps updating its observation mean and variance while PPO
trains. After ``--bc-episodes`` (statistics set from the demonstrations) or
``--init-from`` (statistics copied from the source), that drift changes the
input of the very actor PPO is meant to fine-tune (what that costs a 4-robot
navigation imitation: docs/learning.md#shipped-weights). With
:func:`freeze_observation_statistics` the statistics stay as they were; the
return statistics that scale the reward keep updating.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.running_mean_std import RunningMeanStd


class FrozenRunningMeanStd(RunningMeanStd):
    """A :class:`RunningMeanStd` whose ``update`` does nothing. Checkpoints store the
    statistics as safetensors (:mod:`baselines.train.checkpoints`), never this object; a
    ``--resume`` of a ``--freeze-obs-norm`` run freezes the loaded statistics again."""

    def update(self, arr: np.ndarray) -> None:
        """Keep the statistics."""


def freeze_observation_statistics(vec_normalize: Any) -> None:
    """Replace ``vec_normalize.obs_rms`` by a frozen copy with the same mean, variance and
    count."""
    rms = vec_normalize.obs_rms
    if isinstance(rms, FrozenRunningMeanStd):
        return
    frozen = FrozenRunningMeanStd(shape=rms.mean.shape)
    frozen.mean, frozen.var, frozen.count = rms.mean.copy(), rms.var.copy(), rms.count
    vec_normalize.obs_rms = frozen
