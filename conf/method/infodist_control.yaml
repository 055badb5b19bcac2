# The constant-f control of InfODist (results/infodist_reward): the same run, teacher and
# demonstrations, but the proximity ensemble is never trained (no pre-training, no online
# updates), so only the terminal rule f(goal) = goal_proximity acts: an episode's return is
# goal_proximity - f(s_0) on success and ~0 otherwise, a success bonus. A learned reward that
# is informative must beat this on M1. An untrained ensemble's view hardly matters (its f is
# near-constant either way), so the control keeps infodist_paper's cheap 7x7 view.
defaults:
  - infodist_paper
  - _self_

name: infodist_control
pretrain_epochs: 0
min_failures: 1000000000
