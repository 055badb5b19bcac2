# InfODist (paper section 3.2) with the most informative learned reward measured on M1
# (results/infodist_reward/README.md, "Doors the labels never show"): infodist_paper's method and
# labels, with a proximity ensemble that
#   - sees the full 13x13 grid as one-hot cells while the policy keeps its 7x7 view (the reward
#     model is only used in training, like an asymmetric critic);
#   - does not see whether doors are open or closed: the paper's labels never show a door
#     closed again behind the agent (no demonstration does it, a student that does mostly
#     fails), so a proximity that sees door states learns such states are far from the goal;
#   - is pre-trained on 2,000 teacher demonstrations for 20 epochs and takes 4 online steps per
#     PPO iteration.
# Only what the paper's InfODist may use: a teacher's demonstrations, the student's own episodes
# and goal termination. method=infodist_paper is the paper's 7x7 setting.
defaults:
  - infodist_paper
  - _self_

name: infodist
proximity_obs: full
proximity_input: onehot
proximity_door_state: false
demo_count: 2000
pretrain_epochs: 20
proximity_samples: 512
