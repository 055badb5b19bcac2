"""FlatAdam's step against torch's foreach Adam on the default actor-critic (us, scratch)."""

import statistics
import time

import torch

from infodist.loop.flat_adam import FlatAdam
from infodist.loop.models import make_actor_critic

torch.set_num_threads(1)
torch.manual_seed(0)
m1 = make_actor_critic((7, 7, 3), 7)
m2 = make_actor_critic((7, 7, 3), 7)
p1, p2 = list(m1.parameters()), list(m2.parameters())
for p in p1 + p2:
    p.grad = torch.randn_like(p)
o1 = torch.optim.Adam(p1, lr=1e-3, foreach=True)
o2 = FlatAdam(p2, lr=1e-3, foreach=True)


def t(fn, n=200):
    for _ in range(20):
        fn()
    s = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - s) / n * 1e6


r = {"torch foreach Adam": [], "FlatAdam": []}
for _ in range(9):
    r["torch foreach Adam"].append(t(o1.step))
    r["FlatAdam"].append(t(o2.step))
for k, v in r.items():
    print(f"{k}: median {statistics.median(v):.1f} us (min {min(v):.1f})")
