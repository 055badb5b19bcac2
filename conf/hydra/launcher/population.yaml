# Population preset (infodist/launcher.py): every job is planned in its own dir, then
# consecutive plain-PPO runs that can share every op (a sweep's transfers) train as stacked
# populations of up to `size` runs, `n_jobs` worker processes at a time; other runs train
# alone. Same per-run dirs, checkpoints and summaries as hydra/launcher=local.
_target_: hydra_plugins.infodist_population.PopulationLauncher
size: 8
n_jobs: 2
