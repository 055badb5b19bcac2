"""Several plain-PPO runs in one process, every op shared: a stacked population (issue 15).

K runs that differ only in seed, run dir, initial weights and summary labels (a sweep's
transfer jobs: every transfer is plain PPO from some source's weights) train in lockstep:
one batched policy call per env step, one GAE pass, and per minibatch one ``ClipPPOLoss``
forward and backward for all K on networks whose parameters are stacked on a leading dim
(``Stacked``: batched matrix products), one Adam step.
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

Logged per run: the three loss terms, the entropy and the gradient norm. TorchRL computes
its diagnostics (clip fraction, KL, ESS, explained variance) over the whole stacked
minibatch, so a population run does not log them.
"""

from __future__ import annotations

import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictModuleBase
from torch import nn

from infodist.envs.vector_env import NUM_ACTIONS
from infodist.errors import ConfigError
from infodist.loop.checkpoint import rng_state, set_rng_state
from infodist.loop.models import ConvEncoder, make_actor_critic, patches_2x2
from infodist.loop.ppo import COLLECTION_ONLY_KEYS, PPOConfig, make_gae, make_ppo_loss
from infodist.loop.rollout import FastRollout, sample_categorical, steps_envs_in_process
from infodist.loop.trainer import Trainer, batch_metrics, optimizer_groups

#: ClipPPOLoss outputs a population run logs as its own (means over its minibatch).
PER_RUN_LOSSES = ("loss_objective", "loss_critic", "loss_entropy")


class Stacked(nn.Module):
    """K copies of one network, parameters stacked on a leading dim of size K (the same
    names as the network's own, so ``copy_into`` maps them back); ``forward(x)`` maps
    ``x[k]`` through copy ``k`` with batched matrix products. Hand-written per layer type:
    ``torch.vmap`` of ``functional_call`` costs more per call than it saves (a stacked
    linear layer: 97 us as ``baddbmm``, 187 us as 4 ``F.linear``, 597 us vmapped)."""

    def __init__(self, modules: Sequence[nn.Module]) -> None:
        super().__init__()
        modules = list(modules)
        if any(True for module in modules for _ in module.buffers()):
            raise ValueError("a stacked network holds parameters only; these have buffers")
        self.names = [name for name, _ in modules[0].named_parameters()]
        self.stacked = nn.ParameterList(
            nn.Parameter(torch.stack([m.get_parameter(n).detach() for m in modules]))
            for n in self.names
        )

    def param(self, name: str) -> torch.Tensor:
        return self.stacked[self.names.index(name)]

    @torch.no_grad()
    def copy_into(self, k: int, module: nn.Module) -> None:
        """Write copy ``k``'s parameters into ``module`` (a run's own network)."""
        for name, stacked in zip(self.names, self.stacked, strict=True):
            module.get_parameter(name).copy_(stacked[k])


def stacked_linear(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
    """Per-copy ``F.linear``: x [K, ..., in], weight [K, out, in], bias [K, out]."""
    k, inner = x.shape[0], x.shape[1:-1]
    flat = x.reshape(k, -1, x.shape[-1])
    out = torch.baddbmm(bias.unsqueeze(1), flat, weight.transpose(1, 2))
    return out.reshape(k, *inner, weight.shape[1])


class StackedMLP(Stacked):
    """A stacked ``nn.Sequential`` of ``Linear`` layers and ``Tanh`` / ``ReLU``."""

    ACTIVATIONS = {nn.Tanh: torch.tanh, nn.ReLU: torch.relu}

    def __init__(self, modules: Sequence[nn.Sequential]) -> None:
        super().__init__(modules)
        self.layers: list[tuple[str, Any]] = []
        for name, layer in modules[0].named_children():
            if isinstance(layer, nn.Linear):
                self.layers.append(("linear", name))
            elif type(layer) in self.ACTIVATIONS:
                self.layers.append(("activation", self.ACTIVATIONS[type(layer)]))
            else:
                raise ValueError(f"cannot stack a {type(layer).__name__} layer")

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for kind, what in self.layers:
            if kind == "linear":
                x = stacked_linear(x, self.param(f"{what}.weight"), self.param(f"{what}.bias"))
            else:
                x = what(x)
        return x


class StackedEncoder(Stacked):
    """A stacked ``ConvEncoder``: its im2col forward with each matrix product batched."""

    def __init__(self, modules: Sequence[ConvEncoder]) -> None:
        super().__init__(modules)
        self.out_dim = modules[0].out_dim

    def _conv(self, h: torch.Tensor, index: int, k: int) -> torch.Tensor:
        """2x2 convolution ``net[index]`` of each copy on [K * N, H, W, C] maps."""
        weight = self.param(f"net.{index}.weight")
        patches = patches_2x2(h)
        n, rows, cols, _ = patches.shape
        out = stacked_linear(
            patches.reshape(k, -1, patches.shape[-1]),
            weight.reshape(k, weight.shape[1], -1),
            self.param(f"net.{index}.bias"),
        )
        return out.reshape(n, rows, cols, weight.shape[1])

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        k, batch = obs.shape[0], obs.shape[1:-3]
        x = obs.reshape(-1, *obs.shape[-3:]).float()
        h = self._conv(x, 0, k)
        h = F.relu(F.max_pool2d(h.permute(0, 3, 1, 2), 2)).permute(0, 2, 3, 1)
        h = F.relu(self._conv(h, 3, k))
        h = F.relu(self._conv(h, 5, k))
        return h.permute(0, 3, 1, 2).reshape(k, *batch, self.out_dim)


def stack_networks(modules: Sequence[nn.Module]) -> Stacked:
    """The stacked form of the runs' copies of one network of the actor-critic."""
    if isinstance(modules[0], ConvEncoder):
        return StackedEncoder(modules)
    if isinstance(modules[0], nn.Sequential):
        return StackedMLP(modules)
    raise ValueError(f"cannot stack a {type(modules[0]).__name__} network")


def network_leaves(model: nn.Module) -> list[TensorDictModule]:
    """The TensorDict modules that wrap plain networks, in module order."""
    return [
        m
        for m in model.modules()
        if type(m) is TensorDictModule and not isinstance(m.module, TensorDictModuleBase)
    ]


def stack_actor_critic(models: Sequence[nn.Module], obs_shape, num_actions: int):
    """An actor-critic of the same TensorDict structure whose networks are ``Stacked``
    of the runs' networks: a TensorDict with batch ``[K, ...]`` runs run k on row k."""
    population = make_actor_critic(obs_shape, num_actions)
    per_run = [network_leaves(m) for m in models]
    for i, leaf in enumerate(network_leaves(population)):
        leaf.module = stack_networks([leaves[i].module for leaves in per_run])
    return population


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


def clip_grad_norm_per_run(params: Sequence[torch.Tensor], max_norm: float) -> torch.Tensor:
    """``torch.nn.utils.clip_grad_norm_`` applied to each run's slice of stacked gradients:
    returns the K total norms before clipping, as torch returns the one."""
    grads = [p.grad for p in params if p.grad is not None]
    norms = torch.stack([g.flatten(1).norm(dim=1) for g in grads], dim=1).norm(dim=1)
    coef = (max_norm / (norms + 1e-6)).clamp(max=1.0)
    for g in grads:
        g.mul_(coef.view(-1, *([1] * (g.dim() - 1))))
    return norms


def not_poolable(cfg: Any) -> str | None:
    """Why a run cannot join a population (None: it can)."""
    if cfg.method.get("hooks") or cfg.method.get("batch_transforms"):
        return f"method={cfg.method.name} adds hooks or batch transforms"
    if any(hook.get("enabled", True) for hook in cfg.analysis.get("hooks") or []):
        return "analysis hooks are on"
    if not str(cfg.method.loss.get("_target_", "")).endswith("make_ppo_loss"):
        return f"method={cfg.method.name} has its own loss"
    if not steps_envs_in_process(cfg):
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
        if (trainer.ctx.frames, trainer.ctx.updates) != (first.ctx.frames, first.ctx.updates):
            raise ConfigError(
                "population runs must be at the same update to train in lockstep "
                f"({trainer.run_dir}: {trainer.ctx.updates}, {first.run_dir}: "
                f"{first.ctx.updates}); group them by progress"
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
        )
        self.optimizer = torch.optim.Adam(
            optimizer_groups(self.loss_module), lr=self.ppo.lr, eps=self.ppo.adam_eps, foreach=True
        )
        self.params = list(self.optimizer.param_groups[0]["params"])
        self.gae = make_gae(self.model, self.ppo)
        leaves = network_leaves(self.model)
        self.encoder, self.actor_head = leaves[0].module, leaves[1].module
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
    @torch.no_grad()
    def rollout(self, rollouts: Sequence[FastRollout]) -> list[TensorDict]:
        """One batch per run, the policy evaluated once per step for all K runs; each run's
        action noise is drawn from its own stream with the shape its solo run draws."""
        first = rollouts[0]
        k_runs, n, steps = len(rollouts), first.env.num_envs, first.steps
        roots = [r.buffers(r.current) for r in rollouts]
        nxts: list[dict[str, np.ndarray]] = [{} for _ in rollouts]
        actions = torch.empty(k_runs, n, steps, dtype=torch.int64)
        log_probs = torch.empty(k_runs, n, steps)
        race = torch.empty(k_runs, n, first.num_actions)
        for t in range(steps):
            for r, root in zip(rollouts, roots, strict=True):
                r.record_root(root, t)
            obs = torch.from_numpy(np.stack([r.current["observation"] for r in rollouts]))
            for k, streams in enumerate(self.streams):
                with streams.torch_only():
                    race[k].exponential_()
            with torch.inference_mode():
                action, log_prob = sample_categorical(self.actor_head(self.encoder(obs)), race)
            actions[:, :, t] = action
            log_probs[:, :, t] = log_prob
            for k, r in enumerate(rollouts):
                r.step_env(action[k], nxts[k], t)
        return [
            r.batch(root, nxt, actions[k], log_probs[k])
            for k, (r, root, nxt) in enumerate(zip(rollouts, roots, nxts, strict=True))
        ]

    # -- update -----------------------------------------------------------------------------
    def update(self, batches: Sequence[TensorDictBase], buffers: Sequence[Any]) -> list[dict]:
        """GAE for all runs at once, then ``ppo.epochs`` passes of minibatch SGD in which run
        k's minibatch comes from its own buffer and stream; returns per-run mean metrics."""
        stacked = torch.stack(list(batches))
        stacked.names = [None, None, "time"]
        with torch.no_grad():
            self.gae(stacked)
        for k, buffer in enumerate(buffers):
            buffer.empty()
            buffer.extend(stacked[k].reshape(-1).exclude(*COLLECTION_ONLY_KEYS))
        k_runs = len(buffers)
        sums = torch.zeros(len(PER_RUN_LOSSES) + 1, k_runs)
        count = 0
        minibatches = -(-batches[0].numel() // self.ppo.minibatch_size)
        for _ in range(self.ppo.epochs):
            for _ in range(minibatches):
                samples = []
                for buffer, streams in zip(buffers, self.streams, strict=True):
                    with streams.torch_only():
                        samples.append(buffer.sample())
                losses = self.loss_module(torch.stack(samples))
                per_run = torch.stack(
                    [losses[key].reshape(k_runs, -1).mean(-1) for key in PER_RUN_LOSSES]
                )
                self.optimizer.zero_grad(set_to_none=True)
                per_run.sum().backward()
                norms = clip_grad_norm_per_run(self.params, self.ppo.max_grad_norm)
                self.optimizer.step()
                sums[:-1] += per_run.detach()
                sums[-1] += norms
                count += 1
        means = (sums / count).tolist()
        rows = []
        for k in range(k_runs):
            row = {f"ppo/{key}": means[i][k] for i, key in enumerate(PER_RUN_LOSSES)}
            if self.ppo.entropy_coef:
                row["ppo/entropy"] = -row["ppo/loss_entropy"] / self.ppo.entropy_coef
            row["ppo/grad_norm"] = means[-1][k]
            rows.append(row)
        return rows

    # -- the loop ---------------------------------------------------------------------------
    def train(self) -> list[dict[str, Any]]:
        trainers = self.trainers
        raw_fps = trainers[0].raw_env_rate()
        sessions = []
        for trainer, streams in zip(trainers, self.streams, strict=True):
            with streams.active():
                sessions.append(trainer.start_session(raw_fps=raw_fps, progress=False))
        rollouts: list[FastRollout] = []
        try:
            rollouts = [t.make_collector() for t in trainers]
            first = trainers[0]
            frames_per_batch = first.cfg.num_envs * first.cfg.num_steps
            while first.ctx.frames < first.cfg.total_frames:
                tick = time.perf_counter()
                batches = self.rollout(rollouts)
                collected = time.perf_counter()
                rows = self.update(batches, [s.buffer for s in sessions])
                self._sync_runs()
                done = time.perf_counter()
                for trainer, streams, session, batch, row in zip(
                    trainers, self.streams, sessions, batches, rows, strict=True
                ):
                    trainer.ctx.frames += frames_per_batch
                    trainer.ctx.updates += 1
                    row = {
                        "update": trainer.ctx.updates,
                        "frames": trainer.ctx.frames,
                        **row,
                        **batch_metrics(batch),
                    }
                    with streams.active():
                        trainer.end_iteration(session, row, collected - tick, done - collected)
            summaries = []
            for trainer, streams, session in zip(trainers, self.streams, sessions, strict=True):
                with streams.active():
                    summaries.append(trainer.finish(session))
            return summaries
        finally:
            for rollout in rollouts:
                rollout.shutdown()
            for session in sessions:
                session.close()
