"""CPU time per layout of the batched engine's layout generation, per task (issue 27).

    python scripts/bench_layouts.py [--count 300] [--repeats 6] [--tasks multiroom_n2,...]

Generates ``--count`` layouts of each task's stream (``generate_chunk_with``, what a run's
``LayoutStream`` does in its process) ``--repeats`` times, alternating the layout env's
``observe`` flag (True: reset also builds the observation, as before the layout-only reset;
False: the default), and prints the median CPU milliseconds per layout of each. Interleaving
the two keeps the ratio fair between them; process time, not wall time, leaves out the time
the process waits for a core, but a busy machine still slows both (caches), so run it idle.
"""

from __future__ import annotations

import argparse
import statistics
import time

from infodist.envs.batched.layouts import generate_chunk_with, layout_env

TASKS = "multiroom_n2,multiroom_n3,multiroom_key,multiroom_lava,multiroom_box,multiroom_ball"


def per_layout_ms(env, seed: int, count: int) -> float:
    start = time.process_time()
    generate_chunk_with(env, seed, 0, count)
    return (time.process_time() - start) / count * 1e3


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--count", type=int, default=300, help="layouts per measurement")
    parser.add_argument("--repeats", type=int, default=6, help="measurements per setting")
    parser.add_argument("--tasks", default=TASKS, help="comma-separated task names")
    args = parser.parse_args(argv)
    print("| task | with reset's observation, ms/layout | layout-only (default) | saving |")
    print("|---|---:|---:|---:|")
    for name in args.tasks.split(","):
        env = layout_env(name)
        generate_chunk_with(env, 0, 0, 20)  # warm caches
        times: dict[bool, list[float]] = {True: [], False: []}
        for repeat in range(args.repeats):
            for observe in (True, False):
                env.observe = observe
                times[observe].append(per_layout_ms(env, 1 + repeat, args.count))
        env.observe = False
        full, lean = statistics.median(times[True]), statistics.median(times[False])
        print(f"| {name} | {full:.3f} | {lean:.3f} | {1 - lean / full:.0%} |")


if __name__ == "__main__":
    main()
