"""Does InfODist's pre-training gain from a second intra-op thread? (issue 28, set-up cost)

    python scripts/bench_pretrain_threads.py [--steps 60] [--repeats 2]

Runs ``ProximityTrainer.pretrain`` (the loop a run's set-up calls) for one epoch with the
default ``method=infodist``'s settings and freshly initialised ensemble (``new_ensemble``) on
the same random valid M1 full grids, with 1 and then 2 torch threads, ``--repeats`` times;
prints ms per step and whether the two thread counts end with bit-identical weights and
predictions. Run it on an
idle machine: with the cores busy, a second thread waits for a core at every operation.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import torch
from tensordict import TensorDict

from infodist.config import compose
from infodist.methods.infodist.checkpoint import new_ensemble
from infodist.methods.infodist.settings import InfODistSettings
from infodist.methods.infodist.trainer import ProximityTrainer

OBS_SHAPE = (13, 13, 3)  # M1's full grid, what the default proximity sees


def random_grids(count: int, seed: int = 1) -> tuple[torch.Tensor, torch.Tensor]:
    """``count`` [13, 13, 3] grids of valid (object, colour, state) codes and targets."""
    g = torch.Generator().manual_seed(seed)
    cells = [torch.randint(0, high, (count, *OBS_SHAPE[:2]), generator=g) for high in (11, 6, 3)]
    return torch.stack(cells, -1).to(torch.uint8), torch.rand(count, generator=g)


def pretrain(
    settings: InfODistSettings, threads: int, obs: torch.Tensor, targets: torch.Tensor
) -> tuple[float, dict]:
    """ms per step of one pre-training epoch with ``threads`` threads, and the final weights
    and predictions."""
    trainer = ProximityTrainer(settings, new_ensemble(settings, OBS_SHAPE, seed=0), OBS_SHAPE)
    trainer.demos = TensorDict({"observation": obs}, batch_size=[len(obs)])
    trainer.demo_targets = targets
    torch.manual_seed(0)  # pretrain's minibatch order
    torch.set_num_threads(threads)
    start = time.perf_counter()
    trainer.pretrain()
    steps = -(-len(obs) // settings.proximity_batch_size)
    ms = (time.perf_counter() - start) / steps * 1000
    with torch.no_grad():
        state = {k: v.clone() for k, v in trainer.ensemble.state_dict().items()}
        state["predictions"] = trainer.ensemble(obs[:2000])
    return ms, state


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=60)
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    method = compose(["method=infodist"]).method
    settings = replace(InfODistSettings.from_method(method), pretrain_epochs=1)
    obs, targets = random_grids(settings.proximity_batch_size * args.steps)
    states = {}
    for _ in range(args.repeats):
        for threads in (1, 2):
            ms, states[threads] = pretrain(settings, threads, obs, targets)
            print(f"{threads} thread(s): {ms:.1f} ms per step")
    same = all(torch.equal(states[1][k], states[2][k]) for k in states[1])
    print(f"bit-identical with 1 and 2 threads: {same}")


if __name__ == "__main__":
    main()
