"""The fast collection path: TorchRL ``Collector`` semantics without per-step TensorDicts.

The Collector builds, validates and moves a TensorDict for every env step; with MiniGrid
envs that simulate a step in tens of microseconds that bookkeeping costs more than the
environment. This loop steps the env's numpy API, runs the policy networks on plain
tensors, writes into preallocated [num_envs, num_steps] buffers and wraps them in one
TensorDict per batch. It draws from torch's RNG exactly as the Collector's policy does,
so both paths give the same batch for the same seed (``tests/test_rollout.py``).
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import torch
from tensordict import TensorDict

from infodist.envs.vector_env import MiniGridVecEnv, where_done
from infodist.loop.models import VALUE_KEY, collection_critic, policy_networks

FLAG_KEYS = ("done", "terminated", "truncated")


def sample_categorical(
    logits: torch.Tensor, race: torch.Tensor | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """``Categorical(logits=logits)``'s ``sample()`` and ``log_prob`` of it, without the
    distribution object (a third of the per-step policy time at 16 envs).

    torch draws a one-sample ``multinomial`` as ``argmax(p / q)`` with ``q ~ Exp(1)`` of
    ``p``'s shape (the exponential race, an exact sampler); doing the same here consumes
    torch's RNG identically, so the batch equals the Collector's (``tests/test_rollout.py``).
    ``race`` passes that noise in, so rows can be sampled in groups from one draw.
    """
    log_p = logits - logits.logsumexp(-1, keepdim=True)
    if race is None:
        race = torch.empty_like(log_p).exponential_()
    action = (log_p.softmax(-1) / race).argmax(-1)
    return action, log_p.gather(-1, action.unsqueeze(-1)).squeeze(-1)


def act_and_value(
    encoder, actor_head, critic, obs: torch.Tensor, race: torch.Tensor | None = None
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
    """One policy step on a batch of observations: the sampled action, its log-prob and,
    where ``critic`` is given, ``V(s)`` from the same embedding (else None); what every
    collection loop computes per step (``Rollout``'s values)."""
    # inference_mode skips autograd's version and view tracking (docs/benchmarks.md).
    with torch.inference_mode():
        embedding = encoder(obs)
        action, log_prob = sample_categorical(actor_head(embedding), race)
        return action, log_prob, critic(embedding) if critic is not None else None


def as_tensors(arrays: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
    """numpy arrays as tensors sharing their memory."""
    return {key: torch.from_numpy(value) for key, value in arrays.items()}


def assemble_batch(
    root: dict[str, torch.Tensor],
    nxt: dict[str, torch.Tensor],
    actions: torch.Tensor,
    log_probs: torch.Tensor,
    device: torch.device | None = None,
    values: torch.Tensor | None = None,
) -> TensorDict:
    """The collected ``[num_envs, steps]`` tensors as one batch with the Collector's keys:
    the root entries, all-false root flags, actions, their log-probs and ``next``; and the
    critic's ``state_value`` where the loop computed it while collecting (``values``)."""
    n, steps = actions.shape
    batch = dict(root)
    for key in FLAG_KEYS:
        batch[key] = torch.zeros(n, steps, 1, dtype=torch.bool, device=device)
    batch["action"] = actions
    batch["action_log_prob"] = log_probs
    if values is not None:
        batch[VALUE_KEY] = values
    batch["next"] = nxt
    # The Collector marks the time dim; GAE and other value estimators look for it.
    return TensorDict(batch, batch_size=[n, steps], names=[None, "time"], device=device)


def steps_envs_in_process(cfg) -> bool:
    """The run collects with ``FastRollout`` in its own process: no env workers, no pipeline,
    not TorchRL's Collector (what populations and async collection build on)."""
    return bool(cfg.fast_rollout and not cfg.pipeline and cfg.num_workers <= 1)


class Rollout:
    """What every fast collection loop shares: the policy networks, ``steps`` per batch, and
    iteration over ``[num_envs, steps]`` batches until ``total_frames`` are collected;
    subclasses say how the envs are reset (``_reset``) and a batch collected (``rollout``).

    With ``values`` (the default) the loop also runs the critic on the step's embedding and
    the batch carries ``state_value``: ``V(s_t)`` under the parameters it collected with,
    which GAE then reads instead of running the encoder over the batch again. A loop whose
    parameters may change before GAE (asynchronous collection) passes ``values=False``."""

    def __init__(
        self, env, model, frames_per_batch: int, total_frames: int, values: bool = True
    ) -> None:
        self.env = env
        self.encoder, self.actor_head = policy_networks(model)
        self.critic = collection_critic(model) if values else None
        self.num_actions = self.actor_head[-1].out_features
        self.steps = frames_per_batch // env.num_envs
        self.total_frames = total_frames
        self._current = self._reset()

    def _reset(self) -> dict:
        raise NotImplementedError

    def rollout(self) -> TensorDict:
        raise NotImplementedError

    @property
    def observation(self):
        """The envs' current observations: what the next step's policy sees."""
        return self._current["observation"]

    def __iter__(self) -> Iterator[TensorDict]:
        collected = 0
        while collected < self.total_frames:
            batch = self.rollout()
            collected += batch.numel()
            yield batch

    def shutdown(self) -> None:
        self.env.close()


class FastRollout(Rollout):
    """``Rollout`` over an env's numpy API (``reset_arrays`` / ``step_arrays``)."""

    env: MiniGridVecEnv

    def _reset(self) -> dict[str, np.ndarray]:
        return self.env.reset_arrays()

    def _buffers(self, like: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Empty ``[num_envs, steps, ...]`` arrays for per-step ``[num_envs, ...]`` ones."""
        n, steps = self.env.num_envs, self.steps
        return {k: np.empty((n, steps, *v.shape[1:]), v.dtype) for k, v in like.items()}

    @staticmethod
    def batch(root, nxt, actions, log_probs, values=None) -> TensorDict:
        """One TensorDict over the ``[num_envs, steps]`` arrays of a collected batch."""
        return assemble_batch(as_tensors(root), as_tensors(nxt), actions, log_probs, values=values)

    def _policy(self, obs: np.ndarray, race: torch.Tensor | None = None):
        """(action, log-prob, ``V(s)`` or None) for a batch of observations."""
        return act_and_value(
            self.encoder, self.actor_head, self.critic, torch.from_numpy(obs), race
        )

    def rollout(self) -> TensorDict:
        return self.batch(*self.arrays(), values=self._values)

    @torch.no_grad()
    def arrays(self) -> tuple[dict, dict, torch.Tensor, torch.Tensor]:
        """One batch as (root arrays, next arrays, actions, log-probs), before wrapping; the
        collected values, if any, stay in ``_values`` (an asynchronous worker has none)."""
        self.start_batch()
        for _ in range(self.steps):
            self.step(*self._policy(self.observation))
        return self.end_arrays()

    # -- lockstep collection: a caller that computes the actions (a population) -----------------
    def start_batch(self) -> None:
        """Begin a batch of ``steps`` steps; then ``step`` that many times, then ``end_*``."""
        n, steps = self.env.num_envs, self.steps
        self._root, self._nxt, self._t = self._buffers(self._current), {}, 0
        self._actions = torch.empty(n, steps, dtype=torch.int64)
        self._log_probs = torch.empty(n, steps)
        self._values: torch.Tensor | None = None

    def step(
        self, action: torch.Tensor, log_prob: torch.Tensor, value: torch.Tensor | None = None
    ) -> None:
        """Record the current observations and ``action`` (and the critic's ``value`` of
        them, if given at every step) as this step, step every env with it, store the
        ``next`` entries and reset the envs whose episodes ended."""
        t, root, nxt = self._t, self._root, self._nxt
        for key, value_now in self._current.items():
            root[key][:, t] = value_now
        self._actions[:, t] = action
        self._log_probs[:, t] = log_prob
        if value is not None:
            if self._values is None:
                self._values = torch.empty(self.env.num_envs, self.steps, 1)
            self._values[:, t] = value
        out = self.env.step_arrays(action.numpy())
        if not nxt:
            nxt.update(self._buffers(out))
        for key, value in out.items():
            nxt[key][:, t] = value
        done = out["done"][:, 0]
        self._current = {key: out[key] for key in self._current}
        if done.any():
            self._current = where_done(done, self.env.reset_arrays(done), self._current)
        self._t = t + 1

    def end_arrays(self) -> tuple[dict, dict, torch.Tensor, torch.Tensor]:
        if self._t != self.steps:
            raise RuntimeError(f"a batch has {self.steps} steps; {self._t} were taken")
        return self._root, self._nxt, self._actions, self._log_probs

    def end_batch(self) -> TensorDict:
        return self.batch(*self.end_arrays(), values=self._values)


class PipelinedRollout(FastRollout):
    """``FastRollout`` over env worker processes, computing one shard's actions while the
    other shards step: on 2 cores the env and the policy run side by side.

    Per step it draws the Exp(1) race noise for all envs at once, as the batched policy
    does, and each shard's rows of the networks do not depend on the other rows, so the
    batch is the same as ``FastRollout``'s: bit for bit when shards have a multiple of 8
    envs, to the last bit of the log-probs otherwise (``tests/test_rollout.py``). Every
    shard's step is waited for before the batch is returned, so PPO updates with idle
    workers. Measured speed: docs/benchmarks.md (a gain from 32 envs, not at 16 on 2 cores).
    """

    def __init__(self, env: MiniGridVecEnv, model, frames_per_batch: int, total_frames: int):
        if len(env.shards) < 2:
            raise ValueError("PipelinedRollout needs a sharded env (pipeline=true)")
        super().__init__(env, model, frames_per_batch, total_frames)

    @torch.no_grad()
    def rollout(self) -> TensorDict:
        n, steps = self.env.num_envs, self.steps
        shards = self.env.shards
        root, nxt = self._buffers(self._current), {}
        actions = torch.empty(n, steps, dtype=torch.int64)
        log_probs = torch.empty(n, steps)
        values = torch.empty(n, steps, 1) if self.critic is not None else None
        current = {key: value.copy() for key, value in self._current.items()}

        def receive(shard: int, t: int) -> None:
            lo, hi = shards[shard]
            out, fresh = self.env.step_shard_wait(shard)
            if not nxt:
                nxt.update(self._buffers(out))
            for key, value in out.items():
                nxt[key][lo:hi, t] = value
            for key, value in fresh.items():
                current[key][lo:hi] = value

        for t in range(steps):
            race = torch.empty(n, self.num_actions).exponential_()
            for shard, (lo, hi) in enumerate(shards):
                if t > 0:
                    receive(shard, t - 1)
                for key, value in current.items():
                    root[key][lo:hi, t] = value[lo:hi]
                action, log_prob, value = self._policy(current["observation"][lo:hi], race[lo:hi])
                actions[lo:hi, t] = action
                log_probs[lo:hi, t] = log_prob
                if values is not None:
                    values[lo:hi, t] = value
                self.env.step_shard_async(shard, action.numpy())
        for shard in range(len(shards)):
            receive(shard, steps - 1)
        self._current = current
        return self.batch(root, nxt, actions, log_probs, values)
