"""CPU milliseconds per exact plan of the oracle (``shortest_actions``), per task.

    python -m scripts.bench_oracle [--layouts 50] [--repeats 3] [--tasks multiroom_n2,...]

Plans every task's first ``--layouts`` layouts from their reset state ``--repeats`` times and
prints the median and the slowest CPU milliseconds per plan against the 100 ms per-episode
budget the oracle was built for (docs/envs.md). A timing goal, so a benchmark and not a test:
the tests check that the plans are exact, this checks that they are cheap.
"""

from __future__ import annotations

import argparse
import statistics
import time

from infodist.envs import ENV_NAMES, make_env
from infodist.envs.oracle import shortest_actions

BUDGET_MS = 100.0


def plan_times_ms(task: str, layouts: int) -> list[float]:
    """CPU milliseconds of each layout's plan from reset (the reset itself not timed)."""
    env = make_env(task)
    times = []
    for seed in range(layouts):
        env.reset(seed=seed)
        start = time.process_time()
        shortest_actions(env)
        times.append((time.process_time() - start) * 1e3)
    env.close()
    return times


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--layouts", type=int, default=50, help="layouts per task (seeds 0..)")
    parser.add_argument("--repeats", type=int, default=3, help="passes per task (median kept)")
    parser.add_argument("--tasks", default=",".join(ENV_NAMES))
    args = parser.parse_args(argv)
    print(f"| task | median ms per plan | slowest plan, ms | within {BUDGET_MS:.0f} ms |")
    print("|---|---:|---:|---|")
    over = False
    for task in args.tasks.split(","):
        passes = [plan_times_ms(task, args.layouts) for _ in range(args.repeats)]
        per_plan = [statistics.median(column) for column in zip(*passes, strict=True)]
        slowest = max(per_plan)
        over |= slowest >= BUDGET_MS
        print(
            f"| {task} | {statistics.median(per_plan):.3f} | {slowest:.3f} | "
            f"{'yes' if slowest < BUDGET_MS else '**no**'} |"
        )
    return 1 if over else 0


if __name__ == "__main__":
    raise SystemExit(main())
