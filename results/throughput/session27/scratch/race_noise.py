"""Per collection step of 4 runs: the runs' action noise drawn under ``torch_only`` (torch's
global generator swapped per draw, as before) against ``action_noise`` (each stream held as
a generator of its own); CPU us per step, and whether the draws are the same.

    PYTHONPATH=. python results/throughput/session27/scratch/race_noise.py
"""

import copy
import time

import torch

from infodist.loop.population_batched import action_noise
from scripts.time_update import population_and_batch

population, _ = population_and_batch(4)
race = torch.empty(4, 16, 7)


def swapped(streams) -> None:
    for k, stream in enumerate(streams):
        with stream.torch_only():
            race[k].exponential_()


def cpu_us(fn, calls: int = 2000) -> float:
    for _ in range(100):
        fn()
    start = time.process_time()
    for _ in range(calls):
        fn()
    return (time.process_time() - start) / calls * 1e6


streams = population.streams
for _ in range(3):
    before = cpu_us(lambda: swapped(streams))
    with action_noise(streams, race) as draw:
        now = cpu_us(draw)
    print(f"swapped per draw {before:.1f} us, held generators {now:.1f} us per step")

a, b = copy.deepcopy(streams), copy.deepcopy(streams)
expected = []
for _ in range(5):
    swapped(a)
    expected.append(race.clone())
drawn = []
with action_noise(b, race) as draw:
    for _ in range(5):
        draw()
        drawn.append(race.clone())
same = all(torch.equal(x, y) for x, y in zip(drawn, expected, strict=True))
states = all(torch.equal(x.state["torch"], y.state["torch"]) for x, y in zip(a, b, strict=True))
print(f"the same races: {same}; the same stream states after: {states}")
