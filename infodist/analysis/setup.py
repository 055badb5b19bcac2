"""Builds the analysis hooks a config asks for (shared by every method)."""

from __future__ import annotations

from omegaconf import DictConfig, OmegaConf

from infodist.hooks import TrainingHook


def expert_config(cfg: DictConfig) -> DictConfig:
    """The vanilla-RL expert's stage: sparse PPO on ``analysis.expert_env``, analysis off."""
    from infodist.cache import CONF_DIR, with_method

    env = OmegaConf.load(CONF_DIR / "env" / f"{cfg.analysis.expert_env}.yaml")
    env.full_obs = cfg.env.full_obs
    expert = with_method(
        cfg,
        "sparse",
        seed=int(cfg.analysis.expert_seed),
        total_frames=int(cfg.analysis.expert_frames),
        init_from=None,
        analysis={"visitation": False, "feature_rank_every": 0},
    )
    OmegaConf.update(expert, "env", env, merge=False)
    return expert


def analysis_hooks(cfg: DictConfig) -> list[TrainingHook]:
    from infodist.analysis.hooks import FeatureRankHook, VisitationHook

    hooks: list[TrainingHook] = []
    if cfg.analysis.visitation:
        hooks.append(VisitationHook())
    if cfg.analysis.feature_rank_every:
        from infodist.analysis.expert_states import cached_expert_states
        from infodist.cache import cached_stage
        from infodist.checkpoint import preserved_rng

        with preserved_rng():  # loading the expert builds (and seeds) a network
            expert_dir = cached_stage(expert_config(cfg), "teachers")
            states = cached_expert_states(
                expert_dir / "checkpoint.pt",
                cfg.analysis.expert_env,
                cfg.analysis.feature_rank_states,
                full_obs=cfg.env.full_obs,
            )
        hooks.append(FeatureRankHook(states, cfg.analysis.feature_rank_every))
    return hooks
