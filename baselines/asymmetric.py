"""Asymmetric actor-critic for SB3's PPO: the critic reads observation entries the actor may not.

A value function is a training-time device: it may know what the deployed policy cannot, such
as the simulator's true state, the mass of an object the policy does not see or the episode's
rotor lag (the env's ``observation.privileged`` entries, ``priv_*``), and a critic that knows
them explains the returns better, so the actor's advantages are less noisy ("Learning to Fly
in Seconds", Eschmann et al. 2023; Pinto et al. 2018). The hyperparameter ``critic_only``
(``fnmatch`` patterns over the observation names, like ``normalize_passthrough``) chooses the
entries; :class:`AsymmetricActorCriticPolicy` zeroes them on the actor's path, so the action
never depends on them (tested), while the critic reads the whole observation. The env still
computes them at evaluation, where the actor ignores them.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor


class ActorView(BaseFeaturesExtractor):
    """The flattened observation with the entries at ``hidden`` set to zero."""

    def __init__(self, observation_space: gym.Space, hidden: Sequence[int]) -> None:
        n = int(np.prod(observation_space.shape))
        super().__init__(observation_space, n)
        keep = torch.ones(n)
        keep[list(hidden)] = 0.0
        self.keep: torch.Tensor
        self.register_buffer("keep", keep)

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return torch.flatten(observations, start_dim=1) * self.keep


class AsymmetricActorCriticPolicy(ActorCriticPolicy):
    """``MlpPolicy`` whose actor does not see the observation entries at ``critic_only``."""

    def __init__(self, *args: Any, critic_only: Sequence[int] = (), **kwargs: Any) -> None:
        # The actor and the critic need feature extractors of their own.
        kwargs["share_features_extractor"] = False
        super().__init__(*args, **kwargs)
        n = int(np.prod(self.observation_space.shape))  # type: ignore[arg-type]
        hidden = sorted({int(i) for i in critic_only})
        if not hidden or hidden[0] < 0 or hidden[-1] >= n:
            raise ValueError(f"critic_only: indices must be a non-empty subset of 0..{n - 1}, got {list(critic_only)}")
        self.critic_only = hidden
        # Parameter-free, so the optimizer that `_build` made is unaffected by the swap.
        self.pi_features_extractor = ActorView(self.observation_space, hidden)
        self.features_extractor = self.pi_features_extractor

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data["critic_only"] = self.critic_only
        return data
