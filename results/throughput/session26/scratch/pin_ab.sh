cd "$(git rev-parse --show-toplevel)"
run() { # $1 = prefix for core0, $2 = prefix for core1
  s=$(date +%s.%N)
  PYTHONPATH=.:scripts $1 .venv/bin/python scripts/time_population.py 4 81920 > /tmp/pa.txt 2>&1 &
  a=$!
  PYTHONPATH=.:scripts $2 .venv/bin/python scripts/time_population.py 4 81920 > /tmp/pb.txt 2>&1 &
  b=$!
  wait $a $b
  e=$(date +%s.%N)
  echo "$3 wall $(echo "$e - $s" | bc) fps $(grep -h 'frames/s' /tmp/pa.txt /tmp/pb.txt | sed -E 's/.*: ([0-9,]+) frames.*/\1/' | tr '\n' ' ')"
}
for i in 1 2 3; do
  run "" "" free
  run "taskset -c 0" "taskset -c 1" pinned
done
