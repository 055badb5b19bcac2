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

``run_dims=1`` is a stacked population's loss (``infodist.loop.population``): its minibatch
is ``[K, B]``, one row per run, and its diagnostics (clip fractions, KL, entropy, ESS,
ratios, explained variance) are each run's own, shape ``[K]``, each what the run's solo
loss logs on its own rows. ClipPPOLoss reduces them over the whole stacked minibatch, which
mixes the runs. The losses and gradients are the same either way.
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

    def __init__(
        self, *args: Any, networks: ActorCriticNetworks | None, run_dims: int = 0, **kwargs: Any
    ) -> None:
        super().__init__(*args, **kwargs)
        self.__dict__["_networks"] = networks  # not a submodule: no second parameter path
        if run_dims not in (0, 1):
            raise ValueError(f"run_dims={run_dims!r}: 0 (one run) or 1 (a stacked population)")
        self.run_dims = run_dims

    def _mean(self, x: torch.Tensor) -> torch.Tensor:
        """A diagnostic's mean: over the minibatch, or over each run's row of it."""
        return x.flatten(self.run_dims).mean(-1) if self.run_dims else x.mean()

    def _max(self, x: torch.Tensor) -> torch.Tensor:
        return x.flatten(self.run_dims).amax(-1) if self.run_dims else x.max()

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
        frames = self.run_dims  # the minibatch's frame dim
        with torch.no_grad():  # ESS, for logging, over the frames as ClipPPOLoss computes it
            lw = log_weight.squeeze(-1)
            ess = (2 * lw.logsumexp(frames) - (2 * lw).logsumexp(frames)).exp()
        gain1 = log_weight.exp() * advantage
        log_weight_clip = log_weight.clamp(*self._clip_bounds)
        clip_fraction = self._mean((log_weight_clip != log_weight).to(log_weight.dtype))
        gain2 = log_weight_clip.exp() * advantage
        gain = torch.stack([gain1, gain2], -1).min(dim=-1).values
        out = TensorDict({"loss_objective": -gain})
        out.set("clip_fraction", clip_fraction)
        out.set("kl_approx", self._mean(kl_approx.detach()))
        if self.entropy_bonus:
            clamped = log_pmf.clamp(min=torch.finfo(log_pmf.dtype).min)
            entropy = -(clamped * torch.softmax(log_pmf, dim=-1)).sum(-1).unsqueeze(-1)
            out.set("entropy", self._mean(entropy.detach()))
            out.set("loss_entropy", -self.entropy_coeff * entropy)
        if self._has_critic:
            state_value = nets.critic_value(nets.critic_features(embedding))
            self._critic_entries(tensordict, state_value, out)
        out.set("ESS", ess / log_weight.shape[frames])
        with torch.no_grad():
            ratio = log_weight.exp()
            out.set("max_ratio", self._max(ratio))
            out.set("mean_ratio", self._mean(ratio))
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
                value_clip_fraction = self._mean((pre_clipped != clipped).to(state_value.dtype))
            clipped_loss = distance_loss(
                target, old_value + clipped, loss_function=self.loss_critic_type
            )
            loss_value = torch.maximum(loss_value, clipped_loss)
        out.set("loss_critic", self.critic_coeff * loss_value)
        if self.clip_value:
            out.set("value_clip_fraction", value_clip_fraction)
        if self.log_explained_variance:
            with torch.no_grad():
                frames = self.run_dims
                residual = torch.var(target - state_value, correction=0, dim=frames)
                total = torch.var(target, correction=0, dim=frames)
                eps = torch.finfo(target.dtype).eps
                explained = 1.0 - residual / (total + eps)
                out.set("explained_variance", explained.flatten() if frames else explained)
