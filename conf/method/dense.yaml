# "Dense": the sparse M1 reward plus zero-mean Gaussian noise at every step -- dense but not
# informative (infodist/transforms/dense_noise.py), applied to each collected batch before GAE.
# noise_std=0.03 is of the order of the per-step decrement of the goal reward itself
# (1 - 0.9 t / 40 falls by 0.0225 per step): every step's reward changes as much as one
# step of the sparse signal is worth, with no information about the task. On M1 it slows
# PPO down without always stopping it (results/baselines/results.md): 0.01 is
# indistinguishable from sparse, 0.1 drowns the goal reward and nothing is learnt.
name: dense
source_stage: true
noise_std: 0.03
hooks: []
batch_transforms:
  - _target_: infodist.transforms.dense_noise.GaussianRewardNoise
    std: ${method.noise_std}
    seed: ${seed}
loss:
  _target_: infodist.loop.ppo.make_ppo_loss
