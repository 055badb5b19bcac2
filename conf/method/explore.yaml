# Jump-Start RL ("Explore", Uchendu et al. 2022) with the paper's adaptive roll-in: a guide
# (a trained M1 agent) acts for the first h steps of each episode, then the learner; per env
# h starts at R, -1 after a solved episode, +1 after a failed one, kept in [0, R]. Guide
# steps are not the learner's data (train_mask). With max_horizon=0 this is plain PPO.
name: explore
source_stage: true
max_horizon: 10        # R: initial and maximal roll-in length
guide: null            # checkpoint.pt of the guide; null -> cached sparse teacher of this seed
guide_frames: 200000   # budget of that cached teacher (plain PPO's default M1 budget)
needs:                 # produced by the stage layer (infodist.stages.cache.prepare) before training
  teacher:
    frames: ${method.guide_frames}
    into: guide          # the method key its checkpoint path fills, when null
    unless: {max_horizon: 0}  # plain PPO: no guide
hooks:
  - _target_: infodist.methods.jsrl.JumpStart
    max_horizon: ${method.max_horizon}
    guide: ${method.guide}
batch_transforms: []
loss:
  _target_: infodist.loop.ppo.make_ppo_loss
