import torch, time
torch.set_num_threads(1)
from infodist.loop.allocator import keep_freed_memory
from infodist.loop.models import im2col_2x2
keep_freed_memory()
def clock(fn, n=200):
    for _ in range(20): fn()
    s=time.process_time()
    for _ in range(n): fn()
    return (time.process_time()-s)/n*1e6
def unf(x):
    n,h,w,c = x.shape
    return x.unfold(1,2,1).unfold(2,2,1).reshape(n,h-1,w-1,4*c)
def strided(x):
    n,h,w,c = x.shape
    s = x.stride()
    v = x.as_strided((n,h-1,w-1,c,2,2),(s[0],s[1],s[2],s[3],s[1],s[2]))
    return v.reshape(n,h-1,w-1,4*c)
def empty_copy(x):
    n,h,w,c = x.shape
    out = x.new_empty(n,h-1,w-1,c,2,2)
    s = x.stride()
    out.copy_(x.as_strided((n,h-1,w-1,c,2,2),(s[0],s[1],s[2],s[3],s[1],s[2])))
    return out.view(n,h-1,w-1,4*c)
def slices4(x):
    n,h,w,c = x.shape
    out = x.new_empty(n,h-1,w-1,c,4)
    out[...,0] = x[:, :-1, :-1]; out[...,1] = x[:, :-1, 1:]; out[...,2] = x[:, 1:, :-1]; out[...,3] = x[:, 1:, 1:]
    return out.view(n,h-1,w-1,4*c)
for shape in [(1024,7,7,3),(1024,3,3,16),(64,7,7,3),(64,3,3,16), (1024,2,2,32)]:
    x = torch.randn(*shape)
    ref = im2col_2x2(x)
    res = []
    for name, fn in [("stack", im2col_2x2), ("unfold", unf), ("as_strided", strided), ("empty+copy", empty_copy), ("4 slices", slices4)]:
        assert torch.equal(fn(x), ref), name
        res.append(f"{name} {clock(lambda: fn(x)):.0f}")
    print(shape, ", ".join(res))
