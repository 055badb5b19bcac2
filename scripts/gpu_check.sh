#!/usr/bin/env bash
# The device checks of the batched engine, for a machine with a CUDA GPU: one short script
# whose steps each run under their own time limit, so one slow step cannot take the others'
# time and every finished step's result is already written under ${OUT:-gpu_check}/.
#   info         the device, torch's build;
#   equivalence  the engine's equivalence with the gym envs and the batched training tests on
#                the device (INFODIST_TEST_DEVICE; the default tests, not the slow ones);
#   bench        the raw engine at N = 256 / 4,096 / 16,384 on the device beside plain
#                minigrid on one CPU core (scripts/bench_batched.py);
#   training     a 200k-frame M1 training (sparse PPO, env.backend=batched) on the device;
#   population   a stacked population of 32 PPO runs on a transfer target (multiroom_key,
#                the transfer stage's settings): frames/s of all of them on the device and
#                on the CPU beside it;
#   compiled     the same population with the engine's step compiled on the device;
#   slow         the slow 10,000-transition equivalence tests on the device (375 s on a CPU
#                core; run it last, with what time is left).
# Usage: bash scripts/gpu_check.sh [STEP ...]   (default: info equivalence bench training
#        population: at most 580 s if every step ran to its limit, so one 10-minute device
#        call; then `compiled slow` in a second one), after `make setup` with a CUDA build of
#        torch, e.g. make setup TORCH_SPEC='torch==2.13.0'; or, on a lent machine without
#        network, with the wheels of scripts/gpu_wheels.sh carried in .whl/.
# DEVICE=cpu QUICK=1 bash scripts/gpu_check.sh rehearses every step on the CPU with tiny
# budgets (the script's plumbing, not its numbers).
set -uo pipefail
cd "$(dirname "$0")/.."
if [ -z "${PY:-}" ]; then
  if [ -x .venv/bin/python ]; then
    PY=.venv/bin/python
  else  # a lent machine: its python3, and the wheels scripts/gpu_wheels.sh fetched (.whl/)
    PY=python3
    if [ -d .whl ]; then
      $PY -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
        --target /tmp/site .whl/*.whl || exit 1
      export PYTHONPATH=/tmp/site:$PWD${PYTHONPATH:+:$PYTHONPATH}
    fi
  fi
fi
OUT=${OUT:-gpu_check}
DEVICE=${DEVICE:-cuda}
QUICK=${QUICK:-0}
mkdir -p "$OUT"
steps=("$@")
[ ${#steps[@]} -eq 0 ] && steps=(info equivalence bench training population)

if [ "$QUICK" = 1 ]; then
  train_frames=4096; sizes=256; engine_frames=20000; pop_frames=2048; pop_warmup=2048
  pop_size=4
else
  train_frames=200000; sizes=256,4096,16384; engine_frames=400000; pop_frames=20480
  pop_warmup=4096; pop_size=32
fi

# run LIMIT_S FILE COMMAND...: the command under a time limit, its output's tail in FILE
run() {
  local limit=$1 file=$2; shift 2
  local start; start=$(date +%s)
  timeout "$limit" "$@" > "$OUT/$file.log" 2>&1
  local rc=$?
  tail -5 "$OUT/$file.log" > "$OUT/$file.txt"
  echo "exit $rc after $(( $(date +%s) - start )) s (limit $limit s)" >> "$OUT/$file.txt"
  echo "== $file"; cat "$OUT/$file.txt"
}

# population LIMIT_S FILE OVERRIDES...: `make bench`'s population measurement under `run`
# (`scripts.bench --child SPEC` prints its runs' frames/s together and the peak RSS)
population() {
  local limit=$1 file=$2 spec; shift 2
  spec=$($PY -c 'import json, sys
size, frames, warmup = map(int, sys.argv[1:4])
extra = ["env.backend=batched", "normalize_advantage=true", *sys.argv[4:]]
print(json.dumps({"kind": "population", "env": "multiroom_key", "num_envs": 16, "size": size,
                  "frames": frames, "warmup": warmup, "extra": extra}))' \
    "$pop_size" "$pop_frames" "$pop_warmup" "$@")
  run "$limit" "$file" $PY -m scripts.bench --child "$spec"
}

for step in "${steps[@]}"; do
  case $step in
    info)
      run 30 info $PY -c "import torch; print(torch.__version__, torch.version.cuda); \
d = torch.device('$DEVICE'); assert d.type == 'cpu' or torch.cuda.is_available(), 'no CUDA device'; \
print(torch.cuda.get_device_name() if d.type == 'cuda' else 'cpu')"
      grep -q "^exit 0 " "$OUT/info.txt" || { echo "no usable $DEVICE device"; exit 1; } ;;
    equivalence)
      run 150 equivalence env INFODIST_TEST_DEVICE="$DEVICE" $PY -m pytest -q \
        tests/test_batched_env.py tests/test_batched_training.py ;;
    bench)
      run 100 bench $PY scripts/bench_batched.py --device "$DEVICE" --sizes "$sizes" \
        --engine-frames "$engine_frames" --repeats 1 --out "$OUT/bench.md" ;;
    training)
      run 150 training $PY -m infodist.train env.backend=batched device="$DEVICE" seed=0 \
        total_frames="$train_frames" progress=lines hydra.run.dir="$OUT/m1_$DEVICE" ;;
    population)
      population 75 "population_$DEVICE" device="$DEVICE"
      [ "$DEVICE" != cpu ] && population 75 population_cpu device=cpu ;;
    compiled)
      population 180 population_compiled device="$DEVICE" compile_env=true ;;
    slow)
      run 300 slow env INFODIST_TEST_DEVICE="$DEVICE" $PY -m pytest -q -m slow \
        tests/test_batched_env.py ;;
    *)
      echo "unknown step $step; steps: info equivalence bench training population compiled slow"
      exit 2 ;;
  esac
done
echo "results in $OUT/"
