"""Several plain-PPO runs in one process, every op shared: a stacked population.

K runs that differ only in seed, run dir, initial weights and summary labels (a sweep's
transfer jobs: every transfer is plain PPO from some source's weights) train in lockstep:
one batched policy call per env step, one GAE pass, and per minibatch one ``ClipPPOLoss``
forward and backward for all K on networks whose parameters are stacked on a leading dim
(``infodist.loop.stacked``: batched matrix products), one Adam step.
Per-op overhead, not arithmetic, is what a PPO minibatch of these small networks costs on a
CPU, so K runs cost far less than K times one.

Each run keeps what makes it a run: its own envs and layout seeds, its own torch RNG
stream (swapped in for its action noise, its minibatch order, its evaluation and its
checkpoint), its own Adam moments (slices of the stacked state), and its own
``metrics.csv``, ``checkpoint.pt`` and ``summary.json``, written by the run's own
``Trainer`` exactly as a solo run writes them: a run resumes alone or in a population, and
the report cannot tell which it was. Per run the loss is its own minibatch mean
(``reduction="none"``, then a mean per run), advantages are standardised per run
(``normalize_advantage_exclude_dims``) and gradients are clipped per run, so each run's
update is its solo update up to float summation order (``tests/test_population.py``).

Logged per run: what its solo run logs, the three loss terms, the gradient norm and the
loss's diagnostics (entropy, clip fractions, KL, ESS, ratios, explained variance), each
over the run's own rows of the minibatch (``TensorClipPPOLoss(run_dims=1)``; TorchRL's
``ClipPPOLoss`` would reduce them over the whole stacked minibatch, mixing the runs).
"""

from __future__ import annotations

import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import numpy as np
import torch
from hydra.utils import get_object
from tensordict import TensorDict, TensorDictBase

from infodist.envs.vector_env import NUM_ACTIONS
from infodist.errors import ConfigError
from infodist.loop.allocator import keep_freed_memory
from infodist.loop.build import env_seed, make_optimizer
from infodist.loop.checkpoint import rng_state, set_rng_state
from infodist.loop.models import collection_critic
from infodist.loop.population_batched import BatchedPopulationRollout, action_noise
from infodist.loop.ppo import PPOConfig, make_gae, make_ppo_loss, minibatch_frames
from infodist.loop.rollout import FastRollout, act_and_value, steps_envs_in_process
from infodist.loop.run_io import Sitting, batch_metrics, raw_env_rate
from infodist.loop.stacked import clip_grad_norm_per_run, network_leaves, stack_actor_critic
from infodist.loop.trainer import Trainer, evaluate_on_engine

#: ClipPPOLoss outputs a population run logs as its own (means over its minibatch).
PER_RUN_LOSSES = ("loss_objective", "loss_critic", "loss_entropy")


def per_run_diagnostics(losses: TensorDictBase, k_runs: int) -> list[str]:
    """The loss's logged entries that are per run (shape ``[K]``), in its order: what a
    solo run logs besides its losses (``ppo_update`` logs every scalar entry)."""
    return [
        key
        for key, value in losses.items()
        if not key.startswith("loss_") and value.shape == (k_runs,)
    ]


class RunStreams:
    """One run's RNG streams (torch, numpy, python), swapped in around what the run draws."""

    def __init__(self) -> None:
        self.state = rng_state()

    @contextmanager
    def active(self) -> Iterator[None]:
        """Every global RNG is this run's inside the block."""
        outer = rng_state()
        set_rng_state(self.state)
        try:
            yield
        finally:
            self.state = rng_state()
            set_rng_state(outer)

    @contextmanager
    def torch_only(self) -> Iterator[None]:
        """Just torch's generator (the per-step and per-minibatch draws: cheaper)."""
        outer = torch.get_rng_state()
        torch.set_rng_state(self.state["torch"])
        try:
            yield
        finally:
            self.state["torch"] = torch.get_rng_state()
            torch.set_rng_state(outer)

    @contextmanager
    def torch_generator(self) -> Iterator[torch.Generator]:
        """Torch's stream as a generator of its own, for a block of draws that name it
        (``exponential_(generator=...)``): the numbers ``torch_only`` draws, with no swap of
        the global generator around each draw; the stream takes its state back at the end."""
        generator = torch.Generator()
        generator.set_state(self.state["torch"])
        try:
            yield generator
        finally:
            self.state["torch"] = generator.get_state()


def declared_by(target: str) -> Any:
    """The hook class or loss factory a ``_target_`` names (a bound classmethod such as
    ``InfODistHook.from_config`` answers for its class)."""
    obj = get_object(target)
    return getattr(obj, "__self__", obj)


def declares_poolable(target: str) -> bool:
    return bool(getattr(declared_by(target), "poolable", False))


def not_poolable(cfg: Any) -> str | None:
    """Why a run cannot join a population (None: it can). A population steps plain PPO: a
    method joins when its loss factory and every hook it turns on declare ``poolable``."""
    if cfg.method.get("batch_transforms"):
        return f"method={cfg.method.name} adds batch transforms"
    hooks = (("method", cfg.method.get("hooks")), ("analysis", cfg.analysis.get("hooks")))
    for kind, entries in hooks:
        for entry in entries or []:
            if entry.get("enabled", True) and not declares_poolable(entry["_target_"]):
                name = getattr(declared_by(entry["_target_"]), "__name__", entry["_target_"])
                return (
                    f"method={cfg.method.name} adds hook {name}"
                    if kind == "method"
                    else f"analysis hook {name} is on"
                )
    if not declares_poolable(str(cfg.method.loss.get("_target_", ""))):
        return f"method={cfg.method.name} has its own loss"
    if cfg.env.get("backend", "gym") == "gym" and not steps_envs_in_process(cfg):
        return "it collects with env workers, a pipeline or TorchRL's Collector"
    if cfg.get("async_collection"):
        return "it collects asynchronously (async_collection=true)"
    return None


def check_population(trainers: Sequence[Trainer]) -> None:
    """A population needs plain-PPO runs in lockstep on the same task and schedule."""
    first = trainers[0]
    for trainer in trainers:
        cfg = trainer.cfg
        same = ("env", "num_envs", "num_steps", "total_frames", "eval", "checkpoint")
        differ = [k for k in same if cfg.get(k) != first.cfg.get(k)]
        differ += ["PPO hyper-parameters"] if trainer.ppo != first.ppo else []
        if differ:
            raise ConfigError(
                f"population runs must share {', '.join(differ)} (run {trainer.run_dir} "
                f"differs from {first.run_dir})"
            )
        if trainer.progress != first.progress:
            raise ConfigError(
                "population runs must be at the same update to train in lockstep "
                f"({trainer.run_dir}: {trainer.progress.updates}, {first.run_dir}: "
                f"{first.progress.updates}); group them by progress"
            )


class PopulationTrainer:
    """Train the K ``Trainer``s' runs together (module docstring); ``train`` returns their
    summaries in order."""

    def __init__(
        self, cfgs: Sequence[Any], summary_extras: Sequence[dict[str, Any] | None] | None = None
    ) -> None:
        extras = list(summary_extras) if summary_extras is not None else [None] * len(cfgs)
        self.trainers: list[Trainer] = []
        self.streams: list[RunStreams] = []
        for cfg in cfgs:
            reason = not_poolable(cfg)
            if reason:
                raise ConfigError(
                    f"population training runs plain PPO only, and {reason} ({cfg.run_dir}); "
                    "train it as a single run"
                )
        for cfg, extra in zip(cfgs, extras, strict=True):
            # A Trainer seeds (or, resuming, restores) the global RNGs as it is built: that
            # state, taken before the next run is built, is this run's stream.
            labels = {**(extra or {}), "population": len(cfgs)}
            self.trainers.append(Trainer(cfg, summary_extra=labels))
            self.streams.append(RunStreams())
        check_population(self.trainers)
        first = self.trainers[0]
        self.ppo: PPOConfig = first.ppo
        self.model = stack_actor_critic(
            [t.model for t in self.trainers], first.obs_shape, NUM_ACTIONS
        )
        self.loss_module = make_ppo_loss(
            self.model,
            self.ppo,
            reduction="none",
            normalize_advantage_exclude_dims=(0,),
            run_dims=1,
        )
        self.optimizer = make_optimizer(self.loss_module, self.ppo)
        self.params = list(self.optimizer.param_groups[0]["params"])
        self.gae = make_gae(self.model, self.ppo, run_dims=1)
        leaves = network_leaves(self.model)
        self.encoder, self.actor_head = leaves[0].module, leaves[1].module
        # V(s_t) computed while collecting, for GAE (``Rollout``'s ``values``)
        self.critic = collection_critic(self.model)
        # Per run, once: (stacked network, the run's own copy) and the run's parameters in
        # the stacked optimizer's order, for the per-iteration sync.
        self._networks = [
            [
                (leaf.module, own.module)
                for leaf, own in zip(leaves, network_leaves(t.model), strict=True)
            ]
            for t in self.trainers
        ]
        self._own_params = [self._run_params(t) for t in self.trainers]
        self._load_optimizer_states()

    # -- the runs' own state <-> the stacked state ------------------------------------------
    def _run_params(self, trainer: Trainer) -> list[torch.Tensor]:
        params = trainer.optimizer.param_groups[0]["params"]
        if len(params) != len(self.params) or any(
            p.shape != q.shape[1:] for p, q in zip(params, self.params, strict=True)
        ):
            raise ConfigError("population runs must share one network architecture")
        return params

    def _load_optimizer_states(self) -> None:
        """Stack the runs' Adam moments (resumed runs) into the population's optimizer."""
        for i, stacked in enumerate(self.params):
            states = [
                t.optimizer.state.get(params[i])
                for t, params in zip(self.trainers, self._own_params, strict=True)
            ]
            if all(s is None for s in states):
                continue
            if any(s is None for s in states) or len({float(s["step"]) for s in states}) > 1:
                raise ConfigError("population runs' optimisers are at different steps")
            self.optimizer.state[stacked] = {
                key: states[0][key].clone()
                if key == "step"
                else torch.stack([s[key] for s in states])
                for key in states[0]
            }

    def _sync_runs(self) -> None:
        """Write every run's slice of the parameters and Adam moments into its own model and
        optimizer, so its evaluation and checkpoint are exactly a solo run's."""
        for k, trainer in enumerate(self.trainers):
            for stacked_network, own in self._networks[k]:
                stacked_network.copy_into(k, own)
            for stacked, param in zip(self.params, self._own_params[k], strict=True):
                state = self.optimizer.state.get(stacked)
                if state:
                    trainer.optimizer.state[param] = {
                        key: value.clone() if key == "step" else value[k].clone()
                        for key, value in state.items()
                    }

    # -- collection -------------------------------------------------------------------------
    def make_collection(self) -> list[Any]:
        """Each run's ``FastRollout`` on its gym envs, or one batched engine for all runs."""
        first = self.trainers[0].cfg
        if first.env.get("backend", "gym") != "batched":
            return [t.make_collector() for t in self.trainers]
        seeds = [env_seed(t.cfg.seed, t.progress.updates) for t in self.trainers]
        return [
            BatchedPopulationRollout(
                first.env.name,
                seeds,
                first.num_envs,
                first.num_steps,
                first.device,
                first.env.full_obs,
                compile=bool(first.get("compile_env", False)),
            )
        ]

    def collect(self, rollouts: Sequence[Any]) -> list[TensorDict]:
        if isinstance(rollouts[0], BatchedPopulationRollout):
            return rollouts[0].rollout(
                self.encoder, self.actor_head, self.streams, NUM_ACTIONS, self.critic
            )
        return self.rollout(rollouts)

    @torch.no_grad()
    def rollout(self, rollouts: Sequence[FastRollout]) -> list[TensorDict]:
        """One batch per run, the policy evaluated once per step for all K runs; each run's
        action noise is drawn from its own stream with the shape its solo run draws."""
        first = rollouts[0]
        race = torch.empty(len(rollouts), first.env.num_envs, first.num_actions)
        for r in rollouts:
            r.start_batch()
        with action_noise(self.streams, race) as draw_race:
            for _ in range(first.steps):
                obs = torch.from_numpy(np.stack([r.observation for r in rollouts]))
                draw_race()
                action, log_prob, value = act_and_value(
                    self.encoder, self.actor_head, self.critic, obs, race
                )
                for k, r in enumerate(rollouts):
                    r.step(action[k], log_prob[k], None if value is None else value[k])
        return [r.end_batch() for r in rollouts]

    # -- update -----------------------------------------------------------------------------
    def update(self, batches: Sequence[TensorDictBase]) -> list[dict]:
        """GAE for all runs at once, then ``ppo.epochs`` passes of minibatch SGD in which run
        k's minibatches are those its solo run draws (``_minibatch_orders``); returns per-run
        mean metrics."""
        stacked = torch.stack(list(batches))
        stacked.names = [None, None, "time"]
        with torch.no_grad():
            self.gae(stacked)
        k_runs = len(batches)
        flat = minibatch_frames(stacked.reshape(k_runs, -1), self.loss_module)
        orders = self._minibatch_orders(flat.shape[1])
        take = RunFrames(flat)
        size = self.ppo.minibatch_size
        diagnostics: list[str] = []  # what the loss logs per run besides its losses
        sums: torch.Tensor | None = None  # [losses, diagnostics, the norm] x K
        count = 0
        minibatches = -(-batches[0].numel() // size)
        for epoch in range(self.ppo.epochs):
            for m in range(minibatches):
                rows = orders[:, epoch, m * size : (m + 1) * size]
                losses = self.loss_module(take(rows))
                per_run = torch.stack(
                    [losses[key].reshape(k_runs, -1).mean(-1) for key in PER_RUN_LOSSES]
                )
                self.optimizer.zero_grad(set_to_none=True)
                per_run.sum().backward()
                norms = clip_grad_norm_per_run(self.params, self.ppo.max_grad_norm)
                self.optimizer.step()
                if sums is None:
                    diagnostics = per_run_diagnostics(losses, k_runs)
                    sums = per_run.new_zeros(len(PER_RUN_LOSSES) + len(diagnostics) + 1, k_runs)
                sums += torch.stack(
                    [*per_run.detach(), *(losses[key] for key in diagnostics), norms]
                )
                count += 1
        assert sums is not None  # an update has at least one minibatch
        keys = [*PER_RUN_LOSSES, *diagnostics, "grad_norm"]
        means = dict(zip(keys, (sums / count).tolist(), strict=True))
        # a solo run's column order: the loss's entries as it writes them, then the norm
        order = [key for key in losses.keys() if key in means] + ["grad_norm"]  # noqa: SIM118
        rows = [{f"ppo/{key}": means[key][k] for key in order} for k in range(k_runs)]
        return rows

    def _minibatch_orders(self, frames: int) -> torch.Tensor:
        """``[K, epochs, frames]``: each run's frame order per epoch, drawn from its own stream
        exactly as its solo run's minibatches draw them (``ppo.EpochMinibatches``, TorchRL's
        ``SamplerWithoutReplacement``'s draws: it takes a ``randperm`` at an epoch's first
        sample and another once the epoch is used up, so ``epochs + 1`` per update, the last
        unused), so run k's minibatch m of an epoch is the solo run's; one gather then takes
        every run's minibatch from the stacked batch (no per-run buffer, no per-step stack)."""
        orders = []
        for streams in self.streams:
            with streams.torch_only():
                draws = [torch.randperm(frames) for _ in range(self.ppo.epochs + 1)]
            orders.append(torch.stack(draws[:-1]))
        return torch.stack(orders).to(self.params[0].device)

    def evaluations_due(self, sittings: Sequence[Sitting], frames: int) -> list[dict | None]:
        """The runs' periodic evaluations, played together where one is due at ``frames`` (the
        runs share the schedule) on the batched engine (``trainer.evaluate_on_engine``);
        otherwise None per run (each run evaluates itself, as on the gym envs)."""
        trainers = self.trainers
        batched = trainers[0].cfg.env.get("backend", "gym") == "batched"
        if not batched or not sittings[0].eval_pending(frames):
            return [None] * len(trainers)
        return evaluate_on_engine(trainers)

    # -- the loop ---------------------------------------------------------------------------
    def train(self) -> list[dict[str, Any]]:
        keep_freed_memory()
        trainers = self.trainers
        raw_fps = raw_env_rate(trainers[0].cfg)
        sittings = []
        for trainer, streams in zip(trainers, self.streams, strict=True):
            with streams.active():
                sittings.append(trainer.open_sitting(raw_fps=raw_fps, progress=False))
        rollouts: list[Any] = []
        try:
            first = trainers[0]
            rollouts = self.make_collection()
            frames_per_batch = first.cfg.num_envs * first.cfg.num_steps
            while first.progress.frames < first.cfg.total_frames:
                tick = time.perf_counter()
                batches = self.collect(rollouts)
                collected = time.perf_counter()
                rows = self.update(batches)
                self._sync_runs()
                updated = time.perf_counter()
                for trainer in trainers:
                    trainer.progress.advance(frames_per_batch)
                evaluations = self.evaluations_due(sittings, first.progress.frames)
                for trainer, streams, sitting, batch, row, evaluation in zip(
                    trainers, self.streams, sittings, batches, rows, evaluations, strict=True
                ):
                    row = {
                        "update": trainer.progress.updates,
                        "frames": trainer.progress.frames,
                        **row,
                        **batch_metrics(batch),
                    }
                    with streams.active():
                        trainer.end_iteration(
                            sitting, row, collected - tick, updated - collected, evaluation
                        )
            summaries = []
            for trainer, streams, sitting in zip(trainers, self.streams, sittings, strict=True):
                with streams.active():
                    summaries.append(trainer.finish(sitting))
            return summaries
        finally:
            for rollout in rollouts:
                rollout.shutdown()
            for sitting in sittings:
                sitting.close()


class RunFrames:
    """``flat[runs, rows]`` for a stacked ``[K, F]`` batch: each run's minibatch ``rows[k]``.

    The same tensors as TensorDict's two-index gather, from one ``index_select`` per entry
    on the batch viewed as ``[K * F]`` (0.17 against 0.41 ms for a 4 x 256 minibatch of the
    default entries); a batch with nested entries keeps the TensorDict gather."""

    def __init__(self, flat: TensorDictBase) -> None:
        self.flat = flat
        self.runs, self.frames = flat.batch_size
        self.offsets = torch.arange(self.runs, device=flat.device)[:, None] * self.frames
        self.leaves: dict[str, torch.Tensor] | None = None
        if all(isinstance(value, torch.Tensor) for value in flat.values()):
            self.leaves = {
                key: value.reshape(self.runs * self.frames, *value.shape[2:])
                for key, value in flat.items()
            }

    def __call__(self, rows: torch.Tensor) -> TensorDictBase:
        if self.leaves is None:
            runs = torch.arange(self.runs, device=rows.device)[:, None]
            return self.flat[runs, rows]
        index = (rows + self.offsets).reshape(-1)
        shape = rows.shape
        return TensorDict(
            {
                key: value.index_select(0, index).view(*shape, *value.shape[1:])
                for key, value in self.leaves.items()
            },
            batch_size=shape,
            device=self.flat.device,
        )
