#!/usr/bin/env bash
# A sweep's start-up: seconds from the command's start until its populations' first update
# (the first metrics.csv row written), for a tiny 8-seed M1 sweep through
# hydra/launcher=population (4,096 frames per run, 2 workers): the parent's imports, the
# planning and the workers' start, then one iteration. One line per checkout and repeat.
# Usage: bash scripts/time_sweep_start.sh [REPEATS] [CHECKOUT ...]   (defaults: 3 .)
# A checkout is a directory holding the project (e.g. a git worktree of an older commit);
# every one runs with this checkout's .venv.
set -euo pipefail
repeats=${1:-3}; shift || true
checkouts=("$@"); [ ${#checkouts[@]} -eq 0 ] && checkouts=(.)
PY=${PY:-$(pwd)/.venv/bin/python}
for repeat in $(seq "$repeats"); do
  for checkout in "${checkouts[@]}"; do
    root=$(mktemp -d)
    start=$(date +%s.%N)
    (cd "$checkout" && $PY -m infodist.train -m hydra/launcher=population method=sparse \
      seed=0,1,2,3,4,5,6,7 total_frames=4096 progress=false \
      cache_dir="$root/cache" hydra.sweep.dir="$root/sweep" > "$root/log" 2>&1)
    $PY - "$root" "$start" "$checkout" "$repeat" <<'PYEOF'
import pathlib, sys
root, start, checkout, repeat = sys.argv[1], float(sys.argv[2]), sys.argv[3], sys.argv[4]
first = min(p.stat().st_mtime for p in pathlib.Path(root).rglob("metrics.csv")) - start
print(f"{checkout} (repeat {repeat}): first update {first:.1f} s after the command started")
PYEOF
    rm -rf "$root"
  done
done
