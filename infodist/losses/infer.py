"""InFeR, the "Capacity" baseline (Lyle et al. 2022; re-implementation timoklein/infer).

k linear heads read the critic's penultimate features phi (``critic_features``) and are
regressed onto beta times what a frozen copy of the *initial* network (features and heads)
outputs, which keeps phi from collapsing onto few directions. The heads live in this loss
module, so the model that transfers never contains them.
"""

from __future__ import annotations

import copy

import torch
from tensordict import TensorDictBase
from torch import nn
from torchrl.modules import ActorValueOperator
from torchrl.objectives import LossModule

from infodist.loop.models import FEATURES_KEY, HIDDEN, OBS_KEY
from infodist.loop.ppo import PPOConfig, make_ppo_loss


def frozen_copy(module: nn.Module) -> nn.Module:
    """A copy that never trains: no gradients, so the optimiser leaves it unchanged."""
    clone = copy.deepcopy(module)
    clone.requires_grad_(False)
    return clone


def infer_penalty(
    predictions: torch.Tensor, initial_predictions: torch.Tensor, beta: float, alpha: float
) -> torch.Tensor:
    """``alpha * E_x sum_i (g_i(phi(x)) - beta * g_i0(phi_0(x)))^2`` over a [N, k] batch.

    Summed over the k heads (timoklein/infer averages them instead: its alpha is k times ours).
    """
    error = predictions - beta * initial_predictions.detach()
    return alpha * error.pow(2).sum(-1).mean()


class InFeRLoss(LossModule):
    """torch-ac's ClipPPOLoss plus ``loss_infer`` on the critic's penultimate layer."""

    def __init__(
        self,
        model: ActorValueOperator,
        ppo: PPOConfig,
        k: int = 10,
        beta: float = 100.0,
        alpha: float = 0.1,
    ) -> None:
        super().__init__()
        self.ppo = make_ppo_loss(model, ppo)
        self.features = model.get_value_operator()
        self.heads = nn.Linear(HIDDEN, k)
        self.initial_features = frozen_copy(self.features)
        self.initial_heads = frozen_copy(self.heads)
        self.beta = beta
        self.alpha = alpha

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        out = self.ppo(tensordict)
        obs = tensordict.select(OBS_KEY)
        predictions = self.heads(self.features(obs.clone(False)).get(FEATURES_KEY))
        with torch.no_grad():
            phi_0 = self.initial_features(obs.clone(False)).get(FEATURES_KEY)
            initial_predictions = self.initial_heads(phi_0)
        out.set(
            "loss_infer", infer_penalty(predictions, initial_predictions, self.beta, self.alpha)
        )
        return out


def make_infer_loss(
    model: ActorValueOperator, ppo: PPOConfig, k: int = 10, beta: float = 100.0, alpha: float = 0.1
) -> InFeRLoss:
    """``cfg.method.loss`` factory of the ``capacity`` method (Lyle et al.'s k, beta, alpha)."""
    return InFeRLoss(model, ppo, k=k, beta=beta, alpha=alpha)


__all__ = ["InFeRLoss", "frozen_copy", "infer_penalty", "make_infer_loss"]
