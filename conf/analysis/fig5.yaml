# Both Fig. 5 analyses on, for a single run: python -m infodist.train analysis=fig5
defaults:
  - default

visitation: true
feature_rank_every: 20480
