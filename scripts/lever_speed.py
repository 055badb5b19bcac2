"""Training frames/s of InfODist variants relative to sparse PPO, side by side in one process.

    python -m scripts.lever_speed [--iterations 6] [--repeats 3] [--setup] \
        "NAME=OVERRIDES" ...  [--common "OVERRIDE ..."]

Each repeat builds ``method=sparse`` and then every variant (``NAME=method=infodist
method.ensemble_size=2``; overrides separated by spaces) in turn, in this process on its one
thread, and runs ``Trainer.iteration`` (collection, hooks, batch transforms, GAE, PPO: what
trains) for 2 warm-up and ``--iterations`` timed iterations of 2,048 frames. Rates are
measured with pre-training skipped (``method.pretrain_epochs=0``: it changes which states
are scored, not how fast). Reports per variant the median over repeats of its rate over the
same repeat's sparse rate, and with ``--setup`` the seconds its hook's ``setup`` takes with
its own pre-training (demonstrations loaded from the stage cache, not collected), and the
all-in ratio of a 200k-frame stage: sparse's training time over the variant's training time
plus set-up.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time

import torch

from infodist.config import compose
from infodist.loop.ppo import EpochMinibatches
from infodist.loop.trainer import Trainer
from infodist.stages.cache import prepare

WARMUP = 2
STAGE_FRAMES = 200_000


def rate(overrides: list[str], iterations: int) -> float:
    """Frames per second of ``iterations`` training iterations after ``WARMUP``."""
    with tempfile.TemporaryDirectory() as run_dir:
        cfg = compose(
            [
                f"run_dir={run_dir}",
                "total_frames=100000000",
                "eval.every_frames=0",
                "progress=false",
                "torch_threads=1",
                *overrides,
            ]
        )
        trainer = Trainer(prepare(cfg))
        collector = trainer.make_collector()
        buffer = EpochMinibatches(cfg.minibatch_size)
        batches = iter(collector)
        for i in range(WARMUP + iterations):
            if i == WARMUP:
                start = time.perf_counter()
            trainer.iteration(next(batches), buffer)
        elapsed = time.perf_counter() - start
        collector.shutdown()
    return cfg.num_envs * cfg.num_steps * iterations / elapsed


def setup_seconds(overrides: list[str], epochs: int = 0) -> float:
    """Seconds of the method hooks' ``setup`` (demonstrations from the cache, pre-training);
    with ``epochs``, timed with that many pre-training epochs and scaled to the config's."""
    with tempfile.TemporaryDirectory() as run_dir:
        cfg = compose([f"run_dir={run_dir}", "progress=false", "torch_threads=1", *overrides])
        own = int(cfg.method.pretrain_epochs)
        if epochs and own:
            cfg.method.pretrain_epochs = epochs
        cfg = prepare(cfg)
        from infodist.loop import trainer as trainer_module

        original = trainer_module.make_components  # the trainer's own binding
        seconds = []

        def timed(*args, **kwargs):
            parts = original(*args, **kwargs)
            for hook in parts.method.hooks:
                setup = hook.setup

                def wrapped(ctx, setup=setup):
                    start = time.perf_counter()
                    setup(ctx)
                    seconds.append(time.perf_counter() - start)

                hook.setup = wrapped
            return parts

        trainer_module.make_components = timed
        try:
            Trainer(cfg)
        finally:
            trainer_module.make_components = original
        if not seconds:
            raise RuntimeError("no method hook's setup ran: nothing was timed")
    return sum(seconds) * (own / epochs if epochs and own else 1.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=6)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--setup", action="store_true")
    parser.add_argument(
        "--setup-epochs",
        type=int,
        default=0,
        help="time set-up with this many pre-training epochs and scale to the variant's own "
        "(pre-training is linear in epochs; 0: the variant's own epochs)",
    )
    parser.add_argument("--common", default="", help="overrides added to every run")
    parser.add_argument(
        "--every-state",
        action="store_true",
        help="score every state, repeats included (the code before distinct-state scoring)",
    )
    parser.add_argument("variants", nargs="+")
    args = parser.parse_args()
    torch.set_num_threads(1)
    if args.every_state:
        from infodist.methods.infodist import ensemble

        ensemble._Scoring.distinct_states = False
    common = args.common.split()
    variants = {v.split("=", 1)[0]: v.split("=", 1)[1].split() for v in args.variants}
    ratios: dict[str, list[float]] = {name: [] for name in variants}
    rates: dict[str, list[float]] = {name: [] for name in ["sparse", *variants]}
    for repeat in range(args.repeats):
        sparse = rate(["method=sparse", *common], args.iterations)
        rates["sparse"].append(sparse)
        for name, overrides in variants.items():
            extra = ["method.pretrain_epochs=0", "method.quality_layouts=0"]
            fast = rate([*overrides, *common, *extra], args.iterations)
            rates[name].append(fast)
            ratios[name].append(fast / sparse)
            print(
                f"repeat {repeat}: {name} {fast:,.0f} / sparse {sparse:,.0f} = {fast / sparse:.3f}"
            )
    print("| variant | ratios (per repeat) | median ratio | set-up s | all-in ratio (200k) |")
    print("|---|---|---:|---:|---:|")
    sparse_rate = statistics.median(rates["sparse"])
    for name, overrides in variants.items():
        median = statistics.median(ratios[name])
        cells = ["–", "–"]
        if args.setup:
            run = [*overrides, *common, "method.quality_layouts=0"]
            seconds = setup_seconds(run, args.setup_epochs)  # demonstrations cached
            train = STAGE_FRAMES / (sparse_rate * median)
            cells = [f"{seconds:.1f}", f"{(STAGE_FRAMES / sparse_rate) / (train + seconds):.2f}"]
        listed = " / ".join(f"{r:.3f}" for r in ratios[name])
        print(f"| {name} | {listed} | {median:.3f} | {cells[0]} | {cells[1]} |")


if __name__ == "__main__":
    main()
