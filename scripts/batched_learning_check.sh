#!/usr/bin/env bash
# Does learning change on the batched engine? Sparse PPO on M1 (3 seeds) on each backend, and
# transfers of the batched sparse source (best of 3) to multiroom_key and multiroom_lava
# (3 seeds, the study's budgets); results/batched_learning/README.md compares them with the
# gym runs and with results/study's sparse transfers. ~35 min on 2 cores. Resumable.
# BACKENDS=batched reruns the M1 seeds on the default backend only (a change of the default
# loop checked against the committed gym range).
set -u
OUT=${OUT:-runs/batched_learning}
BACKENDS=${BACKENDS:-gym batched}
PY=${PY:-.venv/bin/python}
common=(progress=false "cache_dir=$OUT/cache")
for s in 0 1 2; do
  for backend in $BACKENDS; do
    $PY -m infodist.train method=sparse seed=$s env.backend=$backend "${common[@]}" \
      hydra.run.dir="$OUT/m1/$backend/seed$s" > "$OUT-m1-$backend-$s.log" 2>&1
  done
done
for env in multiroom_key multiroom_lava; do
  for s in 0 1 2; do
    # the source stages' visit counter is a gym wrapper: off on the batched engine
    $PY -m infodist.train method=sparse env=$env seed=$s env.backend=batched \
      curriculum.source_analysis=false "${common[@]}" \
      hydra.run.dir="$OUT/transfer/$env/seed$s" > "$OUT-$env-$s.log" 2>&1
  done
done
