"""The torch-ac side of the benchmark: rl-starter-files' ``ACModel``, as its users run it.

torch-ac ships the PPO algorithm but not the model; rl-starter-files' ``ACModel`` is
the conv stack below (``nn.Conv2d`` on channels-first images) with separate actor and
critic heads, behind torch-ac's ``ACModel`` interface (``forward(obs) -> (dist, value)``).
It deliberately does not reuse our encoder, whose im2col forward is part of what the
benchmark measures.
"""

from __future__ import annotations

import numpy as np
import torch
import torch_ac
from torch import nn

from infodist.loop.models import mlp_head


def preprocess_images(obss, device=None) -> torch.Tensor:
    """rl-starter-files' image preprocessing: stack to one array, then one tensor."""
    return torch.tensor(np.array(obss), device=device)


class TorchAcModel(nn.Module, torch_ac.ACModel):
    def __init__(self, obs_shape: tuple[int, int, int], num_actions: int) -> None:
        super().__init__()
        self.image_conv = nn.Sequential(
            nn.Conv2d(3, 16, (2, 2)),
            nn.ReLU(),
            nn.MaxPool2d((2, 2)),
            nn.Conv2d(16, 32, (2, 2)),
            nn.ReLU(),
            nn.Conv2d(32, 64, (2, 2)),
            nn.ReLU(),
        )
        n, m = obs_shape[0], obs_shape[1]
        embedding_size = ((n - 1) // 2 - 2) * ((m - 1) // 2 - 2) * 64
        self.actor = mlp_head(embedding_size, num_actions)
        self.critic = mlp_head(embedding_size, 1)

    def forward(self, obs: torch.Tensor):
        x = obs.transpose(1, 3).transpose(2, 3).float()
        x = self.image_conv(x).reshape(x.shape[0], -1)
        dist = torch.distributions.Categorical(logits=torch.log_softmax(self.actor(x), dim=1))
        return dist, self.critic(x).squeeze(1)
