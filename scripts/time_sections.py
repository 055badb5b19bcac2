"""Where one training iteration's wall time goes, without a profiler's distortion.

    python scripts/time_sections.py [overrides ...]   (e.g. method=infodist)

Builds the trainer for the given overrides, then times, per iteration of 2,048 frames:
collection split into the vector env's ``step`` and ``reset``, the policy, and the rest
(the rollout's array bookkeeping); the method's hooks and batch transforms; GAE; and the PPO
update (the real ``ppo_update``, its calls timed in place) split into minibatch sampling,
loss forward, backward, gradient clipping, the Adam step and the rest (metric read-out and
loop). Mean over ``--iterations`` after 2 warm-up iterations.
The numbers for docs/benchmarks.md ("after") come from this script.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from typing import Any

import torch

from infodist.config import compose
from infodist.loop.ppo import make_minibatch_buffer, ppo_update
from infodist.loop.trainer import Trainer, trainable_frames
from infodist.stages.cache import prepare

WARMUP = 2


def timed(totals: dict[str, float], key: str, fn: Callable[..., Any]) -> Callable[..., Any]:
    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            totals[key] += time.perf_counter() - start

    return wrapper


@contextmanager
def patched(owner: Any, name: str, totals: dict[str, float], key: str) -> Iterator[None]:
    """Time every call of ``owner.name`` into ``totals[key]`` while the block runs."""
    own = name in vars(owner)
    original = getattr(owner, name)
    setattr(owner, name, timed(totals, key, original))
    try:
        yield
    finally:
        if own:
            setattr(owner, name, original)
        else:
            delattr(owner, name)  # the class attribute shows through again


def ppo_sections(trainer: Trainer, batch, buffer, totals: dict[str, float]) -> None:
    """The real ``ppo_update``, with a clock around its sampling, loss, backward, clipping
    and Adam calls; what is left of its time is the metric read-out and the loop."""
    sections = (
        (buffer, "sample", "update: minibatch sampling"),
        (trainer.loss_module, "forward", "update: ClipPPOLoss forward"),
        (torch.autograd, "backward", "update: backward"),
        (torch.nn.utils, "clip_grad_norm_", "update: grad clipping"),
        (trainer.optimizer, "step", "update: Adam step"),
    )
    with ExitStack() as stack:
        for owner, name, key in sections:
            stack.enter_context(patched(owner, name, totals, key))
        start = time.perf_counter()
        ppo_update(batch, trainer.loss_module, trainer.optimizer, buffer, trainer.ppo)
        elapsed = time.perf_counter() - start
    timed_parts = sum(totals[key] for *_, key in sections)
    totals["update (all)"] += elapsed
    totals["update: metrics and loop"] = totals["update (all)"] - timed_parts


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
        trainer = Trainer(prepare(cfg))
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
            ppo_sections(trainer, trainable_frames(batch), buffer, totals)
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
