"""TorchRL's ClipPPOLoss with its forward computed on plain tensors.

Per 256-frame minibatch, ClipPPOLoss's forward and backward cost 4.29 ms on one core, of
which the networks are 2.50 ms (``scripts/bench_loss.py``, docs/benchmarks.md); much of the
rest is generic plumbing: a TensorDict clone, the actor's TensorDict sequence, a
``Categorical`` built with argument validation, a host sync checking the entropy is finite.
This path costs 3.75 ms. ``TensorClipPPOLoss`` is
a ``ClipPPOLoss`` (the same constructor, parameters, state-dict keys, coefficients and
``set_keys``) whose forward calls the actor-critic's four plain networks and writes every
entry ClipPPOLoss's forward writes, from the same operations: outputs and gradients equal
ClipPPOLoss's bit for bit (``tests/test_tensor_loss.py``). Where a loss is configured beyond
what that path computes (functional parameters, a target actor, an importance-ratio cap,
per-head entropy coefficients, separate losses, advantage normalisation by a ``ValueNorm``,
no advantage in the batch), the forward is ClipPPOLoss's own.
"""

from __future__ import annotations

from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import dispatch
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.utils import distance_loss

from infodist.loop.models import ActorCriticNetworks, categorical_log_pmf


class TensorClipPPOLoss(ClipPPOLoss):
    """``ClipPPOLoss`` for a categorical actor-critic, its forward on plain tensors.

    ``networks`` are the actor-critic's plain modules (``actor_critic_networks``); they
    hold the same parameters ClipPPOLoss registers through ``actor_network`` and
    ``critic_network``, kept outside the module tree so nothing is registered twice.
    """

    def __init__(self, *args: Any, networks: ActorCriticNetworks | None, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.__dict__["_networks"] = networks  # not a submodule: no second parameter path

    def tensor_path(self, tensordict: TensorDictBase) -> bool:
        """Whether this forward computes on tensors; otherwise ClipPPOLoss's runs."""
        return (
            self._networks is not None
            and not self.functional
            and not self.delay_actor
            and not self.separate_losses
            and self.max_importance_ratio is None
            and self.advantage_norm is None
            and self._entropy_coeff_map is None
            and self.tensor_keys.advantage in tensordict.keys()  # noqa: SIM118
        )

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        if not self.tensor_path(tensordict):
            return super().forward(tensordict)
        keys, nets = self.tensor_keys, self._networks
        advantage = self._maybe_normalize_advantage(
            tensordict.get(keys.advantage), tensordict, update_norm=False
        )
        embedding = nets.encoder(tensordict.get(nets.obs_key))
        # Categorical(logits=...)'s normalised logits, log_prob and entropy.
        log_pmf = categorical_log_pmf(nets.actor_head(embedding), "TensorClipPPOLoss")
        action = tensordict.get(keys.action).long().unsqueeze(-1)
        log_prob = log_pmf.gather(-1, action).squeeze(-1)
        prev_log_prob = tensordict.get(keys.sample_log_prob)
        if prev_log_prob.requires_grad:
            raise RuntimeError(f"tensordict stored {keys.sample_log_prob} requires grad.")

        log_weight = (log_prob - prev_log_prob).unsqueeze(-1)
        if advantage.shape != log_weight.shape:
            raise ValueError(
                f"TensorClipPPOLoss: advantage of shape {tuple(advantage.shape)} for "
                f"log-weights of shape {tuple(log_weight.shape)}; expected the same shape "
                "(one advantage per action, with a trailing dim of 1)"
            )
        kl_approx = (prev_log_prob - log_prob).unsqueeze(-1)
        with torch.no_grad():  # ESS, for logging, over dim 0 as ClipPPOLoss computes it
            lw = log_weight.squeeze(-1)
            ess = (2 * lw.logsumexp(0) - (2 * lw).logsumexp(0)).exp()
        gain1 = log_weight.exp() * advantage
        log_weight_clip = log_weight.clamp(*self._clip_bounds)
        clip_fraction = (log_weight_clip != log_weight).to(log_weight.dtype).mean()
        gain2 = log_weight_clip.exp() * advantage
        gain = torch.stack([gain1, gain2], -1).min(dim=-1).values
        out = TensorDict({"loss_objective": -gain})
        out.set("clip_fraction", clip_fraction)
        out.set("kl_approx", kl_approx.detach().mean())
        if self.entropy_bonus:
            clamped = log_pmf.clamp(min=torch.finfo(log_pmf.dtype).min)
            entropy = -(clamped * torch.softmax(log_pmf, dim=-1)).sum(-1).unsqueeze(-1)
            out.set("entropy", entropy.detach().mean())
            out.set("loss_entropy", -self.entropy_coeff * entropy)
        if self._has_critic:
            state_value = nets.critic_value(nets.critic_features(embedding))
            self._critic_entries(tensordict, state_value, out)
        out.set("ESS", ess / log_weight.shape[0])
        with torch.no_grad():
            ratio = log_weight.exp()
            out.set("max_ratio", ratio.max())
            out.set("mean_ratio", ratio.mean())
        return out.named_apply(
            lambda name, value: (
                self._reduce_loss(value, tensordict).squeeze(-1)
                if name.startswith("loss_")
                else value
            ),
        )

    def _critic_entries(
        self, tensordict: TensorDictBase, state_value: torch.Tensor, out: TensorDictBase
    ) -> None:
        """``loss_critic`` (clipped around the stored value), its clip fraction and the
        explained variance, as ClipPPOLoss's ``loss_critic`` writes them."""
        keys = self.tensor_keys
        target = tensordict.get(keys.value_target)
        loss_value = distance_loss(target, state_value, loss_function=self.loss_critic_type)
        if self.clip_value:
            old_value = tensordict.get(keys.value)
            pre_clipped = state_value - old_value
            clipped = pre_clipped.clamp(-self.clip_value, self.clip_value)
            with torch.no_grad():
                value_clip_fraction = (pre_clipped != clipped).to(state_value.dtype).mean()
            clipped_loss = distance_loss(
                target, old_value + clipped, loss_function=self.loss_critic_type
            )
            loss_value = torch.maximum(loss_value, clipped_loss)
        out.set("loss_critic", self.critic_coeff * loss_value)
        if self.clip_value:
            out.set("value_clip_fraction", value_clip_fraction)
        if self.log_explained_variance:
            with torch.no_grad():
                residual = torch.var(target - state_value, correction=0, dim=0)
                total = torch.var(target, correction=0, dim=0)
                eps = torch.finfo(target.dtype).eps
                out.set("explained_variance", 1.0 - residual / (total + eps))
