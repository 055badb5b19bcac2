import torch, time
import torch.nn.functional as F
torch.set_num_threads(1)
from infodist.loop.allocator import keep_freed_memory
from infodist.loop.models import patches_2x2
keep_freed_memory()
K,B=4,256
obs = torch.randint(0,10,(K,B,7,7,3)).float()
w = torch.randn(K,16,3,2,2, requires_grad=True); bias = torch.randn(K,16, requires_grad=True)
def cur():
    x = obs.reshape(-1,7,7,3)
    p = patches_2x2(x)
    out = torch.baddbmm(bias.unsqueeze(1), p.reshape(K,-1,12), w.reshape(K,16,12).transpose(1,2))
    return out.reshape(K*B,6,6,16)
def conv():
    x = obs.permute(1,0,4,2,3).reshape(B,K*3,7,7)  # runs as channel groups
    out = F.conv2d(x, w.reshape(K*16,3,2,2), bias.reshape(-1), groups=K)  # [B, K*16, 6,6]
    return out
def conv_cl():
    x = obs.permute(1,0,4,2,3).reshape(B,K*3,7,7).contiguous(memory_format=torch.channels_last)
    out = F.conv2d(x, w.reshape(K*16,3,2,2), bias.reshape(-1), groups=K)
    return out
def t(fn, n=100, back=False):
    def step():
        y = fn()
        if back: y.sum().backward()
    for _ in range(10): step()
    s=time.process_time()
    for _ in range(n): step()
    return (time.process_time()-s)/n*1e6
for name, fn in [("im2col+baddbmm", cur), ("grouped conv2d", conv), ("grouped conv2d CL", conv_cl)]:
    print(name, "fwd", round(t(fn)), "fwd+bwd", round(t(fn, back=True)))
