# Sparse PPO given InfODist's total env frames on M1 (issue 29): does method=infodist beat
# plain PPO that may spend everything InfODist's source stage spends, or only one that trains
# on a third less? InfODist's source stage (conf/method/infodist.yaml, per source seed s):
#   its student                      200,704 frames (200,000 rounded up to 98 batches of 2,048)
#   its teacher (needs.teacher: the  200,704 frames (method.teacher_frames, sparse PPO on M1,
#     cached sparse run of seed s)                    seed s, the same rounding)
#   its 2,000 demonstrations          ~25,000 frames (the teacher plays greedily on fresh
#     layouts until 2,000 succeed; failures cost their 40 steps too:
#     python -m scripts.demo_frames CACHE/teachers/sparse-multiroom_n2-seed{0,1}-...:
#     seed 0 2,149 attempts, 19,025 + 5,960 = 24,985; seed 1 2,174, 18,900 + 6,960 = 25,860)
#   total                            ~426,400 (426,393 and 427,268 on seeds 0 and 1)
# Not counted, for any method: greedy evaluation episodes and the analyses' episodes (the
# feature-rank expert, the reward probe), which no method learns from.
# 425,984 = 208 batches of 2,048: within 0.3% of both measured totals, trained exactly.
defaults:
  - sparse
  - _self_

name: sparse_matched
# The curriculum's source stage trains this many frames instead of curriculum.source_frames
# (infodist.stages.curriculum.source_frames); a direct run on M1 still trains total_frames.
source_frames: 425984
