import torch
from torch.profiler import profile, ProfilerActivity
from infodist.loop.allocator import keep_freed_memory
from scripts.time_update import population_and_batch
keep_freed_memory()
pop, b = population_and_batch(4)
for _ in range(2): pop.update(b)

import time, statistics
from torch.profiler import record_function
from infodist.loop.population import PER_RUN_LOSSES, per_run_diagnostics, RunFrames, minibatch_frames
from infodist.loop.stacked import clip_grad_norm_per_run
self = pop
def update(batches, rec):
    stacked = torch.stack(list(batches)); stacked.names = [None, None, "time"]
    with torch.no_grad(): self.gae(stacked)
    k_runs = len(batches)
    flat = minibatch_frames(stacked.reshape(k_runs, -1), self.loss_module)
    orders = self._minibatch_orders(flat.shape[1]); take = RunFrames(flat)
    size = self.ppo.minibatch_size; sums=None
    T = {}
    def sec(name):
        return record_function(name) if rec else _Clock(T, name)
    for epoch in range(self.ppo.epochs):
        for m in range(8):
            rows = orders[:, epoch, m*size:(m+1)*size]
            with sec("take"): mb = take(rows)
            with sec("loss_fwd"): losses = self.loss_module(mb)
            with sec("per_run"): per_run = torch.stack([losses[key].reshape(k_runs, -1).mean(-1) for key in PER_RUN_LOSSES])
            with sec("zero_grad"): self.optimizer.zero_grad(set_to_none=True)
            with sec("backward"): per_run.sum().backward()
            with sec("clip"): norms = clip_grad_norm_per_run(self.params, self.ppo.max_grad_norm)
            with sec("adam"): self.optimizer.step()
            with sec("diag"):
                if sums is None:
                    diagnostics = per_run_diagnostics(losses, k_runs)
                    sums = per_run.new_zeros(len(PER_RUN_LOSSES) + len(diagnostics) + 1, k_runs)
                sums += torch.stack([*per_run.detach(), *(losses[key] for key in diagnostics), norms])
    return T
class _Clock:
    def __init__(s, T, name): s.T, s.name = T, name
    def __enter__(s): s.t = time.process_time()
    def __exit__(s, *a): s.T[s.name] = s.T.get(s.name, 0) + time.process_time() - s.t
for _ in range(2): update(b, False)
tot = {}
for _ in range(10):
    T = update(b, False)
    for k,v in T.items(): tot.setdefault(k, []).append(v*1e3)
print({k: round(statistics.median(v),1) for k,v in tot.items()}, "sum", round(sum(statistics.median(v) for v in tot.values()),1))
with profile(activities=[ProfilerActivity.CPU]) as p:
    update(b, True)
import collections
cnt = collections.Counter()
for e in p.events():
    q = e.cpu_parent; sec_=None
    while q is not None:
        if q.name in ("take","loss_fwd","per_run","zero_grad","backward","clip","adam","diag"): sec_=q.name
        q=q.cpu_parent
    if e.name.startswith("aten::") or e.name.startswith("autograd"):
        cnt[sec_]+=1
print({k: v/32 for k,v in cnt.items()})
