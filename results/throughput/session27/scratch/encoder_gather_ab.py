"""The stacked encoder (K=4 runs) with its im2col as one index_select (the code now) or as
four slices stacked (before): forward at the collection's 4 x 16 observations, forward and
backward at a minibatch's 4 x 256, interleaved rounds in one process, CPU us per call.

    PYTHONPATH=. python results/throughput/session27/scratch/encoder_gather_ab.py [ROUNDS]
"""

import statistics
import sys
import time

import torch

from infodist.loop import models, stacked
from scripts.time_update import population_and_batch


class SlicesPatches(models._Patches):
    """``_Patches`` with its forward as before: the four slices stacked."""

    @staticmethod
    def forward(x):
        return models.im2col_2x2(x)


def slices(x):
    return SlicesPatches.apply(x) if x.requires_grad else models.im2col_2x2(x)


VARIANTS = {"gather (now)": models.patches_2x2, "slices (before)": slices}


def cpu_us(fn, calls):
    start = time.process_time()
    for _ in range(calls):
        fn()
    return (time.process_time() - start) / calls * 1e6


rounds = int(sys.argv[1]) if len(sys.argv) > 1 else 5
population, batches = population_and_batch(4)
encoder = population.encoder
obs = torch.stack([b["observation"] for b in batches])  # [4, 16, 128, 7, 7, 3]
small, large = obs[:, :, 0], obs.reshape(4, -1, 7, 7, 3)[:, :256]


def forward_small():
    with torch.inference_mode():
        encoder(small)


def forward_backward_large():
    encoder(large).square().sum().backward()


results = {(name, case): [] for name in VARIANTS for case in ("fwd 4x16", "fwd+bwd 4x256")}
for _ in range(rounds):
    for name, patches in VARIANTS.items():
        stacked.patches_2x2 = patches
        results[name, "fwd 4x16"].append(cpu_us(forward_small, 400))
        results[name, "fwd+bwd 4x256"].append(cpu_us(forward_backward_large, 60))
for (name, case), values in results.items():
    print(
        f"{name:16s} {case:14s} median {statistics.median(values):7.1f} us "
        f"({min(values):.1f}-{max(values):.1f})"
    )
