#!/usr/bin/env bash
# Issue 27's sweep target as one command: the whole 8-seed M1 sweep (scripts/time_sweep.sh)
# of each checkout, ROUNDS interleaved rounds, each sweep bracketed by two readings of plain
# minigrid's random-action rate on all cores (`make bench`'s "sweep: plain-minigrid" row,
# one run of RAW_FRAMES frames per process; the reading after one sweep is the reading
# before the next). Per sweep: its trained frames per wall second over the mean of the two
# readings around it, then the median ratio per checkout. The machine's speed drifts
# between minutes, so only a sweep against the raw rate on both sides of it is read.
# Usage: bash scripts/sweep_ratio.sh [ROUNDS] [CHECKOUT ...]   (defaults: 3 .)
#        RAW_FRAMES=N (default 61440, ~7-10 s per reading)
# A checkout is a directory holding the project (e.g. a git worktree of an older commit);
# every one runs with this checkout's .venv, and the raw rate is measured by this one.
set -euo pipefail
rounds=${1:-3}; shift || true
checkouts=("$@"); [ ${#checkouts[@]} -eq 0 ] && checkouts=(.)
here=$(pwd); PY=${PY:-$here/.venv/bin/python}
raw_frames=${RAW_FRAMES:-61440}
raw_rate() {
  local out; out=$(mktemp)
  $PY -m scripts.bench --no-scaling --no-async --no-compiled --no-peer --repeats 1 \
    --frames "$raw_frames" --warmup 4096 --methods sparse --only "sweep: plain-minigrid" \
    --out "$out" > /dev/null 2>&1
  grep "^| sweep: plain-minigrid" "$out" | awk -F'|' '{gsub(/[ ,]/, "", $3); print $3}'
  rm -f "$out"
}
lines=()
before=$(raw_rate)
echo "plain minigrid $before frames/s"
for round in $(seq "$rounds"); do
  for checkout in "${checkouts[@]}"; do
    out=$(cd "$checkout" && PY=$PY bash "$here/scripts/time_sweep.sh" 102400 batched)
    line=$(echo "$out" | tail -1)
    echo "round $round: $checkout: $(echo "$out" | grep "sitting opened" | sed 's/^batched: //')"
    after=$(raw_rate)
    rate=$(echo "$line" | sed -E 's/.*= ([0-9,]+) trained.*/\1/' | tr -d ,)
    ratio=$(awk -v a="$rate" -v b="$before" -v c="$after" 'BEGIN { printf "%.2f", 2 * a / (b + c) }')
    echo "round $round: $checkout: $line; plain minigrid $before before, $after after -> ${ratio}x"
    lines+=("$checkout $ratio")
    before=$after
  done
done
for checkout in "${checkouts[@]}"; do
  printf '%s\n' "${lines[@]}" | awk -v c="$checkout" '$1 == c { print $2 }' | sort -n |
    awk -v c="$checkout" '{ r[NR] = $1 } END {
      m = (NR % 2) ? r[(NR + 1) / 2] : (r[NR / 2] + r[NR / 2 + 1]) / 2
      printf "%s: median %.2fx plain minigrid over %d rounds (%.2f-%.2f)\n", c, m, NR, r[1], r[NR] }'
done
