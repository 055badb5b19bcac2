# The measured protocol, the default of every curriculum job: what results/study and
# results/paper-small ran (3 source seeds of 200k frames, the best transferred), so a bare
# `python -m infodist.train method=M env=E`, a sweep and the study train the same thing.
# Transfer PPO normalises advantages: without it (torch-ac's default) transferred M1 policies
# collapsed, entropy rising to ln 7 (the unnormalised sparse-reward advantages are too small
# against the entropy bonus on unfamiliar states; results/paper-small/README.md), and a lava
# transfer reached greedy 0.06-0.16 instead of 0.72-0.75. Per-target budgets follow how hard
# plain PPO finds each target (results/paper-small/README.md).
source: multiroom_n2
source_seeds: 3
replicate: 0  # replicate r: source seeds r*source_seeds .. (r+1)*source_seeds - 1
source_frames: 200000  # a method may set its own (method.source_frames: sparse_matched)
source_backend: null   # env.backend of the source stages; null = the job's
transfer_frames: 300000
eval_every: 25000
eval_episodes: 100
transfer_ppo:
  normalize_advantage: true
transfer_budgets:
  multiroom_n3: 100000
  multiroom_ball: 100000
  multiroom_lava: 300000
  multiroom_key: 400000
  multiroom_box: 400000
  multiroom_n3_lava: 400000
source_analysis: true
analysis_every: 20480
