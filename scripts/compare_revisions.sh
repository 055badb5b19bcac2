#!/usr/bin/env bash
# Proof that a refactor changed no number: train the same jobs at two git revisions and compare
# their metrics.csv cell by cell (wall-clock time/ columns excepted) and their summary.json
# entry by entry (clocks and rates excepted).
# Usage: bash scripts/compare_revisions.sh OLD_REV NEW_REV [FRAMES] [TEACHER_FRAMES]
# Each revision runs in its own worktree under /tmp/infodist-compare/<rev> with its own cache,
# using this checkout's .venv; prints one line per job: identical, or the differing cells.
# Every job trains in two sittings (FRAMES/2, then resumed to FRAMES), so the resume path is
# compared too; a 3-seed sparse sweep through hydra/launcher=population adds a population.
# A revision whose runs already exist is not retrained (delete its worktree to redo it).
# OLD_EXTRA / NEW_EXTRA: overrides added at one revision only, e.g. NEW_EXTRA=env.backend=gym
# to compare a revision from before the batched default (issue 27) with the gym backend.
set -euo pipefail
old=$(git rev-parse --short "$1"); new=$(git rev-parse --short "$2")
frames=${3:-40960}; teacher=${4:-200000}
half=$((frames / 2))
PY=${PY:-$(pwd)/.venv/bin/python}
base=/tmp/infodist-compare
jobs=("method=sparse" "method=infodist method.teacher_frames=$teacher"
      "method=explore method.guide_frames=$teacher" "method=distill" "method=capacity")
names=()
for job in "${jobs[@]}"; do name=${job%% *}; names+=("${name#method=}"); done
for rev in "$old" "$new"; do
  dir=$base/$rev
  extra=${OLD_EXTRA:-}; [[ $rev == "$new" ]] && extra=${NEW_EXTRA:-}
  [[ -d $dir ]] || git worktree add -q --detach "$dir" "$rev"
  for i in "${!jobs[@]}"; do
    job=${jobs[$i]}; name=${names[$i]}
    [[ -f $dir/runs/compare/$name/summary.json ]] && continue
    for budget in "$half" "$frames"; do
      # shellcheck disable=SC2086
      (cd "$dir" && $PY -m infodist.train $job $extra seed=0 total_frames="$budget" progress=false \
        hydra.run.dir="runs/compare/$name" >> "runs-$name.log" 2>&1) \
        || { echo "failed: $rev $job (see $dir/runs-$name.log)"; exit 1; }
    done
  done
  if [[ ! -f $dir/runs/compare/population/sparse/multiroom_n2/default/seed2/summary.json ]]; then
    # shellcheck disable=SC2086
    (cd "$dir" && $PY -m infodist.train -m hydra/launcher=population hydra.launcher.n_jobs=1 \
      method=sparse $extra seed=0,1,2 total_frames="$frames" progress=false \
      hydra.sweep.dir=runs/compare/population > runs-population.log 2>&1) \
      || { echo "failed: $rev population (see $dir/runs-population.log)"; exit 1; }
  fi
done
pairs=()
for name in "${names[@]}"; do pairs+=("$name" "runs/compare/$name/metrics.csv"); done
for seed in 0 1 2; do
  pairs+=("population-seed$seed" "runs/compare/population/sparse/multiroom_n2/default/seed$seed/metrics.csv")
done
$PY - "$base/$old" "$base/$new" "${pairs[@]}" <<'EOF'
import csv, json, pathlib, sys
old, new, *pairs = sys.argv[1:]
# what a summary holds besides the clocks (wall, training and set-up time, rates)
CLOCKS = {"wall_time_s", "train_time_s", "setup_time_s", "fps", "raw_env_fps", "fps_over_raw"}
def summary(metrics_path):
    data = json.loads(pathlib.Path(metrics_path).with_name("summary.json").read_text())
    return {k: v for k, v in data.items() if k not in CLOCKS}
def rows(path):
    with open(path, newline="") as handle:
        return [{k: v for k, v in r.items() if not k.startswith("time/")} for r in csv.DictReader(handle)]
for name, rel in zip(pairs[::2], pairs[1::2]):
    ra, rb = rows(f"{old}/{rel}"), rows(f"{new}/{rel}")
    cells = sum(len(r) for r in ra)
    diff = [(i, k) for i, (x, y) in enumerate(zip(ra, rb)) for k in set(x) | set(y) if x.get(k) != y.get(k)]
    same = len(ra) == len(rb) and not diff
    columns = sorted({k for _, k in diff})  # which columns differ, and which exist at one side only
    only = sorted(set(rb[0]) ^ set(ra[0])) if ra and rb else []
    print(f"{name}: {len(ra)} rows, {cells} cells, {'identical' if same else f'{len(diff)} differing cells (rows {len(ra)} v {len(rb)}), e.g. {diff[:3]}; columns {columns}; at one revision only {only}'}")
    sa, sb = (summary(f"{root}/{rel}") for root in (old, new))
    keys = sorted(set(sa) | set(sb))
    differ = [k for k in keys if sa.get(k) != sb.get(k)]
    print(f"{name} summary.json: {len(keys)} entries, {'identical' if not differ else f'differing: ' + ', '.join(f'{k} {sa.get(k)!r} v {sb.get(k)!r}' for k in differ)}")
EOF
