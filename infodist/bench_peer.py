"""The torch-ac side of the benchmark: rl-starter-files' ACModel interface on our network.

torch-ac ships the PPO algorithm but not the model; rl-starter-files' ``ACModel`` is the
same conv encoder with separate actor and critic heads, so we expose ours through
torch-ac's ``ACModel`` interface (``forward(obs) -> (dist, value)``).
"""

from __future__ import annotations

import numpy as np
import torch
import torch_ac
from torch import nn

from infodist.models import ConvEncoder, mlp_head


def preprocess_images(obss, device=None) -> torch.Tensor:
    """rl-starter-files' image preprocessing: stack to one array, then one tensor."""
    return torch.tensor(np.array(obss), device=device)


class TorchAcModel(nn.Module, torch_ac.ACModel):
    def __init__(self, obs_shape: tuple[int, int, int], num_actions: int) -> None:
        super().__init__()
        self.encoder = ConvEncoder(obs_shape)
        self.actor = mlp_head(self.encoder.out_dim, num_actions)
        self.critic = mlp_head(self.encoder.out_dim, 1)

    def forward(self, obs: torch.Tensor):
        x = self.encoder(obs)
        dist = torch.distributions.Categorical(logits=torch.log_softmax(self.actor(x), dim=1))
        return dist, self.critic(x).squeeze(1)
