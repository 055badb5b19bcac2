#!/usr/bin/env bash
# study2's pilot (results/study2/PLAN.md, "Budgets"): how long lava and n3_lava must run for
# the best method's curve to flatten. Explore (results/study's best on both lava targets)
# from its own best-of-3 source (replicate 99: source seeds 297-299, disjoint from every study
# seed, so no pilot run or source is study data), 3 transfer seeds per target for 1.2M frames
# on the study's backend, evaluated as the study evaluates. Resumable: rerun to continue.
#   BACKEND=batched bash scripts/study2_pilot.sh     (make study2-pilot BACKEND=...)
# Then `python -m scripts.study2_pilot_table runs/study2_pilot` applies the plan's rule.
# The study2 curriculum's lava budgets are TBD until this decides them, so the pilot composes
# the default curriculum with its own budgets; its source stages, as the study's, run on the
# job's backend (curriculum.source_backend null: one backend for the whole study).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
BACKEND=${BACKEND:?set BACKEND=gym or BACKEND=batched: the backend the study runs on}
FRAMES=${PILOT_FRAMES:-1200000}
RUNS=${PILOT_RUNS:-runs/study2_pilot}
"$PY" -m infodist.train -m hydra/launcher=population hydra.launcher.n_jobs=2 \
  hydra.launcher.size=3 stage=all curriculum.replicate=99 \
  env=multiroom_lava,multiroom_n3_lava method=explore seed=297,298,299 \
  env.backend="$BACKEND" curriculum.transfer_budgets.multiroom_lava="$FRAMES" \
  curriculum.transfer_budgets.multiroom_n3_lava="$FRAMES" cache_dir="$RUNS/cache" \
  hydra.sweep.dir="$RUNS" 'hydra.sweep.subdir=${method.name}/${env.name}/seed${seed}' \
  progress=false
"$PY" -m scripts.study2_pilot_table "$RUNS"
