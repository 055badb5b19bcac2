#!/usr/bin/env bash
# Wall clock of a whole sweep as a user runs it: 8 default M1 seeds through
# hydra/launcher=population (planning, each population's raw-rate reading, training, final
# evaluations; only progress=false added), per backend; trained frames per wall second.
# Compare with the raw rows of `make bench` (plain minigrid on the same cores) measured in
# the same sitting.
# Usage: bash scripts/time_sweep.sh [FRAMES] [BACKENDS]   (defaults: 102400 "gym batched")
# A backend "compiled" is env.backend=batched compile_env=true (each population process
# compiles the engine's step once; the compile is in the wall clock).
set -euo pipefail
frames=${1:-102400}; backends=${2:-gym batched}
PY=${PY:-.venv/bin/python}
root=$(mktemp -d)
for backend in $backends; do
  options=(env.backend="$backend")
  [ "$backend" = compiled ] && options=(env.backend=batched compile_env=true)
  start=$(date +%s.%N)
  $PY -m infodist.train -m hydra/launcher=population method=sparse seed=0,1,2,3,4,5,6,7 \
    total_frames="$frames" "${options[@]}" progress=false \
    cache_dir="$root/cache" hydra.sweep.dir="$root/$backend" > "$root/$backend.log" 2>&1
  end=$(date +%s.%N)
  grep -h "groups" "$root/$backend.log" | tail -1 || true
  $PY - "$root/$backend" "$backend" "$start" "$end" <<'PYEOF'
import json, pathlib, sys
root, backend, start, end = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4])
paths = list(pathlib.Path(root).rglob("summary.json"))
summaries = [json.loads(p.read_text()) for p in paths]
frames, wall = sum(s["frames"] for s in summaries), end - start
evals = sum(s["wall_time_s"] - s["train_time_s"] for s in summaries) / max(1, len(summaries))
# Where the wall went, from each summary's write time (its run's end) and its wall (since
# its sitting opened): the first sitting's opening, when the runs ended (a population's
# runs end together; ends less than 0.5 s apart print as one), the command's exit.
if summaries:
    ends = sorted(p.stat().st_mtime - start for p in paths)
    opened = min(p.stat().st_mtime - start - s["wall_time_s"] for p, s in zip(paths, summaries))
    groups = [[ends[0]]]
    for t in ends[1:]:
        (groups[-1].append(t) if t - groups[-1][-1] < 0.5 else groups.append([t]))
    print(f"{backend}: the first run's sitting opened {opened:.1f} s after the command started; "
          f"runs ended at {', '.join(f'{g[-1]:.1f}' for g in groups)} s; exit at {wall:.1f} s")
print(f"{backend}: {len(summaries)} runs, {frames} frames in {wall:.1f} s wall = "
      f"{frames / wall:,.0f} trained frames/s; per run {evals:.1f} s of its wall not training")
PYEOF
done
rm -rf "$root"
