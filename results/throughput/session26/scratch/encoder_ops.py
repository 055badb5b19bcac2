import torch, time
import torch.nn.functional as F
torch.set_num_threads(1)
from infodist.loop.allocator import keep_freed_memory
from infodist.loop.models import patches_2x2, im2col_2x2
keep_freed_memory()
K,B=4,256
obs = torch.randint(0,10,(K,B,7,7,3), dtype=torch.uint8)
def clock(fn, n=200):
    for _ in range(20): fn()
    s=time.process_time()
    for _ in range(n): fn()
    return (time.process_time()-s)/n*1e6
x = obs.reshape(-1,7,7,3).float()
print("float()", clock(lambda: obs.reshape(-1,7,7,3).float()))
p = im2col_2x2(x)
print("im2col conv1", clock(lambda: im2col_2x2(x)))
w1 = torch.randn(K,16,12); b1 = torch.randn(K,16)
print("baddbmm conv1", clock(lambda: torch.baddbmm(b1.unsqueeze(1), p.reshape(K,-1,12), w1.transpose(1,2))))
h = torch.baddbmm(b1.unsqueeze(1), p.reshape(K,-1,12), w1.transpose(1,2)).reshape(K*B,6,6,16)
print("maxpool", clock(lambda: F.max_pool2d(h.permute(0,3,1,2), 2)))
mp = F.max_pool2d(h.permute(0,3,1,2), 2)
print("relu+permute", clock(lambda: F.relu(mp).permute(0,2,3,1)))
h2 = F.relu(mp).permute(0,2,3,1)
print("im2col conv2", clock(lambda: im2col_2x2(h2)))
p2 = im2col_2x2(h2)
w2 = torch.randn(K,32,64); b2=torch.randn(K,32)
print("baddbmm conv2", clock(lambda: torch.baddbmm(b2.unsqueeze(1), p2.reshape(K,-1,64), w2.transpose(1,2))))
h3 = torch.baddbmm(b2.unsqueeze(1), p2.reshape(K,-1,64), w2.transpose(1,2)).reshape(K*B,2,2,32).relu()
print("im2col conv3", clock(lambda: im2col_2x2(h3)))
p3 = im2col_2x2(h3)
w3 = torch.randn(K,64,128); b3=torch.randn(K,64)
print("baddbmm conv3", clock(lambda: torch.baddbmm(b3.unsqueeze(1), p3.reshape(K,-1,128), w3.transpose(1,2))))
print("tanh [4,256,64]", clock(lambda: torch.tanh(b3.unsqueeze(1).expand(4,256,64).contiguous())))
