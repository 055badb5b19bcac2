#!/usr/bin/env bash
# The device checks of the batched engine, for a machine with a CUDA GPU (one short script:
# ~5 minutes on an H100). Writes everything under ${OUT:-gpu_check}/.
#   1. the engine's equivalence with the gym envs and the batched training tests, on the GPU
#      (INFODIST_TEST_DEVICE=cuda; the slow 10k-transition equivalence included);
#   2. a 200k-frame M1 training (sparse PPO, env.backend=batched device=cuda);
#   3. bench rows: the raw engine at N = 256 / 4,096 / 16,384 on the GPU beside the CPU;
#   4. a stacked population of 32 PPO runs on a transfer target (multiroom_key, the transfer
#      stage's settings), frames/s of all of them: on the GPU, compiled on the GPU, and on
#      the CPU beside them.
# Usage: bash scripts/gpu_check.sh   (after `make setup` with a CUDA build of torch, e.g.
# make setup TORCH_SPEC='torch==2.13.0')
set -uo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
OUT=${OUT:-gpu_check}
mkdir -p "$OUT"
$PY -c "import torch; assert torch.cuda.is_available(), 'no CUDA device'; print(torch.cuda.get_device_name())" \
  | tee "$OUT/device.txt" || exit 1
INFODIST_TEST_DEVICE=cuda $PY -m pytest -q -m "slow or not slow" tests/test_batched_env.py \
  tests/test_batched_training.py 2>&1 | tail -5 | tee "$OUT/equivalence.txt"
$PY -m infodist.train env.backend=batched device=cuda seed=0 progress=lines \
  hydra.run.dir="$OUT/m1_cuda" 2>&1 | tail -3 | tee "$OUT/m1_training.txt"
$PY scripts/bench_batched.py --device cuda --sizes 256,4096,16384 2>&1 | tee "$OUT/bench.txt"
for row in "device=cuda" "device=cuda compile_env=true" "device=cpu"; do
  # shellcheck disable=SC2086
  $PY - $row <<'PYEOF' 2>&1 | tail -1 | tee -a "$OUT/population.txt"
import sys
from scripts.bench import measure_population
extra = ["env.backend=batched", "normalize_advantage=true", *sys.argv[1:]]
fps = measure_population("multiroom_key", 16, 32, 61_440, 8_192, extra)
print(f"population of 32 on multiroom_key, {' '.join(sys.argv[1:])}: {fps:,.0f} frames/s")
PYEOF
done
echo "results in $OUT/"
