# "Dense": the sparse M1 reward plus zero-mean Gaussian noise at every step -- dense but not
# informative (transforms/dense_noise.py), applied to each collected batch before GAE.
# noise_std=0.1 is a tenth of the largest goal reward (1 - 0.9 t / 40 lies in [0.1, 1]):
# every step gets a reward of the same order as the sparse signal's differences, while the
# noise in a GAE advantage (std 0.1 / sqrt(1 - (0.99 * 0.95)^2) ~ 0.3) stays below a typical
# success reward (~0.75), so PPO still sees the goal through it.
name: dense
source_stage: true
noise_std: 0.1
hooks: []
batch_transforms:
  - _target_: transforms.dense_noise.GaussianRewardNoise
    std: ${method.noise_std}
    seed: ${seed}
loss:
  _target_: infodist.ppo.make_ppo_loss
