#!/usr/bin/env bash
# InFeR ("capacity") on M1: the paper's procedure, a small search over where the heads read,
# beta and alpha for M1 performance comparable to plain PPO (results/baselines/infer_sweep.md).
# Usage: bash scripts/infer_sweep.sh FEATURES "BETA:ALPHA ..." SEED [SEED ...]
# Runs land in runs/infer_sweep/<features>-b<beta>-a<alpha>/seed<k>; rerunning skips finished
# runs (the trainer resumes or returns at once). Table: python scripts/infer_sweep_table.py
set -euo pipefail
PY=${PY:-.venv/bin/python}
features=$1; grid=$2; shift 2
for seed in "$@"; do
  for point in $grid; do
    beta=${point%%:*}; alpha=${point##*:}
    dir=runs/infer_sweep/$features-b$beta-a$alpha/seed$seed
    $PY -m infodist.train method=capacity env=multiroom_n2 env.backend=gym seed="$seed" \
      progress=false \
      method.features="$features" method.beta="$beta" method.alpha="$alpha" run_dir="$dir" \
      > /dev/null 2>&1 || echo "failed: $dir (see $dir/train.log)" >&2
  done
done
