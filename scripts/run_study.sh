#!/usr/bin/env bash
# The decisive study (conf/sweep/study.yaml, results/study), resumable: rerun to continue.
#   1. the hard targets (key, box, lava, n3_lava) x transfer seeds 0-2, seed-major;
#   2. n3 and ball x 3 transfer seeds;
#   3. dense's source stage for the feature-rank figure;
#   4. the hard targets' transfer seeds 3-4;
#   5. the report into results/study/.
# LAUNCHER=population (default) trains each (seed, target)'s transfers as one stacked
# population (infodist/launcher.py; the same runs as LAUNCHER=local to float rounding);
# STUDY_SEEDS / LATE_SEEDS / EASY_SEEDS narrow a run.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
JOBS=${JOBS:-2}
common=(+sweep=study env.backend=gym hydra/launcher="${LAUNCHER:-population}" hydra.launcher.n_jobs="$JOBS"
  progress=false)
"$PY" -m infodist.train "${common[@]}" seed="${STUDY_SEEDS:-0,1,2}"
"$PY" -m infodist.train "${common[@]}" seed="${EASY_SEEDS:-0,1,2}" env=multiroom_n3,multiroom_ball
"$PY" -m infodist.train "${common[@]}" stage=source env=multiroom_n3 seed=0 method=dense \
  hydra.sweep.dir=runs/study/sources
"$PY" -m infodist.train "${common[@]}" seed="${LATE_SEEDS:-3,4}"
"$PY" -m infodist.report runs/study --out results/study
