"""CPU time per layout of the batched engine's layout generation, per task (issue 27).

    python -m scripts.bench_layouts [--count 300] [--repeats 6] [--tasks multiroom_n2,...]

Generates ``--count`` layouts of each task's stream (``generate_chunk_with``, what a run's
``LayoutStream`` does in its process) ``--repeats`` times under three settings, interleaved:

- ``default``: the layout env as the engine uses it (no observation at reset; the
  solvability check ``oracle.plan_exists``, bounds first, search where they do not settle);
- ``with observation``: reset also builds the observation (as before the layout-only reset);
- ``search check``: the solvability check is always the A* search (as before the bounds);
- ``minigrid generator``: the rooms drawn by minigrid's own ``MultiRoomEnv._gen_grid``
  instead of ``infodist.envs.room_chain`` (as before session 21).

It prints the median CPU milliseconds per layout of each, and checks that the three give the
same layouts. Interleaving keeps the ratios fair; process time, not wall time, leaves out the
time the process waits for a core, but a busy machine still slows every setting (caches), so
run it idle.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np

from infodist.envs.batched.layouts import Layouts, generate_chunk_with, layout_env
from infodist.envs.multiroom import MultiRoomTask
from infodist.envs.oracle import NoPlanError, shortest_actions

TASKS = (
    "multiroom_n2,multiroom_n3,multiroom_n3_lava,multiroom_lava,multiroom_key,multiroom_box,"
    "multiroom_ball"
)
SETTINGS = ("default", "with observation", "search check", "minigrid generator")


def _search_only(env: MultiRoomTask) -> bool:
    try:
        shortest_actions(env, max_steps=env.max_steps)
    except NoPlanError:
        return False
    return True


@contextmanager
def setting(env: MultiRoomTask, name: str) -> Iterator[None]:
    """``env`` (a layout env) under setting ``name`` for the duration of the block."""
    env.observe = name == "with observation"
    env.minigrid_generator = name == "minigrid generator"
    if name == "search check":
        env._solvable = lambda: _search_only(env)  # type: ignore[method-assign]
    try:
        yield
    finally:
        env.observe = False
        env.minigrid_generator = False
        env.__dict__.pop("_solvable", None)


def timed(env: MultiRoomTask, seed: int, count: int) -> tuple[float, Layouts]:
    start = time.process_time()
    layouts = generate_chunk_with(env, seed, 0, count)
    return (time.process_time() - start) / count * 1e3, layouts


def same(a: Layouts, b: Layouts) -> bool:
    return all(
        np.array_equal(x, y)
        for x, y in ((a.grid, b.grid), (a.contents, b.contents), (a.agent, b.agent))
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--count", type=int, default=300, help="layouts per measurement")
    parser.add_argument("--repeats", type=int, default=6, help="measurements per setting")
    parser.add_argument("--tasks", default=TASKS, help="comma-separated task names")
    args = parser.parse_args(argv)
    header = (
        "default, ms/layout | with reset's observation | search as the check "
        "| minigrid's generator | same layouts"
    )
    print(f"| task | {header} |")
    print("|---|---:|---:|---:|---:|---|")
    for name in args.tasks.split(","):
        env = layout_env(name)
        generate_chunk_with(env, 0, 0, 20)  # warm caches
        times: dict[str, list[float]] = {s: [] for s in SETTINGS}
        identical = True
        for repeat in range(args.repeats):
            drawn = []
            for label in SETTINGS:
                with setting(env, label):
                    ms, layouts = timed(env, 1 + repeat, args.count)
                times[label].append(ms)
                drawn.append(layouts)
            identical &= all(same(drawn[0], other) for other in drawn[1:])
        medians = [statistics.median(times[s]) for s in SETTINGS]
        cells = " | ".join(f"{m:.3f}" for m in medians)
        print(f"| {name} | {cells} | {'yes' if identical else 'NO'} |")


if __name__ == "__main__":
    main()
