#!/usr/bin/env bash
# Rescore every finished run under runs/infodist_reward with the current metrics
# (python -m infodist.reward_quality, 50 fresh layouts of seed 0) into
# results/infodist_reward/quality.jsonl, replacing it.
set -euo pipefail
PY=${PY:-.venv/bin/python}
out=results/infodist_reward/quality.jsonl
tmp=$(mktemp)
for ckpt in runs/infodist_reward/*/seed*/checkpoint.pt; do
  dir=$(dirname "$ckpt"); variant=$(basename "$(dirname "$dir")"); seed=${dir##*seed}
  [[ -f $dir/summary.json ]] || continue
  $PY -m infodist.reward_quality checkpoint="$ckpt" layouts=50 seed=0 2>/dev/null \
    | $PY -c "import json,sys; d=json.loads(sys.stdin.read()); d['variant']='$variant'; d['train_seed']=$seed; print(json.dumps(d))" \
    >> "$tmp" || echo "skipped $ckpt (not an InfODist checkpoint?)" >&2
done
mv "$tmp" "$out"
