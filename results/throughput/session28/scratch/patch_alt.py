"""The first convolution's patches of uint8 observations: float first, or the patches first.

    PYTHONPATH=. python results/throughput/session28/scratch/patch_alt.py

us per call (median of 7 rounds of 300, one thread) for 16 (a collection step), 256 (a
minibatch) and 2,048 maps of 7x7x3; every variant's output equals the reference's.
"""

import statistics
import time

import torch

from infodist.loop.allocator import keep_freed_memory
from infodist.loop.models import _patch_cells, im2col_2x2

keep_freed_memory()
torch.set_num_threads(1)


def clock(fn, n=300):
    for _ in range(30):
        fn()
    rounds = []
    for _ in range(7):
        start = time.perf_counter()
        for _ in range(n):
            fn()
        rounds.append((time.perf_counter() - start) / n * 1e6)
    return statistics.median(rounds)


for batch in (16, 256, 2048):
    obs = torch.randint(0, 11, (batch, 7, 7, 3), dtype=torch.uint8)
    idx = _patch_cells(7, 7, 3, obs.device)
    reference = im2col_2x2(obs).float()
    variants = {
        "uint8 index_select, then float (session 27)": lambda: (
            obs.reshape(batch, -1).index_select(1, idx).float()
        ),
        "uint8 four slices, then float (before session 27)": lambda: im2col_2x2(obs).float(),
        "float, then index_select (now)": lambda: (
            obs.reshape(batch, -1).float().index_select(1, idx)
        ),
    }
    for name, fn in variants.items():
        assert torch.equal(fn().reshape(reference.shape), reference), name
        print(f"{batch} maps, {name}: {clock(fn):.1f} us")
