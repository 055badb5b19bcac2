"""The MiniGrid actor-critic of torch-ac / rl-iter, as TorchRL modules.

Conv encoder shared by a policy head and a value head; the value head's 64-d tanh layer
is written to ``critic_features`` because the feature-rank analysis and InFeR read it.
"""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.modules import ActorValueOperator, ProbabilisticActor

OBS_KEY = "observation"
EMBED_KEY = "embedding"
LOGITS_KEY = "logits"
FEATURES_KEY = "critic_features"
VALUE_KEY = "state_value"
HIDDEN = 64


class ConvEncoder(nn.Module):
    """Conv(3,16,2)-ReLU-MaxPool2-Conv(16,32,2)-ReLU-Conv(32,64,2)-ReLU on raw cell values."""

    def __init__(self, obs_shape: tuple[int, int, int]) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.Conv2d(3, 16, 2),
            nn.ReLU(),
            nn.MaxPool2d(2),
            nn.Conv2d(16, 32, 2),
            nn.ReLU(),
            nn.Conv2d(32, 64, 2),
            nn.ReLU(),
            nn.Flatten(),
        )
        with torch.no_grad():
            self.out_dim = self.net(torch.zeros(1, 3, obs_shape[0], obs_shape[1])).shape[-1]

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        # [..., H, W, C] uint8 -> [N, C, H, W] float; cell values stay unnormalised (torch-ac).
        batch = obs.shape[:-3]
        x = obs.reshape(-1, *obs.shape[-3:]).permute(0, 3, 1, 2).float()
        return self.net(x).reshape(*batch, self.out_dim)


def mlp_head(in_dim: int, out_dim: int) -> nn.Sequential:
    """Linear-Tanh-Linear, the torch-ac actor/critic head."""
    return nn.Sequential(nn.Linear(in_dim, HIDDEN), nn.Tanh(), nn.Linear(HIDDEN, out_dim))


def make_actor_critic(obs_shape: tuple[int, int, int], num_actions: int) -> ActorValueOperator:
    """Shared encoder + categorical policy + value; ``critic_features`` exposed."""
    encoder = ConvEncoder(obs_shape)
    common = TensorDictModule(encoder, in_keys=[OBS_KEY], out_keys=[EMBED_KEY])
    actor_head = TensorDictModule(
        mlp_head(encoder.out_dim, num_actions), in_keys=[EMBED_KEY], out_keys=[LOGITS_KEY]
    )
    policy = ProbabilisticActor(
        actor_head,
        in_keys=[LOGITS_KEY],
        out_keys=["action"],
        distribution_class=torch.distributions.Categorical,
        return_log_prob=True,
        log_prob_key="action_log_prob",
    )
    critic_mlp = mlp_head(encoder.out_dim, 1)
    value = TensorDictSequential(
        TensorDictModule(critic_mlp[:2], in_keys=[EMBED_KEY], out_keys=[FEATURES_KEY]),
        TensorDictModule(critic_mlp[2:], in_keys=[FEATURES_KEY], out_keys=[VALUE_KEY]),
    )
    return ActorValueOperator(common, policy, value)


def policy_networks(model: ActorValueOperator) -> tuple[nn.Module, nn.Module]:
    """The plain ``nn.Module`` encoder and actor head, for loops that skip TensorDicts."""
    found: dict[str, nn.Module] = {}
    for module in model.modules():
        if isinstance(module, TensorDictModule) and len(module.out_keys) == 1:
            found.setdefault(module.out_keys[0], module.module)
    return found[EMBED_KEY], found[LOGITS_KEY]
