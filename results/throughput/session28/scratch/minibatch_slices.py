"""A minibatch as an index of the batch against a slice of a once-permuted batch (us, scratch)."""

import statistics
import time

import torch

from infodist.loop.ppo import minibatch_frames

torch.set_num_threads(1)
import tempfile

from infodist.config import compose
from infodist.loop.trainer import Trainer
from infodist.stages.cache import prepare

with tempfile.TemporaryDirectory() as run_dir:
    cfg = compose([f"run_dir={run_dir}", f"cache_dir={run_dir}/cache", "progress=false"])
    trainer = Trainer(prepare(cfg))
    collector = trainer.make_collector()
    batch = next(iter(collector))
    collector.shutdown()
with torch.no_grad():
    trainer.gae(batch)
frames = minibatch_frames(batch.reshape(-1), trainer.loss_module)
print(frames)
order = torch.randperm(2048)


def indexed():
    for i in range(8):
        frames[order[i * 256 : (i + 1) * 256]]


def sliced():
    p = frames[order]
    for i in range(8):
        p[i * 256 : (i + 1) * 256]


def clock(fn, n=50):
    for _ in range(5):
        fn()
    s = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - s) / n * 1e6 / 8


r = {"index per minibatch": [], "permute once, slices": []}
for _ in range(7):
    r["index per minibatch"].append(clock(indexed))
    r["permute once, slices"].append(clock(sliced))
for k, v in r.items():
    print(f"{k}: {statistics.median(v):.1f} us per minibatch")
p = frames[order]
assert all(
    (p[i * 256 : (i + 1) * 256] == frames[order[i * 256 : (i + 1) * 256]]).all() for i in range(8)
)
