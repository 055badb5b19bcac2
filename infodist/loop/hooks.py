"""The extension points a method plugs into the generic PPO loop.

A method is a config that lists batch transforms, hooks and a loss factory. The loop
(``infodist.loop.trainer``) knows nothing of any method. Per PPO iteration it runs:

    collect (policy wrapped by every hook; env with every hook's env transforms)
    -> hook.on_collected -> batch transforms (config's, then hooks') -> GAE
    -> hook.before_update -> PPO epochs on frames where ``train_mask`` holds
    -> hook.after_update

and minimises whatever ``loss_*`` terms the loss module returns.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase
from torchrl.envs import Transform
from torchrl.modules import ActorValueOperator
from torchrl.objectives import LossModule

#: Batch key of a bool [num_envs, steps] mask; frames where it is False are not trained on
#: (e.g. JSRL guide steps). GAE still sees the whole trajectory.
TRAIN_MASK_KEY = "train_mask"


@dataclass
class TrainContext:
    """What a hook may read or change: the live model, loss, optimiser and counters."""

    cfg: DictConfig
    model: ActorValueOperator
    loss_module: LossModule
    optimizer: torch.optim.Optimizer
    run_dir: Path
    frames: int = 0
    updates: int = 0


class TrainingHook:
    """Base class: every method is free to override any subset of these."""

    def setup(self, ctx: TrainContext) -> None:
        """Called once after the model, loss and optimiser exist. On a resume the trainer
        calls ``load_state_dict`` first, so ``setup`` can skip work the state restores."""

    def env_observations(self) -> tuple[str, ...]:
        """Extra observation keys the training env must emit beside ``observation`` (e.g.
        ``"full_grid"``: a learned reward that sees the whole grid while the policy keeps its
        view)."""
        return ()

    def env_wrappers(self) -> list[Callable[[gym.Env], gym.Env]]:
        """Gymnasium wrappers around every training env (picklable, e.g. wrapper classes),
        for measurements the env must make per step (an analysis's visit counter)."""
        return []

    def env_info_keys(self) -> tuple[str, ...]:
        """Integer ``info`` entries of those wrappers to carry into the batch's ``next``
        (per-episode running values, zeroed when an env resets)."""
        return ()

    def env_transforms(self) -> list[Transform]:
        """Transforms appended to the training env (e.g. a roll-in that replaces actions)."""
        return []

    def batch_transforms(self) -> list[Transform]:
        """Transforms applied to each collected batch before GAE (learned rewards)."""
        return []

    def on_collected(self, batch: TensorDictBase, ctx: TrainContext) -> dict[str, float]:
        """First thing after collection, before the batch transforms (e.g. refit a reward)."""
        return {}

    def before_update(self, batch: TensorDictBase, ctx: TrainContext) -> dict[str, float]:
        """After GAE, before the PPO epochs; returns metrics to log."""
        return {}

    def after_update(self, batch: TensorDictBase, ctx: TrainContext) -> dict[str, float]:
        """After the PPO epochs; returns metrics to log."""
        return {}

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what ``state_dict`` returned (on resume)."""
