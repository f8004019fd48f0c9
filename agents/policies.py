"""A small feature extractor for the pixel env (``CTROCT-Image-v1``), imported by its models.

:class:`SmallCNN` adds two coordinate channels to the input (CoordConv, Liu et al., NeurIPS
2018: position is what the task is about) and has three stride-2 convolutions, a flatten and one
linear layer: 36 k parameters with 8 channels, so a saved PPO model stays under 1 MB, and about
0.3 ms per sample forward + backward on one CPU thread. Importing this module imports torch:
only trained-model code does.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import torch
from stable_baselines3.common.policies import ActorCriticCnnPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn


class SmallCNN(BaseFeaturesExtractor):
    """Three stride-2 conv layers with two coordinate channels (CoordConv), flatten, linear."""

    def __init__(
        self, observation_space: gym.spaces.Box, features_dim: int = 64, channels: int = 16
    ) -> None:
        super().__init__(observation_space, features_dim)
        n_in, height, width = observation_space.shape
        ys, xs = torch.meshgrid(
            torch.linspace(-1.0, 1.0, height), torch.linspace(-1.0, 1.0, width), indexing="ij"
        )
        self.register_buffer("coords", torch.stack([xs, ys])[None], persistent=False)
        self.cnn = nn.Sequential(
            nn.Conv2d(n_in + 2, channels, 5, stride=2, padding=2),
            nn.ReLU(),
            nn.Conv2d(channels, 2 * channels, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(2 * channels, channels, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Flatten(),
        )
        with torch.no_grad():
            n_flat = self.cnn(torch.zeros(1, n_in + 2, height, width)).shape[1]
        self.head = nn.Sequential(nn.Linear(n_flat, features_dim), nn.ReLU())

    def encode(self, observations: torch.Tensor) -> torch.Tensor:
        coords = self.coords.expand(observations.shape[0], -1, -1, -1)
        return self.cnn(torch.cat([observations, coords], dim=1))

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return self.head(self.encode(observations))


class SmallCNNPolicy(ActorCriticCnnPolicy):
    """SB3's ``CnnPolicy`` with :class:`SmallCNN` as its default feature extractor.

    A config names it ``policy: ctr_oct_env.agents.policies.SmallCNNPolicy``, which rl-zoo3
    imports by name (it cannot import a class named inside ``policy_kwargs``); the network is
    the one ``CnnPolicy`` with ``features_extractor_class=SmallCNN`` builds.
    """

    def __init__(self, *args: Any, features_extractor_class: type = SmallCNN, **kwargs: Any):
        super().__init__(*args, features_extractor_class=features_extractor_class, **kwargs)
