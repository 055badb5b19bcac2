#!/usr/bin/env bash
# The paper's study at reduced budgets (conf/sweep/paper_small.yaml), resumable:
# source stages and finished jobs are detected and skipped on a rerun.
#   1. every method's source stage (3 seeds each, dense only for the feature-rank study),
#   2. transfer of the best seed to the six targets, 2 transfer seeds,
#   3. the report into results/paper-small/.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
JOBS=${JOBS:-2}
"$PY" -m infodist.train +sweep=paper_small env.backend=gym hydra/launcher=local hydra.launcher.n_jobs="$JOBS" \
  stage=source env=multiroom_n3 seed=0 method=infodist,explore,distill,sparse,capacity,dense \
  hydra.sweep.dir=runs/paper-small/sources progress=false
"$PY" -m infodist.train +sweep=paper_small env.backend=gym hydra/launcher=local hydra.launcher.n_jobs="$JOBS" \
  progress=false
"$PY" -m infodist.report runs/paper-small --out results/paper-small
