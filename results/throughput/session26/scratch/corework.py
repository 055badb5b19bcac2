import sys, time, torch
torch.set_num_threads(1)
a = torch.randn(4, 2048, 64); w = torch.randn(4, 64, 64)
x = torch.randn(4, 256, 64)
end = time.perf_counter() + float(sys.argv[1]); n = 0
while time.perf_counter() < end:
    torch.bmm(a, w); torch.tanh(x); sum(i * i for i in range(300)); n += 1
print(n)
