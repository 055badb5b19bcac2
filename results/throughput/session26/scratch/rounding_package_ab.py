import time, statistics
import torch
from infodist.loop import stacked as S
from infodist.loop.allocator import keep_freed_memory
from scripts.time_update import population_and_batch
keep_freed_memory()
pop, b = population_and_batch(4)
MODE = {"nhwc": False, "tanh": False}
orig_conv = S.StackedEncoder._conv
def patches_nhwc(x):
    n, h, w, c = x.shape
    if h == 2 and w == 2:
        return x.reshape(n, 1, 1, 4 * c)
    return torch.cat((x[:, :-1, :-1], x[:, :-1, 1:], x[:, 1:, :-1], x[:, 1:, 1:]), dim=-1)
def conv_nhwc(self, h, index, k):
    if not MODE["nhwc"]:
        return orig_conv(self, h, index, k)
    weight = self.param(f"net.{index}.weight")  # [K, O, C, 2, 2]
    patches = patches_nhwc(h)
    n, rows, cols, _ = patches.shape
    wm = weight.permute(0, 1, 3, 4, 2).reshape(k, weight.shape[1], -1)
    out = S.stacked_linear(patches.reshape(k, -1, patches.shape[-1]), wm, self.param(f"net.{index}.bias"))
    return out.reshape(n, rows, cols, weight.shape[1])
S.StackedEncoder._conv = conv_nhwc
real_tanh = torch.tanh
def fast_tanh(x):
    return real_tanh(x) if not MODE["tanh"] else torch.sigmoid(2 * x) * 2 - 1
# the stacked heads' tanh layers call fast_tanh (the same as torch.tanh unless MODE asks)
for m in pop.model.modules():
    if isinstance(m, S.StackedMLP):
        m.layers = [(k, fast_tanh if w is torch.tanh else w) for k, w in m.layers]
opt_foreach = pop.optimizer
opt_fused = torch.optim.Adam(opt_foreach.param_groups[0]["params"], lr=1e-3, eps=1e-8, fused=True)
def run(mode):
    MODE["nhwc"] = "nhwc" in mode; MODE["tanh"] = "tanh" in mode
    pop.optimizer = opt_fused if "fused" in mode else opt_foreach
    s = time.process_time(); pop.update(b); return (time.process_time() - s) * 1e3
modes = ["base", "nhwc", "nhwc+fused", "nhwc+fused+tanh"]
for m in modes: run(m); run(m)
res = {m: [] for m in modes}
for rep in range(8):
    for m in modes: res[m].append(run(m))
for m in modes: print(f"{m:18s} median {statistics.median(res[m]):6.1f} ms  min {min(res[m]):6.1f}")
