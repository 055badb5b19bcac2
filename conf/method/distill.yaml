# ITER ("Distill", Igl et al. 2021): plain RL for an initial phase, then back-to-back
# distillation phases; at each phase start the old student becomes the teacher (hot-swapped
# into the acting model) and a fresh student is distilled from it, alpha annealed 1 -> 0.
# The teacher collects the data. The final network (what transfers) is the acting model at
# the end: with total_frames = initial_frames + n * phase_frames (200k = 40k + 4 x 40k) that
# is the last phase's fully annealed student, promoted at the budget's end
# (infodist/methods/iter.py).
#
# Phase lengths, scaled to our budget: rl-iter runs 4e7-frame phases on 3e8 frames (an
# initial RL phase + 6.5 distillation phases, 13% of the budget each). On the default
# 200k-frame budget we use five 40k-frame fifths: an initial RL phase + 4 distillation
# phases of 20 PPO iterations each (2048-frame batches), so that a fresh student gets ~80
# epochs of teacher data to catch up before it is swapped in.
name: distill
source_stage: true
initial_frames: 40000   # plain RL before the first distillation phase
phase_frames: 40000     # length of each distillation phase (alpha 1 -> 0 linearly)
policy_coef: 1.0        # weight of KL(sg pi_T || pi_S) inside the alpha term
value_coef: 0.5         # weight of (sg V_T - V_S)^2 inside the alpha term
hooks:
  - _target_: infodist.methods.iter.ITERSchedule
    initial_frames: ${method.initial_frames}
    phase_frames: ${method.phase_frames}
batch_transforms: []
loss:
  _target_: infodist.losses.distillation.make_iter_loss
  policy_coef: ${method.policy_coef}
  value_coef: ${method.value_coef}
