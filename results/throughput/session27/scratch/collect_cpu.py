"""CPU ms of one 4-run population's collection (4 x 2,048 frames) on the batched engine:
the median of REPEATS collections after two warm-up ones, and the code it ran.

    cd CHECKOUT && PYTHONPATH=. python PATH/TO/collect_cpu.py [REPEATS]
"""

import statistics
import sys
import time
from pathlib import Path

import infodist
from scripts.time_update import population_and_batch

repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 6
population, _ = population_and_batch(4)
rollouts = population.make_collection()
for _ in range(2):
    population.collect(rollouts)
seconds = []
for _ in range(repeats):
    start = time.process_time()
    population.collect(rollouts)
    seconds.append(time.process_time() - start)
code = Path(infodist.__file__).parent.parent
median, least = statistics.median(seconds) * 1e3, min(seconds) * 1e3
print(f"{code}: collect {median:.1f} ms CPU (min {least:.1f})")
