# Analyses logged to metrics.csv while training (the paper's Fig. 5), built like a method's
# hooks: every entry under `hooks` is a TrainingHook instantiated by the trainer, skipped when
# its `enabled` is false or 0. The flags they read (analysis.visitation, ...) are documented in
# infodist/config.py (AnalysisConfig); the curriculum turns both on in its source stages.
# Add an analysis: a TrainingHook (infodist/analysis/hooks.py) and one entry here. A hook that
# must measure inside the env declares a gymnasium wrapper (TrainingHook.env_wrappers).
hooks:
  - _target_: infodist.analysis.hooks.VisitationHook
    enabled: ${analysis.visitation}
  - _target_: infodist.analysis.hooks.FeatureRankHook.from_expert
    enabled: ${analysis.feature_rank_every}
    every_frames: ${analysis.feature_rank_every}
    expert_checkpoint: ${analysis.expert_checkpoint}  # filled by the stage layer
    expert_env: ${analysis.expert_env}
    states: ${analysis.feature_rank_states}
    full_obs: ${env.full_obs}
