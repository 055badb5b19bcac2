"""Builds the analysis hooks a config asks for (shared by every method)."""

from __future__ import annotations

from omegaconf import DictConfig

from infodist.errors import ConfigError
from infodist.hooks import TrainingHook


def analysis_hooks(cfg: DictConfig) -> list[TrainingHook]:
    from infodist.analysis.hooks import FeatureRankHook, VisitationHook

    hooks: list[TrainingHook] = []
    if cfg.analysis.visitation:
        hooks.append(VisitationHook())
    if cfg.analysis.feature_rank_every:
        from infodist.analysis.expert_states import cached_expert_states
        from infodist.checkpoint import preserved_rng

        if not cfg.analysis.get("expert_checkpoint"):
            raise ConfigError(
                "analysis.feature_rank_every needs the vanilla-RL expert: pass "
                "analysis.expert_checkpoint=PATH, or let the stage layer produce it "
                "(infodist.cache.prepare, which python -m infodist.train runs)"
            )
        with preserved_rng():  # loading the expert builds (and seeds) a network
            states = cached_expert_states(
                cfg.analysis.expert_checkpoint,
                cfg.analysis.expert_env,
                cfg.analysis.feature_rank_states,
                full_obs=cfg.env.full_obs,
            )
        hooks.append(FeatureRankHook(states, cfg.analysis.feature_rank_every))
    return hooks
