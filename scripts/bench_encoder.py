"""The conv encoder's two code paths side by side (docs/benchmarks.md):

    python scripts/bench_encoder.py

``nn.Conv2d`` (torch-ac's) vs the im2col forward, fwd+bwd on a PPO minibatch of 256 and a
no-grad policy step of 16 envs; best of 7 x 200 calls, one thread.
"""

from __future__ import annotations

import time

import torch

from infodist.loop.models import ConvEncoder, mlp_head


def tmin(f, n: int = 200, r: int = 7) -> float:
    for _ in range(10):
        f()
    best = float("inf")
    for _ in range(r):
        t = time.perf_counter()
        for _ in range(n):
            f()
        best = min(best, (time.perf_counter() - t) / n * 1e3)
    return best


def main() -> None:
    torch.set_num_threads(1)
    torch.manual_seed(0)
    enc = ConvEncoder((7, 7, 3))
    head, vh = mlp_head(64, 7), mlp_head(64, 1)
    x = torch.randint(0, 11, (256, 7, 7, 3), dtype=torch.uint8)
    x16 = x[:16].clone()
    res = {}
    for name, fn in (("conv2d", enc.reference_forward), ("im2col", enc.forward)) * 2:

        def fb(fn=fn):
            e = fn(x)
            (head(e).sum() + vh(e).sum()).backward()

        def f16(fn=fn):
            with torch.no_grad():
                head(fn(x16))

        res[name] = (tmin(fb), tmin(f16, 1000))
        print(f"{name}: fwd+bwd 256 {res[name][0]:.3f} ms, policy step 16 {res[name][1]:.4f} ms")
    speed = [a / b for a, b in zip(res["conv2d"], res["im2col"], strict=True)]
    print(f"speed-up: fwd+bwd {speed[0]:.2f}x, policy step {speed[1]:.2f}x")


if __name__ == "__main__":
    main()
