"""Milliseconds and page faults of one stacked population's PPO update on a fixed batch.

    python -m scripts.time_update [K] [REPEATS] [--cpu]  (defaults: 4 10)
    INFODIST_KEEP_FREED_MEMORY=0 python -m scripts.time_update   (glibc's default allocator)

Builds K default runs as a population, collects one batch, runs two updates to warm up,
then times REPEATS more on the same batch: the median and minimum milliseconds, and the
process's minor page faults per update (``getrusage``), with the allocator setting a
training process applies (``infodist.loop.allocator``) unless opted out. ``--cpu`` times
the process's CPU time instead of the wall clock: on a VM whose wall runs ~10% above its
CPU time and drifts between minutes, the steadier reading for an A/B of a few percent
(docs/benchmarks.md, session 25).
"""

from __future__ import annotations

import resource
import statistics
import sys
import tempfile
import time

from tensordict import TensorDictBase

from infodist.config import compose
from infodist.loop.allocator import keep_freed_memory
from infodist.loop.population import PopulationTrainer


def population_and_batch(size: int) -> tuple[PopulationTrainer, list[TensorDictBase]]:
    """``size`` default runs (seeds 0..size-1) as one population, and one collected batch
    per run (also what results/throughput/session26/scratch/ times its parts on)."""
    root = tempfile.mkdtemp()
    overrides = ["total_frames=4096", "eval.every_frames=0", "progress=false"]
    cfgs = [compose([f"run_dir={root}/s{s}", f"seed={s}", *overrides]) for s in range(size)]
    population = PopulationTrainer(cfgs)
    for trainer, streams in zip(population.trainers, population.streams, strict=True):
        with streams.active():
            trainer.open_sitting(raw_fps=1.0, progress=False)
    rollouts = population.make_collection()
    batches = population.collect(rollouts)
    for rollout in rollouts:
        rollout.shutdown()
    return population, batches


def main(size: int, repeats: int, cpu: bool = False) -> None:
    clock = time.process_time if cpu else time.perf_counter
    kept = keep_freed_memory()
    population, batches = population_and_batch(size)
    for _ in range(2):
        population.update(batches)
    seconds = []
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(repeats):
        start = clock()
        population.update(batches)
        seconds.append(clock() - start)
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - faults
    print(
        f"K={size}, freed memory kept: {kept}: update {statistics.median(seconds) * 1e3:.1f} ms "
        f"{'CPU' if cpu else 'wall'} "
        f"(min {min(seconds) * 1e3:.1f}), {faults / repeats:,.0f} page faults per update"
    )


if __name__ == "__main__":
    cpu = "--cpu" in sys.argv[1:]
    args = [int(a) for a in sys.argv[1:] if a != "--cpu"][:2]
    main(*(args + [4, 10][len(args) :]), cpu=cpu)
