"""Centralised critic for shared multi-robot PPO (SB3): the actor sees its own robot's
observation, the critic also the env's global ``state()``.

SB3's ``ActorCriticPolicy`` gives actor and critic separate feature extractors
when ``share_features_extractor=False``, but both read the same observation
and feed networks of one input size. So each slot's observation is
``[own observation, state()]`` (:class:`baselines.train.shared_vec_env.SharedPolicyVecEnv`
with ``central_state=True``) and the actor's extractor masks the state part
to zero: the actor is a function of its own observation only (the masked
inputs carry no gradient), which is what is exported and run decentralised
at evaluation (:func:`agents.policies.learned.export_sb3` keeps the first
``actor_dim`` inputs).
"""

from __future__ import annotations

from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor


class ActorSlice(BaseFeaturesExtractor):
    """The observation with every entry from ``actor_dim`` on set to zero (same size)."""

    def __init__(self, observation_space: spaces.Box, actor_dim: int) -> None:
        size = int(observation_space.shape[0])
        super().__init__(observation_space, size)
        mask = th.zeros(size)
        mask[:actor_dim] = 1.0
        self.register_buffer("mask", mask)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        """Mask the critic-only inputs."""
        return observations * self.mask


class CentralCriticPolicy(ActorCriticPolicy):
    """PPO policy whose critic sees ``[observation, state]`` and whose actor sees only
    the first ``actor_dim`` entries (its own observation).

    Args:
        actor_dim: Size of the robot's own observation (the actor's input).
        *args, **kwargs: As :class:`ActorCriticPolicy` (``share_features_extractor`` is
            forced to False).
    """

    def __init__(self, *args: Any, actor_dim: int, **kwargs: Any) -> None:
        object.__setattr__(self, "actor_dim", int(actor_dim))
        kwargs["share_features_extractor"] = False
        super().__init__(*args, **kwargs)

    def make_features_extractor(self) -> BaseFeaturesExtractor:
        """The first extractor built is the actor's (masked), the second the critic's."""
        if "pi_features_extractor" not in self._modules:
            return ActorSlice(self.observation_space, self.actor_dim)  # type: ignore[arg-type]
        return super().make_features_extractor()
