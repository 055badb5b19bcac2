"""The 2x2 patches' copy by dtype: one row-wise ``index_select`` against four slices stacked.

    PYTHONPATH=. python results/throughput/session28/scratch/dtype_gather.py

us per call, the median of 5 rounds of 200, one thread. torch's CPU ``index_select`` along
dim 1 is vectorised for float32 only: for uint8, int32, int64 (and float64) maps the gather
is slower than the slices, which is why ``gather_2x2`` now takes it for float32 alone.
"""

import statistics
import time

import torch

from infodist.loop.models import _patch_cells, im2col_2x2

torch.set_num_threads(1)


def clock(fn, n=200):
    for _ in range(20):
        fn()
    rounds = []
    for _ in range(5):
        start = time.perf_counter()
        for _ in range(n):
            fn()
        rounds.append((time.perf_counter() - start) / n * 1e6)
    return statistics.median(rounds)


def index_select(x):
    n, h, w, c = x.shape
    return x.reshape(n, -1).index_select(1, _patch_cells(h, w, c, x.device))


print("| maps | dtype | index_select (us) | four slices (us) |")
print("|---|---|---:|---:|")
for shape in ((256, 7, 7, 3), (1024, 13, 13, 1), (64, 13, 13, 1)):
    for dtype in (torch.uint8, torch.int32, torch.int64, torch.float64, torch.float32):
        x = torch.randint(0, 11, shape).to(dtype)
        assert torch.equal(index_select(x).reshape(im2col_2x2(x).shape), im2col_2x2(x))
        gathered, sliced = clock(lambda: index_select(x)), clock(lambda: im2col_2x2(x))
        print(f"| {shape} | {dtype} | {gathered:.1f} | {sliced:.1f} |")
