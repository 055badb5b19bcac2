#!/usr/bin/env bash
# Proof that a refactor changed no number: train the same jobs at two git revisions and compare
# their metrics.csv cell by cell (wall-clock time/ columns excepted).
# Usage: bash scripts/compare_revisions.sh OLD_REV NEW_REV [FRAMES] [TEACHER_FRAMES]
# Each revision runs in its own worktree under /tmp/infodist-compare/<rev> with its own cache,
# using this checkout's .venv; prints one line per job: identical, or the differing cells.
set -euo pipefail
old=$(git rev-parse --short "$1"); new=$(git rev-parse --short "$2")
frames=${3:-40960}; teacher=${4:-200000}
PY=${PY:-$(pwd)/.venv/bin/python}
base=/tmp/infodist-compare
jobs=("method=sparse" "method=infodist method.teacher_frames=$teacher"
      "method=explore method.guide_frames=$teacher" "method=distill")
for rev in "$old" "$new"; do
  dir=$base/$rev
  [[ -d $dir ]] || git worktree add -q --detach "$dir" "$rev"
  for job in "${jobs[@]}"; do
    name=${job%% *}; name=${name#method=}
    # shellcheck disable=SC2086
    (cd "$dir" && $PY -m infodist.train $job seed=0 total_frames="$frames" progress=false \
      hydra.run.dir="runs/compare/$name" > "runs-$name.log" 2>&1) \
      || { echo "failed: $rev $job (see $dir/runs-$name.log)"; exit 1; }
  done
done
for job in "${jobs[@]}"; do
  name=${job%% *}; name=${name#method=}
  $PY - "$base/$old/runs/compare/$name/metrics.csv" "$base/$new/runs/compare/$name/metrics.csv" "$name" <<'EOF'
import csv, sys
a, b, name = sys.argv[1:]
def rows(path):
    with open(path, newline="") as handle:
        return [{k: v for k, v in r.items() if not k.startswith("time/")} for r in csv.DictReader(handle)]
ra, rb = rows(a), rows(b)
cells = sum(len(r) for r in ra)
diff = [(i, k) for i, (x, y) in enumerate(zip(ra, rb)) for k in set(x) | set(y) if x.get(k) != y.get(k)]
same_len = len(ra) == len(rb)
print(f"{name}: {len(ra)} rows, {cells} cells, {'identical' if same_len and not diff else f'{len(diff)} differing cells, e.g. {diff[:3]}'}")
EOF
done
