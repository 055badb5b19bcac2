"""Analysis hooks every method's source stage can log, whatever the method."""

from __future__ import annotations

import json
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase

from infodist.analysis.feature_rank import effective_rank, srank
from infodist.analysis.visitation import INFO_KEY as VISITS_KEY
from infodist.analysis.visitation import OffPathVisitCounter
from infodist.errors import ConfigError
from infodist.loop.hooks import TrainContext, TrainingHook
from infodist.loop.models import FEATURES_KEY, OBS_KEY
from infodist.runs.files import FEATURE_RANK_NAME, atomic_write_text


class VisitationHook(TrainingHook):
    """Per-episode off-path visits (Fig. 5a): batch mean and running mean over episodes.

    The env counts them: this hook wraps every training env in ``OffPathVisitCounter``, or
    on the batched engine turns on its own counter (the same rule).
    """

    def __init__(self) -> None:
        self.total = 0.0
        self.episodes = 0

    def env_wrappers(self) -> list:
        return [OffPathVisitCounter]

    def env_info_keys(self) -> tuple[str, ...]:
        return (VISITS_KEY,)

    def batched_env_options(self) -> dict[str, Any]:
        return {"offpath_visits": True}

    def after_update(self, batch: TensorDictBase, ctx: TrainContext) -> dict[str, float]:
        done = batch.get(("next", "done")).squeeze(-1)
        if not done.any():
            return {}
        visits = batch.get(("next", VISITS_KEY)).squeeze(-1)[done].double()
        self.total += float(visits.sum())
        self.episodes += int(done.sum())
        return {
            "analysis/offpath_visits": float(visits.mean()),
            "analysis/offpath_visits_running": self.total / self.episodes,
        }

    def state_dict(self) -> dict[str, Any]:
        return {"total": self.total, "episodes": self.episodes}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.total, self.episodes = state["total"], state["episodes"]


class FeatureRankHook(TrainingHook):
    """Effective rank and srank of the critic's penultimate features (Fig. 5b).

    Measured on one fixed set of expert states before the first update and then every
    ``every_frames``, so all methods and seeds are compared on the same inputs. The periodic
    measurements fall before an update, so the last one logged precedes the stage's end (at
    184k of a 200k-frame stage); every checkpoint therefore also records the rank of the model
    it holds, in its state and in ``feature_rank.json`` beside it (readable without torch):
    the record written with the final checkpoint is the end-of-stage rank. Measuring reads the
    model under ``no_grad`` and draws no random numbers, so training is unchanged.
    """

    def __init__(self, states: torch.Tensor, every_frames: int, delta: float = 0.01) -> None:
        self.states = states
        self.every_frames = every_frames
        self.delta = delta
        self.next_frames = 0
        self.ctx: TrainContext | None = None

    def setup(self, ctx: TrainContext) -> None:
        self.ctx = ctx

    @classmethod
    def from_expert(
        cls,
        every_frames: int,
        expert_checkpoint: str | None,
        expert_env: str,
        states: int,
        full_obs: bool = False,
    ) -> FeatureRankHook:
        """Measured on ``states`` states of the vanilla-RL expert's greedy episodes, played on
        the batched engine whatever the run's backend (the gym loop's states exactly:
        tests/test_batched_analyses.py)."""
        from infodist.analysis.expert_states import cached_expert_states
        from infodist.loop.checkpoint import preserved_rng

        if not expert_checkpoint:
            raise ConfigError(
                "analysis.feature_rank_every needs the vanilla-RL expert: pass "
                "analysis.expert_checkpoint=PATH, or let the stage layer produce it "
                "(infodist.stages.cache.prepare, which python -m infodist.train runs)"
            )
        with preserved_rng():  # loading the expert builds (and seeds) a network
            fixed = cached_expert_states(
                expert_checkpoint, expert_env, states, full_obs=full_obs, backend="batched"
            )
        return cls(fixed, every_frames)

    @torch.no_grad()
    def measure(self, ctx: TrainContext) -> dict[str, float]:
        td = TensorDict({OBS_KEY: self.states}, batch_size=self.states.shape[:1])
        features = ctx.model.get_value_operator()(td).get(FEATURES_KEY)
        return {
            "analysis/erank": effective_rank(features),
            "analysis/srank": float(srank(features, self.delta)),
        }

    def before_update(self, batch: TensorDictBase, ctx: TrainContext) -> dict[str, float]:
        if ctx.frames < self.next_frames:
            return {}
        self.next_frames = (ctx.frames // self.every_frames + 1) * self.every_frames
        return self.measure(ctx)

    def state_dict(self) -> dict[str, Any]:
        """The schedule, and the rank of the model being checkpointed (module docstring)."""
        state: dict[str, Any] = {"next_frames": self.next_frames}
        if self.ctx is not None:
            record = {"frames": self.ctx.frames, "updates": self.ctx.updates}
            state["checkpoint_rank"] = {**record, **self.measure(self.ctx)}
            path = self.ctx.run_dir / FEATURE_RANK_NAME
            atomic_write_text(path, json.dumps(state["checkpoint_rank"], indent=2))
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.next_frames = state["next_frames"]
