# Local parallel preset (hydra-joblib-launcher): one process per job, 2 jobs at a time.
# Each job keeps torch_threads=1 (the default), so jobs never oversubscribe the cores.
defaults:
  - joblib

n_jobs: 2
