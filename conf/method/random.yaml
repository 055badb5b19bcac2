# PPO from scratch on the target: no source stage (the curriculum skips it), plain ClipPPOLoss.
name: random
source_stage: false
hooks: []
batch_transforms: []
loss:
  _target_: infodist.loop.ppo.make_ppo_loss
