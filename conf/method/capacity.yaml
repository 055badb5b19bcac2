# InFeR ("Capacity", Lyle et al. 2022): PPO plus a regression of k linear heads on the
# critic's penultimate features onto beta x the outputs of the frozen initial network
# (losses/infer.py). Defaults are Lyle et al.'s; the M1 sweep is results/baselines/infer_sweep.md.
name: capacity
source_stage: true
k: 10          # auxiliary linear heads on critic_features
beta: 100.0    # amplification of the initial network's head outputs
alpha: 0.1     # weight of the InFeR term (summed over heads, mean over states)
hooks: []
batch_transforms: []
loss:
  _target_: losses.infer.make_infer_loss
  k: ${method.k}
  beta: ${method.beta}
  alpha: ${method.alpha}
