# study2 (results/study2/PLAN.md): results/study's protocol (conf/curriculum/study.yaml) with
# the source stages always on the gym envs (their visitation analysis and JSRL's roll-in run
# only there; the transfers run on the plan's BACKEND) and the lava budgets the pilot decides
# (scripts/study2_pilot.sh; PLAN.md, "Budgets"). ??? is a placeholder: a job composed with it
# stops naming the key, and scripts/study2.py refuses to start until both are filled in.
defaults:
  - study
  - _self_

source_backend: gym
transfer_budgets:
  multiroom_n3: 100000
  multiroom_ball: 100000
  multiroom_key: 400000
  multiroom_box: 400000
  multiroom_lava: TBD      # pilot: PLAN.md "Budgets"
  multiroom_n3_lava: TBD   # pilot: PLAN.md "Budgets"
