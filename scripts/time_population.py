"""Where a stacked population's iteration goes, section by section.

    python scripts/time_population.py K FRAMES [ENV]

Trains K default runs (seeds 0..K-1) for FRAMES frames each as one population
(``infodist.loop.population``) with wall-clock timers around its collection, update and
sync, the vector envs' step and reset, the stacked encoder and the loss forward; prints
milliseconds per population iteration (K x 2,048 frames).
"""

from __future__ import annotations

import sys
import tempfile
import time
from collections import defaultdict
from typing import Any

from infodist.config import compose
from infodist.envs.vector_env import MiniGridVecEnv
from infodist.loop.population import PopulationTrainer


def timed(owner: Any, name: str, totals: dict[str, float], key: str) -> None:
    original = getattr(owner, name)

    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return original(*args, **kwargs)
        finally:
            totals[key] += time.perf_counter() - start

    setattr(owner, name, wrapper)


def main(size: int, frames: int, env: str) -> None:
    root = tempfile.mkdtemp()
    overrides = ["eval.every_frames=0", "eval.episodes=1", "progress=false", "raw_fps_frames=0"]
    cfgs = [
        compose(
            [
                f"run_dir={root}/seed{s}",
                f"env={env}",
                f"seed={s}",
                f"total_frames={frames}",
                *overrides,
            ]
        )
        for s in range(size)
    ]
    population = PopulationTrainer(cfgs)
    totals: dict[str, float] = defaultdict(float)
    for name in ("rollout", "update", "_sync_runs"):
        timed(population, name, totals, name.strip("_"))
    timed(MiniGridVecEnv, "step_arrays", totals, "env step")
    timed(MiniGridVecEnv, "reset_arrays", totals, "env reset")
    timed(population.encoder, "forward", totals, "encoder forward (policy, GAE, loss)")
    timed(population.loss_module, "forward", totals, "ClipPPOLoss forward")
    start = time.perf_counter()
    population.train()
    total = time.perf_counter() - start
    iterations = frames // (cfgs[0].num_envs * cfgs[0].num_steps)
    print(f"K={size} on {env}: {size * frames / total:,.0f} frames/s in all")
    print("| section | ms per population iteration |")
    print("|---|---:|")
    for key, seconds in totals.items():
        print(f"| {key} | {seconds / iterations * 1e3:.0f} |")


if __name__ == "__main__":
    main(int(sys.argv[1]), int(sys.argv[2]), sys.argv[3] if len(sys.argv) > 3 else "multiroom_n2")
