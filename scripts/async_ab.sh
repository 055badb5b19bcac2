#!/usr/bin/env bash
# async_collection=true's effect on learning (an algorithm change is measured on M1 and on two
# targets over 3 seeds before it may become a default). Resumable: rerun to continue.
#   1. M1 (multiroom_n2, the source task) from scratch, 200k frames, seeds 0-2, sync vs async;
#   2. multiroom_n3 and multiroom_ball transfers from the study's best sparse source (SOURCE),
#      seeds 0-2, async only in the transfer: the sync arm is the study's own sparse
#      transfers (runs/study), which share the source, budgets and settings.
# Then: python scripts/async_ab_table.py runs/async_ab runs/study
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
SOURCE=${SOURCE:?set SOURCE to the best sparse source checkpoint of the study}
"$PY" -m infodist.train -m env=multiroom_n2 env.backend=gym method=sparse seed=0,1,2 \
  async_collection=false,true total_frames=200000 eval.every_frames=25000 eval.episodes=100 \
  progress=false hydra.sweep.dir=runs/async_ab/m1
# The study's transfer settings (infodist.stages.curriculum.transfer_config) spelled out on a
# one-stage run from the study's best sparse source. (Written when the new async_collection
# field moved every stage key, so a curriculum job would have retrained the sources; curriculum
# overrides never entered the key, and since infodist.runs.keys.ADDED_FIELDS the study's cache
# matches again, but the one-stage form keeps the runs already made.)
"$PY" -m infodist.train -m seed=0,1,2 env=multiroom_n3,multiroom_ball env.backend=gym method=sparse \
  async_collection=true 'curriculum.source=${env.name}' init_from="$SOURCE" \
  normalize_advantage=true total_frames=100000 eval.every_frames=25000 eval.episodes=100 \
  eval.at_start=true progress=false hydra.sweep.dir=runs/async_ab/transfer
