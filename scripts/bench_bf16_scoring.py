"""Reduced precision for InfODist's no-grad scoring on this CPU: fp32 against bf16 autocast.

    python scripts/bench_bf16_scoring.py

Scores 560 full-grid M1 states (random-action episodes) with a 2-member one-hot ensemble (the
default ``method=infodist``'s), every state scored (no distinct-state sharing), one thread;
prints both times and the largest difference in ``f``. results/infodist_reward/levers.md.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
import torch

from infodist.envs.vector_env import MiniGridVecEnv
from infodist.methods.infodist.ensemble import ProximityEnsemble


def full_grid_states(count: int, seed: int = 0) -> torch.Tensor:
    """``count`` full-grid observations of random-action M1 episodes."""
    env = MiniGridVecEnv("multiroom_n2", 16, full_obs=True, seed=seed)
    rng = np.random.default_rng(seed)
    states = [torch.from_numpy(env.reset_arrays()["observation"])]
    while sum(len(s) for s in states) < count:
        out = env.step_arrays(rng.integers(0, 7, 16))
        states.append(torch.from_numpy(out["observation"]))
        done = out["done"][:, 0]
        if done.any():
            env.reset_arrays(done)
    return torch.cat(states)[:count]


def milliseconds(fn: Callable[[], object], repeats: int = 20) -> float:
    fn()
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - start) / repeats * 1e3


def main() -> None:
    torch.set_num_threads(1)
    torch.manual_seed(0)
    obs = full_grid_states(560)
    ensemble = ProximityEnsemble((13, 13, 3), 2, input_kind="onehot")
    ensemble.distinct_states = False
    with torch.no_grad():
        fp32 = milliseconds(lambda: ensemble(obs))
        reference = ensemble.proximity_of(ensemble(obs))
        with torch.autocast("cpu", dtype=torch.bfloat16):
            bf16 = milliseconds(lambda: ensemble(obs))
            reduced = ensemble.proximity_of(ensemble(obs).float())
    diff = float((reduced - reference).abs().max())
    print(
        f"no-grad scoring of {len(obs)} full-grid states, 2 members: fp32 {fp32:.1f} ms, "
        f"bf16 autocast {bf16:.1f} ms ({fp32 / bf16:.2f}x); max |f difference| {diff:.4f}"
    )


if __name__ == "__main__":
    main()
