"""One PPO minibatch's loss, forward and backward, by its code paths (docs/benchmarks.md):

    python scripts/bench_loss.py [--minibatch 256] [--repeats 7]

On a collected, GAE'd batch of the default M1 training: ``ClipPPOLoss``'s own forward
(TorchRL's TensorDict path) against ``TensorClipPPOLoss``'s tensor path, and the networks
alone (encoder, actor head and critic head on the minibatch, the same gradient-carrying
ops without any loss arithmetic), each forward + backward; the median of ``--repeats``
interleaved rounds of 100 calls, one thread, in milliseconds per minibatch.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from collections.abc import Callable

import torch
from torchrl.objectives import ClipPPOLoss

from infodist.config import compose
from infodist.loop.models import actor_critic_networks
from infodist.loop.ppo import loss_total, minibatch_frames
from infodist.loop.trainer import Trainer
from infodist.stages.cache import prepare


def collected_minibatch(size: int):
    """A minibatch of a default training's first collected batch, after GAE, and its trainer."""
    with tempfile.TemporaryDirectory() as run_dir:
        cfg = compose([f"run_dir={run_dir}", f"cache_dir={run_dir}/cache", "progress=false"])
        trainer = Trainer(prepare(cfg))
        collector = trainer.make_collector()
        batch = next(iter(collector))
        collector.shutdown()
    with torch.no_grad():
        trainer.gae(batch)
    frames = minibatch_frames(batch.reshape(-1), trainer.loss_module)
    return trainer, frames[torch.randperm(frames.shape[0])[:size]]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--minibatch", type=int, default=256)
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    trainer, minibatch = collected_minibatch(args.minibatch)
    loss = trainer.loss_module
    nets = actor_critic_networks(trainer.model)
    assert nets is not None and loss.tensor_path(minibatch)

    def networks() -> None:
        embedding = nets.encoder(minibatch.get(nets.obs_key))
        value = nets.critic_value(nets.critic_features(embedding))
        (nets.actor_head(embedding).logsumexp(-1).sum() + value.sum()).backward()

    paths: dict[str, Callable[[], None]] = {
        "ClipPPOLoss.forward (TorchRL)": lambda: loss_total(
            ClipPPOLoss.forward(loss, minibatch)
        ).backward(),
        "TensorClipPPOLoss (default)": lambda: loss_total(loss(minibatch)).backward(),
        "the networks alone": networks,
    }
    times: dict[str, list[float]] = {name: [] for name in paths}
    for call in paths.values():
        for _ in range(10):
            call()
    for _ in range(args.repeats):
        for name, call in paths.items():
            start = time.perf_counter()
            for _ in range(100):
                call()
            times[name].append((time.perf_counter() - start) / 100 * 1e3)
    print(f"| loss path, {args.minibatch}-frame minibatch, forward + backward | ms (median) |")
    print("|---|---:|")
    for name, values in times.items():
        print(f"| {name} | {statistics.median(values):.2f} |")


if __name__ == "__main__":
    main()
