cd "$(git rev-parse --show-toplevel)"
run() { # $1 = rotate or free
  s=$(date +%s.%N)
  PYTHONPATH=.:scripts .venv/bin/python scripts/time_population.py 4 81920 > /tmp/pa.txt 2>&1 &
  a=$!
  PYTHONPATH=.:scripts .venv/bin/python scripts/time_population.py 4 81920 > /tmp/pb.txt 2>&1 &
  b=$!
  if [ "$1" = rotate ]; then
    ( i=0; while kill -0 $a 2>/dev/null || kill -0 $b 2>/dev/null; do
        taskset -p -c $((i % 2)) $a >/dev/null 2>&1; taskset -p -c $(((i + 1) % 2)) $b >/dev/null 2>&1
        i=$((i + 1)); sleep 1; done ) &
    r=$!
  fi
  wait $a; ea=$(date +%s.%N); wait $b; eb=$(date +%s.%N)
  [ "$1" = rotate ] && wait $r
  echo "$1 ends $(echo "$ea - $s" | bc | cut -c1-5) $(echo "$eb - $s" | bc | cut -c1-5)"
}
for i in 1 2 3; do run free; run rotate; done
