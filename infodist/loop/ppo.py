"""PPO pieces from TorchRL: the clipped loss, GAE and the minibatch update epochs."""

from __future__ import annotations

from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.modules import ActorValueOperator
from torchrl.objectives import ClipPPOLoss, LossModule

from infodist.loop.advantage import CollectedBatchGAE
from infodist.loop.models import (
    EMBED_KEY,
    FEATURES_KEY,
    LOGITS_KEY,
    VALUE_KEY,
    actor_critic_networks,
)
from infodist.loop.ppo_config import PPOConfig
from infodist.loop.tensor_loss import TensorClipPPOLoss

#: Network outputs stored at collection time; the loss recomputes them with gradients.
COLLECTION_ONLY_KEYS = (EMBED_KEY, LOGITS_KEY, FEATURES_KEY)


def minibatch_frames(frames: TensorDictBase, loss_module: LossModule) -> TensorDictBase:
    """The entries the update's minibatches carry: the collected frames without the
    collection-only network outputs and without the ``next`` entries, which GAE has used
    by then (a 256-frame minibatch indexes 12 entries instead of 21).
    A loss that reads ``next`` in its minibatches (a TD objective, or ClipPPOLoss left to
    compute its own advantage) declares ``reads_next = True`` and keeps them."""
    if getattr(loss_module, "reads_next", False):
        return frames.exclude(*COLLECTION_ONLY_KEYS)
    return frames.exclude(*COLLECTION_ONLY_KEYS, "next")


def make_ppo_loss(model: ActorValueOperator, ppo: PPOConfig, **options: Any) -> ClipPPOLoss:
    """torch-ac's PPO objective: clipped surrogate, clipped L2 value loss, entropy bonus.

    The critic here is the value *head*: ClipPPOLoss evaluates the actor first, which writes
    the shared encoder's ``embedding`` into the minibatch, and the head reads it, so the
    encoder runs once per minibatch instead of twice (a third less update time; the losses
    are identical and the gradients equal up to float summation order). ``ppo_update``
    drops any stored ``embedding`` first, so a stale one can never be read. ``options``
    go to ``ClipPPOLoss`` as they are (a population's ``reduction``).

    ``functional=False``: the loss calls the networks as they are. TorchRL's default
    (functional) swaps a copy of the parameters into the modules around every call, which
    costs per minibatch and buys nothing here (no target networks); the same parameters,
    losses and gradients (``tests/test_ppo.py``).

    ``TensorClipPPOLoss``: ClipPPOLoss whose forward calls the four networks on tensors,
    bit for bit ClipPPOLoss's outputs and gradients without its TensorDict plumbing
    (``infodist.loop.tensor_loss``).
    """
    loss = TensorClipPPOLoss(
        networks=actor_critic_networks(model, VALUE_KEY),
        actor_network=model.get_policy_operator(),
        critic_network=model.get_value_head(),
        clip_epsilon=ppo.clip_epsilon,
        entropy_coeff=ppo.entropy_coef,
        critic_coeff=ppo.value_coef,
        loss_critic_type="l2",
        normalize_advantage=ppo.normalize_advantage,
        clip_value=ppo.clip_value_loss,
        functional=False,
        **options,
    )
    loss.set_keys(sample_log_prob="action_log_prob")
    return loss


#: The population trainer stacks exactly this loss (``infodist.loop.population``).
make_ppo_loss.poolable = True  # type: ignore[attr-defined]


def make_gae(model: ActorValueOperator, cfg: PPOConfig, run_dims: int = 0) -> CollectedBatchGAE:
    """GAE over a [num_envs, steps] batch; bootstraps on truncation, not on termination.

    ``shifted=False`` semantics: the critic is evaluated on ``("next", "observation")``
    itself. TorchRL 0.15's ``shifted=True`` (next values read off the following row) gives
    the last step of every env whose episode ended mid-batch its own value as the next value
    instead of ``V(s')`` (tests/test_ppo.py shows it on a 6-step batch); MiniGrid's failed
    episodes all end that way, by time-out. ``CollectedBatchGAE`` computes exactly those
    values with one plain critic pass (``infodist.loop.advantage``); ``run_dims=1`` for a
    stacked population's ``[K, envs, steps]`` batch.
    """
    return CollectedBatchGAE(
        model.get_value_operator(), gamma=cfg.gamma, lmbda=cfg.gae_lambda, run_dims=run_dims
    )


class EpochMinibatches:
    """Each epoch visits every frame of the batch once, in random minibatches (the last one
    smaller where they do not divide the batch).

    The draws of TorchRL's ``SamplerWithoutReplacement(drop_last=False)`` behind a
    ``TensorDictReplayBuffer``, which this loop used before: a ``randperm`` of the frames
    from torch's global RNG at the first sample, the next one as soon as an epoch is used up
    (``epochs + 1`` per update, the last unused), so the same minibatches; each one is a
    single index of the loaded frames instead of the buffer's storage round trip.
    """

    def __init__(self, minibatch_size: int) -> None:
        self.minibatch_size = minibatch_size
        self._frames: TensorDictBase | None = None
        self._order: torch.Tensor | None = None
        self._at = 0

    def load(self, frames: TensorDictBase) -> None:
        """Sample from ``frames`` (1-d) from now on, starting a fresh epoch."""
        self._frames, self._order, self._at = frames, None, 0

    def sample(self) -> TensorDictBase:
        if self._frames is None:
            raise RuntimeError("EpochMinibatches.sample() before load()")
        count = self._frames.shape[0]
        if self._order is None:
            self._order = torch.randperm(count)
        rows = self._order[self._at : self._at + self.minibatch_size]
        self._at += self.minibatch_size
        if self._at >= count:
            self._order, self._at = torch.randperm(count), 0
        return self._frames[rows.to(self._frames.device)]


def loss_total(losses: TensorDictBase) -> torch.Tensor:
    """Sum of every ``loss_*`` entry: auxiliary losses plug in by naming their key so."""
    return sum(value for key, value in losses.items() if key.startswith("loss_"))


def ppo_update(
    batch: TensorDictBase,
    loss_module: LossModule,
    optimizer: torch.optim.Optimizer,
    buffer: EpochMinibatches,
    cfg: PPOConfig,
) -> dict[str, float]:
    """``cfg.epochs`` passes of minibatch SGD on one collected batch; returns mean metrics.

    The metrics are summed on the loss's device in float64 and read once per update: a
    ``float()`` per entry per minibatch would wait for the device a dozen times a minibatch
    (the same sums as Python floats would give, bit for bit)."""
    buffer.load(minibatch_frames(batch.reshape(-1), loss_module))
    sums = MetricSums()
    # Each parameter group is clipped on its own (ITER clips teacher and student apart).
    groups = [group["params"] for group in optimizer.param_groups]
    minibatches = -(-batch.numel() // cfg.minibatch_size)
    for _ in range(cfg.epochs):
        for _ in range(minibatches):
            minibatch = buffer.sample()
            losses = loss_module(minibatch)
            total = loss_total(losses)
            optimizer.zero_grad(set_to_none=True)
            total.backward()
            grad_norm = sum(
                torch.nn.utils.clip_grad_norm_(params, cfg.max_grad_norm) for params in groups
            )
            optimizer.step()
            scalars = [(f"ppo/{k}", v) for k, v in losses.items() if v.numel() == 1]
            sums.add([*scalars, ("ppo/grad_norm", grad_norm)])
    return sums.means()


class MetricSums:
    """A minibatch's scalar metrics summed over an update in float64 on their device, with
    no host sync until ``means``. Where every minibatch names the same metrics in one
    dtype (the PPO losses do), they are stacked and added as one vector: three ops a
    minibatch instead of four per metric (~150 us of a ~7 ms minibatch step for a dozen;
    docs/benchmarks.md, session 28). Elementwise, the same float64 sums either way."""

    def __init__(self) -> None:
        self.keys: tuple[str, ...] | None = None
        self.vector: torch.Tensor | None = None  # the stacked sums, in ``keys`` order
        self.named: dict[str, torch.Tensor] = {}  # sums of metrics that did not stack
        self.count = 0

    def add(self, metrics: list[tuple[str, torch.Tensor]]) -> None:
        keys = tuple(key for key, _ in metrics)
        values = [value.detach().reshape(()) for _, value in metrics]
        one_kind = len({(value.dtype, value.device) for value in values}) == 1
        if self.named or not one_kind or self.keys not in (None, keys):
            self._unstack()
            for key, value in zip(keys, values, strict=True):
                self.named[key] = self.named.get(key, 0.0) + value.double()
        else:
            stacked = torch.stack(values).double()
            if self.vector is None:
                self.keys = keys
                self.vector = stacked.new_zeros(len(values))  # 0.0 + -0.0 is 0.0, as before
            self.vector += stacked
        self.count += 1

    def _unstack(self) -> None:
        """Move the stacked sums into ``named`` (minibatches that name other metrics)."""
        if self.vector is not None:
            assert self.keys is not None
            self.named = dict(zip(self.keys, self.vector.unbind(), strict=True))
            self.vector = None

    def means(self) -> dict[str, float]:
        """Each metric's mean over the minibatches added (one read of the device)."""
        if self.vector is not None:
            assert self.keys is not None
            return dict(zip(self.keys, (self.vector / self.count).tolist(), strict=True))
        return {key: float(value) / self.count for key, value in self.named.items()}
