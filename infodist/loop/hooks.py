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
from tensordict import TensorDictBase
from torchrl.envs import Transform
from torchrl.modules import ActorValueOperator
from torchrl.objectives import LossModule

#: Batch key of a bool [num_envs, steps] mask; frames where it is False are not trained on
#: (e.g. JSRL guide steps). GAE still sees the whole trajectory.
TRAIN_MASK_KEY = "train_mask"


@dataclass
class RunProgress:
    """How far a run has trained: the loop advances it, a checkpoint records it."""

    frames: int = 0
    updates: int = 0

    def advance(self, frames: int) -> None:
        """One PPO iteration on ``frames`` env frames is done."""
        self.frames += int(frames)
        self.updates += 1


class TrainContext:
    """What a hook sees of the live run: read-only, except what the hook declares.

    ``model``, ``frames``, ``updates`` and ``run_dir`` may be read by every hook. The loss
    module and the optimiser are handed only to a hook whose ``changes`` names them (ITER's
    schedule swaps networks in its loss and clears the optimiser's moments), so a hook that
    would alter the update without saying so fails at once, naming what to declare. No
    attribute can be rebound, and the run's config is not here: a hook's settings are its
    constructor's arguments.
    """

    __slots__ = ("_model", "_loss_module", "_optimizer", "_run_dir", "_progress", "_hook")

    def __init__(
        self,
        model: ActorValueOperator,
        loss_module: LossModule,
        optimizer: torch.optim.Optimizer,
        run_dir: Path,
        progress: RunProgress,
        hook: TrainingHook | None = None,
    ) -> None:
        for name, value in (
            ("_model", model),
            ("_loss_module", loss_module),
            ("_optimizer", optimizer),
            ("_run_dir", Path(run_dir)),
            ("_progress", progress),
            ("_hook", hook),
        ):
            object.__setattr__(self, name, value)

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"TrainContext is read-only (tried to set {name!r})")

    def for_hook(self, hook: TrainingHook) -> TrainContext:
        """The view of this context that ``hook`` receives."""
        return TrainContext(
            self._model, self._loss_module, self._optimizer, self._run_dir, self._progress, hook
        )

    @property
    def model(self) -> ActorValueOperator:
        return self._model

    @property
    def run_dir(self) -> Path:
        return self._run_dir

    @property
    def frames(self) -> int:
        return self._progress.frames

    @property
    def updates(self) -> int:
        return self._progress.updates

    @property
    def loss_module(self) -> LossModule:
        return self._declared("loss_module", self._loss_module)

    @property
    def optimizer(self) -> torch.optim.Optimizer:
        return self._declared("optimizer", self._optimizer)

    def _declared(self, name: str, value: Any) -> Any:
        hook = self._hook
        if hook is not None and name not in hook.changes:
            raise AttributeError(
                f"{type(hook).__name__} reads ctx.{name} without declaring it: add "
                f"{name!r} to its class attribute `changes` (the parts of the update it alters)"
            )
        return value


class TrainingHook:
    """Base class: every method is free to override any subset of these.

    ``changes`` names the parts of the update the hook alters (``"loss_module"``,
    ``"optimizer"``); only those reach it through the context. ``poolable`` says whether a
    run with this hook can train in a stacked population (which steps plain PPO only).
    """

    changes: tuple[str, ...] = ()
    poolable: bool = False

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

    # -- the batched engine's counterparts (env.backend=batched) ---------------------------
    def tensor_steps(self) -> list[Any]:
        """What ``env_transforms`` do, as steps of the batched loop
        (``infodist.loop.tensor_rollout.TensorStep``); a hook with env transforms and none
        of these cannot run on the batched engine."""
        return []

    def batched_env_options(self) -> dict[str, Any] | None:
        """Keyword arguments of ``make_batched_env`` that measure what ``env_wrappers`` and
        ``env_info_keys`` measure on the gym envs (e.g. ``{"offpath_visits": True}``); None:
        the hook has no batched counterpart."""
        return {} if not (self.env_wrappers() or self.env_info_keys()) else None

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
