"""Where a stacked population's iteration goes, section by section.

    python scripts/time_population.py K FRAMES [ENV] [OVERRIDES ...]   (e.g. env.backend=gym)

Trains K default runs (seeds 0..K-1) for FRAMES frames each as one population
(``infodist.loop.population``) with wall-clock timers around its collection, update and
sync, the vector envs' step and reset (and, on the batched engine, the layout generation
inside them), the stacked encoder and the loss forward; prints
milliseconds per population iteration (K x 2,048 frames), and the code it ran (``code:``):
run as a file, it imports the *installed* package, so to time another checkout put that
checkout first on the path (``PYTHONPATH=DIR:DIR/scripts``).
"""

from __future__ import annotations

import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

from time_sections import timed  # scripts/ is on the path when run as a script

import infodist
from infodist.config import compose
from infodist.envs.batched import layouts
from infodist.envs.batched.torchrl_env import BatchedMiniGridEnv
from infodist.envs.vector_env import MiniGridVecEnv
from infodist.loop.population import PopulationTrainer


def timed_in_place(owner: Any, name: str, totals: dict[str, float], key: str) -> None:
    """Time every call of ``owner.name`` into ``totals[key]`` (``time_sections.timed``)."""
    setattr(owner, name, timed(totals, key, getattr(owner, name)))


def main(size: int, frames: int, env: str, extra: list[str]) -> None:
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
                *extra,
            ]
        )
        for s in range(size)
    ]
    population = PopulationTrainer(cfgs)
    totals: dict[str, float] = defaultdict(float)
    for name in ("collect", "update", "_sync_runs"):
        timed_in_place(population, name, totals, name.strip("_"))
    # the gym envs' numpy API, or the batched engine's tensor API (the default backend)
    timed_in_place(MiniGridVecEnv, "step_arrays", totals, "env step")
    timed_in_place(MiniGridVecEnv, "reset_arrays", totals, "env reset")
    timed_in_place(BatchedMiniGridEnv, "step_tensors", totals, "env step")
    timed_in_place(BatchedMiniGridEnv, "reset_tensors", totals, "env reset")
    # inside the batched engine's step and reset: drawing the layouts of new episodes
    timed_in_place(layouts, "generate_chunk_with", totals, "layout generation (batched)")
    timed_in_place(population.encoder, "forward", totals, "encoder forward (policy, GAE, loss)")
    timed_in_place(population.loss_module, "forward", totals, "ClipPPOLoss forward")
    start = time.perf_counter()
    population.train()
    total = time.perf_counter() - start
    iterations = frames // (cfgs[0].num_envs * cfgs[0].num_steps)
    print(f"code: {Path(infodist.__file__).parent.parent}")
    print(f"K={size} on {env}: {size * frames / total:,.0f} frames/s in all")
    print("| section | ms per population iteration |")
    print("|---|---:|")
    for key, seconds in totals.items():
        print(f"| {key} | {seconds / iterations * 1e3:.0f} |")


if __name__ == "__main__":
    env_name = sys.argv[3] if len(sys.argv) > 3 else "multiroom_n2"
    main(int(sys.argv[1]), int(sys.argv[2]), env_name, sys.argv[4:])
