"""Where one training iteration's wall time goes, without a profiler's distortion.

    python scripts/time_sections.py [overrides ...]   (e.g. method=infodist)

Builds the trainer for the given overrides, then times, per iteration of 2,048 frames:
collection split into the vector env's ``step`` and ``reset``, the policy, and the rest
(the rollout's array bookkeeping); the method's hooks and batch transforms; GAE; and the PPO
update split into minibatch sampling, loss forward, backward, gradient clipping, the Adam
step and the metric read-out. Mean over ``--iterations`` after 2 warm-up iterations.
The numbers for docs/benchmarks.md ("after") come from this script.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable
from typing import Any

import torch

from infodist.config import compose
from infodist.ppo import COLLECTION_ONLY_KEYS, loss_total, make_minibatch_buffer
from infodist.trainer import Trainer, trainable_frames

WARMUP = 2


def timed(totals: dict[str, float], key: str, fn: Callable[..., Any]) -> Callable[..., Any]:
    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            totals[key] += time.perf_counter() - start

    return wrapper


def ppo_sections(trainer: Trainer, batch, buffer, totals: dict[str, float]) -> None:
    """``ppo_update``'s loop with a clock around each part (same calls, same order)."""
    loss_module, optimizer, cfg = trainer.loss_module, trainer.optimizer, trainer.ppo
    groups = [group["params"] for group in optimizer.param_groups]
    buffer.empty()
    buffer.extend(batch.reshape(-1).exclude(*COLLECTION_ONLY_KEYS))
    minibatches = -(-batch.numel() // cfg.minibatch_size)
    clock = time.perf_counter
    for _ in range(cfg.epochs * minibatches):
        t0 = clock()
        minibatch = buffer.sample()
        t1 = clock()
        losses = loss_module(minibatch)
        total = loss_total(losses)
        t2 = clock()
        optimizer.zero_grad(set_to_none=True)
        total.backward()
        t3 = clock()
        grad_norm = sum(torch.nn.utils.clip_grad_norm_(p, cfg.max_grad_norm) for p in groups)
        t4 = clock()
        optimizer.step()
        t5 = clock()
        _ = {k: float(v.detach()) for k, v in losses.items() if v.numel() == 1}, float(grad_norm)
        t6 = clock()
        for key, seconds in (
            ("update: minibatch sampling", t1 - t0),
            ("update: ClipPPOLoss forward", t2 - t1),
            ("update: backward", t3 - t2),
            ("update: grad clipping", t4 - t3),
            ("update: Adam step", t5 - t4),
            ("update: metrics", t6 - t5),
        ):
            totals[key] += seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("overrides", nargs="*")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as run_dir:
        cfg = compose(
            [
                f"run_dir={run_dir}",
                f"cache_dir={run_dir}/cache",
                "total_frames=100000000",
                "eval.every_frames=0",
                "progress=false",
                *args.overrides,
            ]
        )
        torch.set_num_threads(cfg.torch_threads or 1)
        trainer = Trainer(cfg)
        collector = trainer.make_collector()
        totals: dict[str, float] = defaultdict(float)
        if hasattr(collector, "env"):
            vec = collector.env._vec
            vec.step = timed(totals, "collect: env step", vec.step)
            vec.reset = timed(totals, "collect: env reset", vec.reset)
            if hasattr(collector, "_policy"):  # absent before the second speed round
                collector._policy = timed(totals, "collect: policy", collector._policy)
        batches = iter(collector)
        buffer = make_minibatch_buffer(cfg.num_envs * cfg.num_steps, cfg.minibatch_size)
        for iteration in range(WARMUP + args.iterations):
            if iteration == WARMUP:
                totals.clear()
            start = time.perf_counter()
            batch = next(batches)
            totals["collect (all)"] += time.perf_counter() - start
            start = time.perf_counter()
            for hook in trainer.method.hooks:
                hook.on_collected(batch, trainer.ctx)
            for transform in trainer.method.batch_transforms:
                batch = transform(batch)
            totals["method hooks + batch transforms"] += time.perf_counter() - start
            start = time.perf_counter()
            with torch.no_grad():
                trainer.gae(batch)
            totals["GAE"] += time.perf_counter() - start
            start = time.perf_counter()
            ppo_sections(trainer, trainable_frames(batch), buffer, totals)
            totals["update (all)"] += time.perf_counter() - start
        collector.shutdown()
    inner = ("collect: env step", "collect: env reset", "collect: policy")
    totals["collect: rest (array bookkeeping)"] = totals["collect (all)"] - sum(
        totals.get(k, 0.0) for k in inner
    )
    whole = totals["collect (all)"] + totals["update (all)"]
    whole += totals["method hooks + batch transforms"] + totals["GAE"]
    n = args.iterations
    frames = cfg.num_envs * cfg.num_steps
    print(f"overrides: {' '.join(args.overrides) or '(defaults)'}; {frames} frames per iteration")
    print(f"iteration: {whole / n * 1e3:.1f} ms = {frames * n / whole:,.0f} frames/s")
    print("| section | ms per iteration | share |")
    print("|---|---:|---:|")
    for key in sorted(totals):
        print(f"| {key} | {totals[key] / n * 1e3:.1f} | {totals[key] / whole:.0%} |")


if __name__ == "__main__":
    main()
