# Slurm preset (hydra-submitit-launcher): one CPU job per (method, env, seed).
# Override per cluster: hydra.launcher.partition=cpu hydra.launcher.cpus_per_task=2
#   hydra.launcher.mem_gb=8 hydra.launcher.timeout_min=600
defaults:
  - submitit_slurm

cpus_per_task: 2
mem_gb: 8
timeout_min: 600
partition: null
array_parallelism: 256
