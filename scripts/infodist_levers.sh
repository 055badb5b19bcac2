#!/usr/bin/env bash
# InfODist's cost levers on M1 (results/infodist_reward/levers.md): each variant x seed
# trains the 200k-frame M1 stage (teacher: the cached 200k-frame sparse PPO of the same seed,
# trained first where the cache lacks it), then scores its final reward on 50 fresh layouts
# and appends one JSON line (the quality metrics, frames to greedy 0.9, final success and
# the run's wall seconds) to $OUT.
# Usage: CACHE=DIR OUT=FILE bash scripts/infodist_levers.sh NAME "OVERRIDES" SEED [SEED ...]
# Runs land in runs/infodist_levers/NAME/seed<k>; rerunning resumes or skips finished runs.
# method.quality_layouts=0: the in-training probe is off (training columns are bit-identical
# with it, tests/test_infodist.py), the final reward is scored by the command instead.
set -euo pipefail
PY=${PY:-.venv/bin/python}
CACHE=${CACHE:-cache}
OUT=${OUT:-results/infodist_reward/levers.jsonl}
name=$1; overrides=$2; shift 2
for seed in "$@"; do
  dir=runs/infodist_levers/$name/seed$seed
  mkdir -p "$(dirname "$dir")"
  start=$(date +%s)
  # shellcheck disable=SC2086
  $PY -m infodist.train env.backend=gym $overrides method.quality_layouts=0 torch_threads=1 seed="$seed" \
    cache_dir="$CACHE" run_dir="$dir" progress=false > "$dir.log" 2>&1 \
    || { echo "failed: $name seed $seed (see $dir.log)" >&2; continue; }
  wall=$(( $(date +%s) - start ))
  $PY -m infodist.reward_quality checkpoint="$dir/checkpoint.pt" layouts=50 seed=0 \
    | $PY -c "
import json, sys
d = json.loads(sys.stdin.read())
s = json.load(open('$dir/summary.json'))
d.update(variant='$name', overrides='$overrides', train_seed=$seed, wall_s=$wall,
         setup_time_s=s.get('setup_time_s'), train_time_s=s.get('train_time_s'),
         frames_to_threshold=s.get('frames_to_threshold'), final_success=s.get('final_success'))
print(json.dumps(d))" >> "$OUT"
done
