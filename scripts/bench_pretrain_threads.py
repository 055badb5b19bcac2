"""Does InfODist's pre-training gain from a second intra-op thread? (issue 28, set-up cost)

    python scripts/bench_pretrain_threads.py [--steps 60] [--repeats 2]

Runs the default ensemble's pre-training step (2 members, one-hot full 13x13 grid, door-blind,
batch 128: ``ensemble_mse``, backward, Adam) from the same initialisation on the same random
valid cells, with 1 and then 2 torch threads, ``--repeats`` times; prints ms per step and
whether the two thread counts end with bit-identical weights and predictions. Run it on an
idle machine: with the cores busy, a second thread waits for a core at every operation.
"""

from __future__ import annotations

import argparse
import time

import torch

from infodist.methods.infodist.ensemble import ProximityEnsemble
from infodist.methods.infodist.losses import ensemble_mse
from infodist.methods.infodist.trainer import make_proximity_optimizer

BATCH = 128


def random_grids(count: int, seed: int = 1) -> tuple[torch.Tensor, torch.Tensor]:
    """``count`` [13, 13, 3] grids of valid (object, colour, state) codes and targets."""
    g = torch.Generator().manual_seed(seed)
    cells = [torch.randint(0, high, (count, 13, 13), generator=g) for high in (11, 6, 3)]
    return torch.stack(cells, -1).to(torch.uint8), torch.rand(count, generator=g)


def pretrain(threads: int, obs: torch.Tensor, targets: torch.Tensor) -> tuple[float, dict]:
    """ms per step with ``threads`` threads, and the final weights and predictions."""
    torch.manual_seed(0)
    ensemble = ProximityEnsemble((13, 13, 3), size=2, input_kind="onehot", door_state=False)
    optimizer = make_proximity_optimizer(ensemble)
    torch.set_num_threads(threads)
    steps = torch.arange(len(obs)).split(BATCH)
    start = time.perf_counter()
    for rows in steps:
        loss = ensemble_mse(ensemble, obs[rows], targets[rows])
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
    ms = (time.perf_counter() - start) / len(steps) * 1000
    with torch.no_grad():
        state = {k: v.clone() for k, v in ensemble.state_dict().items()}
        state["predictions"] = ensemble(obs[:2000])
    return ms, state


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=60)
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    obs, targets = random_grids(BATCH * args.steps)
    states = {}
    for _ in range(args.repeats):
        for threads in (1, 2):
            ms, states[threads] = pretrain(threads, obs, targets)
            print(f"{threads} thread(s): {ms:.1f} ms per step")
    same = all(torch.equal(states[1][k], states[2][k]) for k in states[1])
    print(f"bit-identical with 1 and 2 threads: {same}")


if __name__ == "__main__":
    main()
