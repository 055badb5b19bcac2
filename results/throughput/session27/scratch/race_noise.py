"""Per collection step of 4 runs: the runs' action noise drawn under ``torch_only`` (torch's
global generator swapped per draw, as before) against ``action_noise`` (each stream held as
a generator of its own); CPU us per step. That both draw the same is
tests/test_population.py::test_action_noise_draws_each_runs_stream_as_swapping_it_in_does.

    PYTHONPATH=. python results/throughput/session27/scratch/race_noise.py
"""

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
