#!/usr/bin/env bash
# InfODist reward ablations on M1 (results/infodist_reward): every variant x seed trains a
# 200k-frame InfODist (or sparse) stage, then its final reward is scored on 50 fresh layouts.
# Usage: bash scripts/infodist_reward_ablations.sh NAME "OVERRIDES" SEED [SEED ...]
# Runs land in runs/infodist_reward/NAME/seed<k>; scores append to
# results/infodist_reward/quality.jsonl. Rerunning resumes or skips finished runs.
set -euo pipefail
PY=${PY:-.venv/bin/python}
name=$1; overrides=$2; shift 2
for seed in "$@"; do
  dir=runs/infodist_reward/$name/seed$seed
  # shellcheck disable=SC2086
  $PY -m infodist.train env.backend=gym $overrides seed="$seed" run_dir="$dir" progress=false > /dev/null 2>&1 \
    || { echo "failed: $name seed $seed (see $dir/train.log)" >&2; continue; }
  if [[ $overrides == *method=infodist* ]]; then
    $PY -m infodist.reward_quality checkpoint="$dir/checkpoint.pt" layouts=50 seed=0 \
      | $PY -c "import json,sys; d=json.loads(sys.stdin.read()); d['variant']='$name'; d['train_seed']=$seed; print(json.dumps(d))" \
      >> results/infodist_reward/quality.jsonl
  fi
done
