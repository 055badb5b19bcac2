import torch, time
torch.set_num_threads(1)
print(torch.backends.cpu.get_cpu_capability())
def t(fn, n=300):
    for _ in range(20): fn()
    s=time.process_time()
    for _ in range(n): fn()
    return (time.process_time()-s)/n*1e6
for scale in (0.01, 0.5, 1, 3, 10):
    x = torch.randn(65536)*scale
    print(scale, "tanh f32", round(t(lambda: torch.tanh(x))), "f64", round(t(lambda: torch.tanh(x.double()))))
x = torch.randn(65536)
print("bf16", t(lambda: torch.tanh(x.bfloat16())))
