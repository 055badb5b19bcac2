"""A minibatch as an index of the batch against a slice of a batch permuted once per epoch.

    PYTHONPATH=. python results/throughput/session28/scratch/minibatch_slices.py

us per 256-frame minibatch on a default training's first collected, GAE'd batch (2,048
frames): 8 indexed minibatches, or one permutation of the batch then 8 contiguous slices
(the same rows). Measured and not kept: ~30 us a minibatch (docs/benchmarks.md, session 28).
"""

import statistics
import time

import torch

from scripts.bench_loss import collected_minibatch

torch.set_num_threads(1)
_, frames = collected_minibatch(2048)  # the whole batch, in a random order
order = torch.randperm(2048)


def indexed():
    for i in range(8):
        frames[order[i * 256 : (i + 1) * 256]]


def sliced():
    permuted = frames[order]
    for i in range(8):
        permuted[i * 256 : (i + 1) * 256]


def clock(fn, n=50):
    for _ in range(5):
        fn()
    start = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - start) / n * 1e6 / 8


rounds = {"index per minibatch": [], "permute once, slices": []}
for _ in range(7):
    rounds["index per minibatch"].append(clock(indexed))
    rounds["permute once, slices"].append(clock(sliced))
for name, values in rounds.items():
    print(f"{name}: {statistics.median(values):.1f} us per minibatch")
permuted = frames[order]
for i in range(8):
    rows = slice(i * 256, (i + 1) * 256)
    assert (permuted[rows] == frames[order[rows]]).all()
