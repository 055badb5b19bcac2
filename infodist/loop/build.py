"""The one place a run's parts are instantiated from its config.

``make_components(cfg)`` builds, in a fixed order (the order fixes every RNG draw a run
makes before its first batch), the model, the method's hooks and batch transforms, the loss,
the optimiser and GAE, and hands them to the loop, as TorchRL's ``sota-implementations/ppo``
builds with ``make_*`` helpers and mbrl-lib's ``main`` hands components to its ``train``.
``make_collector`` builds the run's collection path; it is called once the run knows where it
resumes (a resumed run draws fresh layouts).
"""

from __future__ import annotations

import functools
import multiprocessing
import os
import random
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf
from torchrl.collectors import Collector
from torchrl.envs import Compose, Transform, TransformedEnv
from torchrl.modules import ActorValueOperator
from torchrl.objectives import LossModule
from torchrl.objectives.value import GAE

from infodist.config import ppo_config, validate
from infodist.envs import make_batched_env
from infodist.envs.vector_env import FULL_GRID_KEY, NUM_ACTIONS, MiniGridVecEnv
from infodist.errors import ConfigError
from infodist.loop.async_rollout import AsyncRollout, check_async
from infodist.loop.checkpoint import load_checkpoint
from infodist.loop.flat_adam import FlatAdam
from infodist.loop.hooks import TrainingHook
from infodist.loop.models import make_actor_critic
from infodist.loop.ppo import PPOConfig, make_gae
from infodist.loop.rollout import FastRollout, PipelinedRollout
from infodist.loop.tensor_rollout import TensorRollout


@dataclass
class Method:
    """What a method adds to plain PPO, instantiated from ``cfg.method`` (and the analyses)."""

    hooks: list[TrainingHook] = field(default_factory=list)
    batch_transforms: list[Transform] = field(default_factory=list)


@dataclass
class Components:
    """Everything a run trains with; built once by ``make_components``."""

    cfg: DictConfig
    ppo: PPOConfig
    obs_shape: tuple[int, ...]
    model: ActorValueOperator
    method: Method
    loss_module: LossModule
    optimizer: torch.optim.Optimizer
    gae: GAE
    threads: int


def make_hooks(entries, cfg: DictConfig) -> list[TrainingHook]:
    """Instantiate hook entries: one whose ``enabled`` is false or 0 is skipped; one marked
    ``_partial_: true`` is then called with the run's config (a hook that reads its whole
    method node, e.g. ``InfODistHook.from_config``)."""
    hooks = []
    for entry in entries or []:
        entry = OmegaConf.to_container(entry, resolve=True)
        if not entry.pop("enabled", True):
            continue
        hook = instantiate(OmegaConf.create(entry))
        hooks.append(hook(cfg) if isinstance(hook, functools.partial) else hook)
    return hooks


def make_method(cfg: DictConfig) -> Method:
    """The method's hooks, then the configured analyses' (``conf/analysis/``)."""
    hooks = make_hooks(cfg.method.get("hooks"), cfg) + make_hooks(cfg.analysis.get("hooks"), cfg)
    transforms = [instantiate(t) for t in cfg.method.get("batch_transforms", [])]
    for hook in hooks:
        transforms.extend(hook.batch_transforms())
    return Method(hooks=hooks, batch_transforms=transforms)


def make_loss(cfg: DictConfig, model: ActorValueOperator) -> LossModule:
    """``cfg.method.loss`` is a factory ``(model, ppo_cfg) -> LossModule``; PPO by default."""
    factory = instantiate(cfg.method.loss, _partial_=True)
    return factory(model=model, ppo=ppo_config(cfg))


def optimizer_groups(loss_module: LossModule) -> list[dict[str, Any]]:
    """A loss with several networks names its groups (``param_groups()``), each clipped on
    its own by ``ppo_update``; otherwise all its parameters form one group."""
    if hasattr(loss_module, "param_groups"):
        return loss_module.param_groups()
    return [{"params": list(loss_module.parameters())}]


def make_optimizer(loss_module: LossModule, ppo: PPOConfig) -> torch.optim.Adam:
    # foreach, on one flat buffer per group: bit for bit the per-tensor Adam
    # (tests/test_ppo.py, tests/test_flat_adam.py), in fewer kernels.
    return FlatAdam(optimizer_groups(loss_module), lr=ppo.lr, eps=ppo.adam_eps, foreach=True)


def set_torch_threads(requested: int) -> int:
    threads = requested or min(2, os.cpu_count() or 1)
    torch.set_num_threads(threads)
    return threads


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def observation_shape(cfg: DictConfig) -> tuple[int, ...]:
    """The policy's observation shape, read off a one-env probe of the run's task."""
    probe = MiniGridVecEnv(cfg.env.name, 1, full_obs=cfg.env.full_obs)
    shape = tuple(probe.observation_spec["observation"].shape[1:])
    probe.close()
    return shape


def make_components(cfg: DictConfig) -> Components:
    """Validate ``cfg``, seed every RNG from ``cfg.seed`` and build the run's parts."""
    validate(cfg)
    ppo = ppo_config(cfg)
    threads = set_torch_threads(cfg.torch_threads)
    seed_everything(cfg.seed)
    obs_shape = observation_shape(cfg)
    # Built on the CPU (the same initial weights on every device), then moved.
    model = make_actor_critic(obs_shape, NUM_ACTIONS)
    if cfg.get("init_from"):
        model.load_state_dict(load_checkpoint(cfg.init_from)["model"])
    model.to(cfg.device)
    method = make_method(cfg)
    loss_module = make_loss(cfg, model)
    return Components(
        cfg=cfg,
        ppo=ppo,
        obs_shape=obs_shape,
        model=model,
        method=method,
        loss_module=loss_module,
        optimizer=make_optimizer(loss_module, ppo),
        gae=make_gae(model, ppo),
        threads=threads,
    )


def sitting_seed(seed: int, updates: int, *stream: int) -> int:
    """A fixed seed of (``seed``, updates so far, ``stream``): one per sitting of a run."""
    seq = np.random.SeedSequence([int(seed), updates, *stream])
    return int(seq.generate_state(1, dtype=np.uint32)[0])


def env_seed(seed: int, updates: int) -> int:
    """First-run layouts come from ``seed``; a resume draws a fresh, fixed stream."""
    return int(seed) if updates == 0 else sitting_seed(seed, updates)


def batched_unsupported(cfg: DictConfig, hooks: list[TrainingHook]) -> str | None:
    """Why ``cfg`` cannot collect from the batched engine yet, or None."""
    if cfg.async_collection:
        return "async_collection=true runs the gym envs in a worker"
    for hook in hooks:
        if hook.env_transforms() and not hook.tensor_steps():
            return (
                f"{type(hook).__name__} adds env transforms and no batched counterpart "
                "(TrainingHook.tensor_steps)"
            )
        if hook.batched_env_options() is None:
            return (
                f"{type(hook).__name__} wraps the gym envs and has no batched counterpart "
                "(TrainingHook.batched_env_options)"
            )
    return None


#: Frames below which ``layout_workers=auto`` generates in-process (a worker's spawn and
#: imports take ~1-2 s, what generating ~20k frames' layouts costs).
LAYOUT_WORKER_MIN_FRAMES = 50_000


def available_cores() -> int:
    """The cores this process may run on (its affinity: a Slurm or container allocation)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def layout_workers(cfg) -> int:
    """``cfg.layout_workers``, with ``auto`` resolved: one worker where this process has a
    core beyond the run's torch threads and the run collects enough frames to repay it; none
    in a launcher's worker process (a joblib or process-pool sweep: its sibling jobs hold the
    other cores). Result-neutral either way: the layouts are the same."""
    value = cfg.get("layout_workers", "auto")
    if value != "auto":
        return int(value)
    if multiprocessing.parent_process() is not None:
        return 0
    cores = available_cores()
    threads = cfg.torch_threads or cores
    return int(cores > threads and cfg.total_frames >= LAYOUT_WORKER_MIN_FRAMES)


def make_batched_collector(
    parts: Components, updates: int, frames_per_batch: int, total: int, full_grid: bool
) -> TensorRollout:
    """The fast loop on ``infodist.envs.batched``, every env stepped at once on the device."""
    cfg = parts.cfg
    reason = batched_unsupported(cfg, parts.method.hooks)
    if reason:
        raise ConfigError(
            f"env.backend=batched cannot run method={cfg.method.name}: {reason}; use "
            "env.backend=gym"
        )
    hooks = parts.method.hooks
    options = {k: v for hook in hooks for k, v in (hook.batched_env_options() or {}).items()}
    env = make_batched_env(
        cfg.env.name,
        cfg.num_envs,
        seed=env_seed(cfg.seed, updates),
        device=cfg.device,
        full_obs=cfg.env.full_obs,
        full_grid=full_grid,
        layout_workers=layout_workers(cfg),
        compile_step=bool(cfg.get("compile_env", False)),
        **options,
    )
    steps = [step for hook in hooks for step in hook.tensor_steps()]
    return TensorRollout(env, parts.model, frames_per_batch, total, steps=steps)


def make_collector(
    parts: Components, frames: int, updates: int
) -> Collector | FastRollout | AsyncRollout | TensorRollout:
    """TorchRL's Collector, or the equivalent fast loop when no hook changes collection, or
    the batched engine's loop (``env.backend=batched``), for the frames left after
    ``frames`` (``updates`` so far picks the layout stream)."""
    cfg, hooks = parts.cfg, parts.method.hooks
    frames_per_batch = cfg.num_envs * cfg.num_steps
    remaining = cfg.total_frames - frames
    total = -(-remaining // frames_per_batch) * frames_per_batch
    full_grid = FULL_GRID_KEY in {k for h in hooks for k in h.env_observations()}
    if cfg.env.get("backend", "gym") == "batched":
        return make_batched_collector(parts, updates, frames_per_batch, total, full_grid)
    if cfg.async_collection:
        check_async(cfg, hooks)
        options = {
            "env_name": cfg.env.name,
            "num_envs": cfg.num_envs,
            "full_obs": cfg.env.full_obs,
            "seed": env_seed(cfg.seed, updates),
            "full_grid": full_grid,
        }
        worker_seed = sitting_seed(cfg.seed, updates, 1)  # the worker's action stream
        return AsyncRollout(
            options, parts.model, parts.obs_shape, frames_per_batch, total, worker_seed
        )
    env = MiniGridVecEnv(
        cfg.env.name,
        cfg.num_envs,
        cfg.num_workers,
        cfg.env.full_obs,
        seed=env_seed(cfg.seed, updates),
        pipeline=cfg.pipeline,
        full_grid=full_grid,
        wrappers=[w for hook in hooks for w in hook.env_wrappers()],
        info_keys=[k for hook in hooks for k in hook.env_info_keys()],
    )
    env_transforms = [t for hook in hooks for t in hook.env_transforms()]
    if cfg.fast_rollout and not env_transforms:
        rollout = PipelinedRollout if cfg.pipeline else FastRollout
        return rollout(env, parts.model, frames_per_batch, total)
    policy = parts.model.get_policy_operator()
    if env_transforms:
        env = TransformedEnv(env, Compose(*env_transforms))
    return Collector(
        env,
        policy,
        frames_per_batch=frames_per_batch,
        total_frames=total,
        auto_register_policy_transforms=False,
    )
