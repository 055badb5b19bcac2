#!/usr/bin/env bash
# async_collection=true's effect on learning (issue 15: an algorithm change must be measured
# on M1 and on two targets over 3 seeds). Resumable: rerun to continue.
#   1. M1 (multiroom_n2, the source task) from scratch, 200k frames, seeds 0-2, sync vs async;
#   2. multiroom_n3 and multiroom_ball transfers from the study's cached sparse sources
#      (CACHE, default cache), seeds 0-2, async only in the transfer: the sync arm is the
#      study's own sparse transfers (runs/study), which share sources, budgets and settings.
# Then: python scripts/async_ab_table.py runs/async_ab runs/study
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
CACHE=${CACHE:-cache}
"$PY" -m infodist.train -m env=multiroom_n2 method=sparse seed=0,1,2 \
  async_collection=false,true total_frames=200000 eval.every_frames=25000 eval.episodes=100 \
  progress=false hydra.sweep.dir=runs/async_ab/m1
"$PY" -m infodist.train +sweep=study hydra/launcher=basic seed=0,1,2 \
  env=multiroom_n3,multiroom_ball method=sparse +curriculum.transfer_ppo.async_collection=true \
  cache_dir="$CACHE" progress=false hydra.sweep.dir=runs/async_ab/transfer
