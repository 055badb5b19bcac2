#!/usr/bin/env bash
# Lava A/B with the source fixed (issue #27 item 5; results/batched_learning/README.md): one
# gym sparse source on M1 (the curriculum's source stage, best of seeds 0-2) transferred to
# multiroom_lava with the study's transfer protocol on each backend, transfer seeds 0-7.
# Resumable: the source stage is cached, a transfer with a summary.json is skipped.
# ~45 min on a shared 2-core VM (sources ~6 min, the 16 transfers two at a time ~38 min).
# Then: python scripts/lava_ab_table.py --collect $OUT (copies the compact per-run data into
# results/batched_learning/lava_ab and prints the table and the test; COLLECT=1 does it here).
#   PY=/path/to/python bash scripts/lava_ab.sh
set -u
cd "$(dirname "$0")/.."
OUT=${OUT:-runs/lava_ab}
PY=${PY:-.venv/bin/python}
JOBS=${JOBS:-2}       # transfers trained at once
SEEDS=${SEEDS:-"0 1 2 3 4 5 6 7"}
mkdir -p "$OUT"

# 1. The source: the curriculum's source stage on the gym backend (visitation and feature-rank
# hooks on, as in every curriculum job), 3 seeds of 200k frames, the best of them in
# sources.json (infodist.stages.curriculum.best_source).
$PY -m infodist.train method=sparse env=multiroom_lava stage=source env.backend=gym \
  "cache_dir=$OUT/cache" progress=false hydra.run.dir="$OUT/source_job" \
  > "$OUT/source_job.log" 2>&1 || { echo "source stage failed: $OUT/source_job.log"; exit 1; }
SOURCE=$($PY -c "import json,sys; print(json.load(open(sys.argv[1]))['best']['run_dir'])" \
  "$OUT/source_job/sources.json")/checkpoint.pt
echo "source: $SOURCE"

# 2. The transfers: the curriculum's transfer_config as overrides on a plain run whose env is
# the curriculum's source (so no source stage runs); the composed config equals
# transfer_config's but for curriculum.source and progress, which no trainer reads.
transfer() {  # backend seed
  local dir="$OUT/$1/seed$2"
  [ -f "$dir/summary.json" ] && { echo "done: $dir"; return 0; }
  $PY -m infodist.train method=sparse env=multiroom_lava curriculum.source=multiroom_lava \
    "init_from=$SOURCE" total_frames=300000 normalize_advantage=true \
    eval.every_frames=25000 eval.episodes=100 eval.at_start=true \
    analysis.visitation=false analysis.feature_rank_every=0 \
    "env.backend=$1" "seed=$2" progress=false hydra.run.dir="$dir" \
    > "$OUT-$1-$2.log" 2>&1 && echo "finished: $dir" || echo "FAILED: $dir ($OUT-$1-$2.log)"
}
export -f transfer
export OUT PY SOURCE
for s in $SEEDS; do printf '%s %s\n' gym "$s" batched "$s"; done \
  | xargs -P "$JOBS" -L 1 bash -c 'transfer "$0" "$1"'

# 3. The recipe checked against the curriculum itself: gym seed 0 as a curriculum job on the
# cached source (stage=transfer); scripts/lava_ab_table.py compares it with $OUT/gym/seed0.
check="$OUT/curriculum_check/gym/seed0"
[ -f "$check/summary.json" ] || $PY -m infodist.train method=sparse env=multiroom_lava seed=0 \
  env.backend=gym "cache_dir=$OUT/cache" stage=transfer progress=false hydra.run.dir="$check" \
  > "$OUT/curriculum_check.log" 2>&1 || echo "FAILED: $check ($OUT/curriculum_check.log)"

# 4. Optionally copy the compact per-run data into the repo (COLLECT=1).
if [ "${COLLECT:-0}" = 1 ]; then
  PYTHONPATH=. $PY scripts/lava_ab_table.py --collect "$OUT" --data results/batched_learning/lava_ab
fi
