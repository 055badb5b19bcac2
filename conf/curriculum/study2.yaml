# study2 (results/study2/PLAN.md): results/study's protocol (conf/curriculum/study.yaml) on one
# backend for the whole study: the source stages follow the job's env.backend (the plan's
# BACKEND; curriculum.source_backend stays null: JSRL's roll-in and the visit counter run on
# the batched engine too), and the lava budgets the pilot decides (scripts/study2_pilot.sh;
# PLAN.md, "Budgets": 400k and 500k, frozen before any study run).
defaults:
  - study
  - _self_

transfer_budgets:
  multiroom_n3: 100000
  multiroom_ball: 100000
  multiroom_key: 400000
  multiroom_box: 400000
  multiroom_lava: 400000     # the pilot and the cost gate: PLAN.md "Budgets"
  multiroom_n3_lava: 500000  # the pilot and the cost gate: PLAN.md "Budgets"
