"""JSRL ("Explore"): the hook that gives the training env its guide roll-in.

The guide is a trained M1 policy: ``method.guide=PATH`` to a ``checkpoint.pt``, or, when
unset, the plain-PPO ("sparse") agent of this seed that the stage layer
(``infodist.stages.cache.prepare``, from the method's ``needs`` block) trains once and shares.
On the batched engine the same roll-in runs as a step of the tensor loop (``BatchedRollIn``).
Guide steps carry ``train_mask`` False, so PPO never sees them (GAE still runs over whole
trajectories; a learner step's advantage only looks at later, learner, steps).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from tensordict import TensorDictBase
from torchrl.envs import Transform

from infodist.errors import ConfigError
from infodist.loop.checkpoint import load_checkpoint
from infodist.loop.hooks import TRAIN_MASK_KEY, TrainContext, TrainingHook
from infodist.loop.policy import model_from_checkpoint
from infodist.transforms.jump_start import GUIDE_STEP_KEY, BatchedRollIn, JumpStartRollIn


def guide_checkpoint(guide: str | None) -> Path:
    """The guide's checkpoint (the stage layer fills ``method.guide`` when it is null)."""
    if not guide:
        raise ConfigError(
            "method.guide is unset: pass method.guide=PATH to a checkpoint.pt, or let the "
            "stage layer train and cache one (infodist.stages.cache.prepare, which python -m "
            "infodist.train runs; method.needs.teacher)"
        )
    return Path(guide)


class JumpStart(TrainingHook):
    """Adds ``JumpStartRollIn`` to the training env and masks its guide steps out of PPO."""

    def __init__(self, max_horizon: int = 10, guide: str | None = None) -> None:
        self.roll_in = JumpStartRollIn(max_horizon)
        self.guide = guide

    def setup(self, ctx: TrainContext) -> None:
        if self.roll_in.max_horizon == 0:
            return  # h = 0 throughout: plain PPO, no guide needed
        path = guide_checkpoint(self.guide)
        guide = model_from_checkpoint(load_checkpoint(path)).get_policy_operator()
        guide.requires_grad_(False)
        self.roll_in.guide = guide.to(next(ctx.model.parameters()).device)

    def env_transforms(self) -> list[Transform]:
        return [self.roll_in]

    def tensor_steps(self) -> list[BatchedRollIn]:
        return [BatchedRollIn(self.roll_in)]

    def on_collected(self, batch: TensorDictBase, ctx: TrainContext) -> dict[str, float]:
        guided = batch.get(GUIDE_STEP_KEY).squeeze(-1)
        batch.set(TRAIN_MASK_KEY, ~guided)
        metrics = {"jsrl/guide_frac": float(guided.float().mean())}
        success = batch.get(("next", "success"), None)
        if success is not None:
            # A success on a guided step is the guide's alone: the learner never acted.
            success = success.reshape(guided.shape)
            solved = int(success.sum())
            metrics["jsrl/successes"] = float(solved)
            metrics["jsrl/guide_only_success_frac"] = (
                float((success & guided).sum()) / solved if solved else 0.0
            )
        return metrics

    def after_update(self, batch: TensorDictBase, ctx: TrainContext) -> dict[str, float]:
        return {"jsrl/horizon": self.roll_in.mean_horizon()}

    def state_dict(self) -> dict[str, Any]:
        horizon = self.roll_in.horizon
        return {"horizon": None if horizon is None else horizon.clone()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        horizon = state["horizon"]
        self.roll_in.horizon = None if horizon is None else horizon.clone()
