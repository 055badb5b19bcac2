"""Where one training iteration's wall time goes, without a profiler's distortion.

    python -m scripts.time_sections [overrides ...]   (e.g. method=infodist)

Builds the trainer for the given overrides, then runs the loop's own ``Trainer.iteration``
(every hook, batch transform, GAE and the PPO update, exactly what trains) with a clock
around its calls, per iteration of 2,048 frames: collection split into the vector env's
``step`` and ``reset``, the policy, and the rest (the rollout's array bookkeeping); the
method's hooks and batch transforms; GAE; and the PPO update split into minibatch sampling,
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
from pathlib import Path
from typing import Any

import torch

import infodist
from infodist.config import compose
from infodist.loop import trainer as trainer_module
from infodist.loop.ppo import EpochMinibatches
from infodist.loop.tensor_rollout import TensorRollout
from infodist.loop.trainer import Trainer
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


def timed_sections(trainer: Trainer, buffer) -> list[tuple[Any, str, str]]:
    """(owner, attribute, section) of every call ``Trainer.iteration`` makes that is timed."""
    sections = [
        (trainer.gae, "forward", "GAE"),
        (buffer, "sample", "update: minibatch sampling"),
        (trainer.loss_module, "forward", "update: loss forward"),
        (torch.autograd, "backward", "update: backward"),
        (torch.nn.utils, "clip_grad_norm_", "update: grad clipping"),
        (trainer.optimizer, "step", "update: Adam step"),
        (trainer_module, "ppo_update", "update (all)"),
    ]
    for hook in trainer.method.hooks:
        for name in ("on_collected", "before_update", "after_update"):
            sections.append((hook, name, "method hooks + batch transforms"))
    for transform in trainer.method.batch_transforms:
        sections.append((transform, "forward", "method hooks + batch transforms"))
    return sections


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
        if isinstance(collector, TensorRollout):  # env.backend=batched: the engine itself
            env = collector.env
            env.step_tensors = timed(totals, "collect: env step", env.step_tensors)
            env.reset_tensors = timed(totals, "collect: env reset", env.reset_tensors)
            collector.encoder = timed(totals, "collect: policy", collector.encoder)
            collector.actor_head = timed(totals, "collect: policy", collector.actor_head)
        elif hasattr(collector, "env"):
            vec = collector.env._vec
            vec.step = timed(totals, "collect: env step", vec.step)
            vec.reset = timed(totals, "collect: env reset", vec.reset)
            if hasattr(collector, "_policy"):  # absent before the second speed round
                collector._policy = timed(totals, "collect: policy", collector._policy)
        batches = iter(collector)
        buffer = EpochMinibatches(cfg.minibatch_size)
        with ExitStack() as stack:
            for owner, name, key in timed_sections(trainer, buffer):
                stack.enter_context(patched(owner, name, totals, key))
            for iteration in range(WARMUP + args.iterations):
                if iteration == WARMUP:
                    totals.clear()
                start = time.perf_counter()
                batch = next(batches)
                totals["collect (all)"] += time.perf_counter() - start
                start = time.perf_counter()
                trainer.iteration(batch, buffer)
                totals["iteration (all)"] += time.perf_counter() - start
        collector.shutdown()
    parts = [k for k in totals if k.startswith("update: ")]
    totals["update: metrics and loop"] = totals["update (all)"] - sum(totals[k] for k in parts)
    totals["iteration: rest (bookkeeping)"] = totals["iteration (all)"] - sum(
        totals[k] for k in ("update (all)", "GAE", "method hooks + batch transforms")
    )
    inner = ("collect: env step", "collect: env reset", "collect: policy")
    totals["collect: rest (array bookkeeping)"] = totals["collect (all)"] - sum(
        totals.get(k, 0.0) for k in inner
    )
    whole = totals["collect (all)"] + totals["iteration (all)"]
    n = args.iterations
    frames = cfg.num_envs * cfg.num_steps
    # which checkout's code ran: a file run (python scripts/time_sections.py) imports the
    # installed package; run it as ``python -m scripts.time_sections`` from a checkout to time
    # that checkout (an older commit's worktree, say)
    print(f"code: {Path(infodist.__file__).parent.parent}")
    print(f"overrides: {' '.join(args.overrides) or '(defaults)'}; {frames} frames per iteration")
    print(f"iteration: {whole / n * 1e3:.1f} ms = {frames * n / whole:,.0f} frames/s")
    print("| section | ms per iteration | share |")
    print("|---|---:|---:|")
    for key in sorted(totals):
        print(f"| {key} | {totals[key] / n * 1e3:.1f} | {totals[key] / whole:.0%} |")


if __name__ == "__main__":
    main()
