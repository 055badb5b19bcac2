# Plain PPO on the environment's sparse reward (vanilla curriculum learning).
name: sparse
source_stage: true    # false -> no source stage: PPO from scratch on the target (random)
hooks: []             # TrainingHook objects (infodist/loop/hooks.py) this method adds
batch_transforms: []  # TorchRL Transforms applied to each collected batch before GAE
loss:                 # factory (model, ppo) -> LossModule; plain ClipPPOLoss here
  _target_: infodist.loop.ppo.make_ppo_loss
