# Top-level config of `python -m infodist.train`. Every field is documented in
# infodist/config.py (TrainConfig); pick components with the groups below, e.g.
#   python -m infodist.train method=infodist env=multiroom_lava seed=1 lr=3e-4
defaults:
  - base_schema
  - method: sparse
  - env: multiroom_n2
  - logger: csv
  - _self_

run_dir: ${hydra:runtime.output_dir}

hydra:
  job:
    chdir: false
    config:
      override_dirname:
        # keys that do not change the result (or are already in the path) stay out of it
        exclude_keys: [method, env, seed, total_frames, logger, progress, torch_threads,
                       num_workers, pipeline, fast_rollout, raw_fps_frames, cache_dir, hydra.run.dir]
  run:
    dir: runs/${method.name}/${env.name}/${infodist.run_name:${hydra:job.override_dirname}}/seed${seed}
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${method.name}/${env.name}/${infodist.run_name:${hydra:job.override_dirname}}/seed${seed}
