"""The pilot's budget rule (results/study2/PLAN.md, "Budgets"), applied to its runs.

    python -m scripts.study2_pilot_table runs/study2_pilot

For each lava target: the greedy success curve of the pilot's method, averaged over its seeds;
``W(x)``, the mean of the evaluations at frames in ``(x - 75k, x]`` (3 evaluations of 100
episodes per seed, 25k apart); the gain over the last fifth of a budget B, ``W(B) - W(0.8 B)``.
The budget is the smallest B of the grid (400k, 500k, ..., the pilot's length) from which on
every grid budget gains less than 0.02 ("flat from B on", so one noisy window cannot pick it);
if none, the pilot's length, reported as not flattened.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from infodist.runs.files import EVAL_SUCCESS, METRICS_NAME, read_metrics_rows

TARGETS = ("multiroom_lava", "multiroom_n3_lava")
WINDOW = 75_000
FLAT = 0.02
GRID_START, GRID_STEP = 400_000, 100_000


def curves(run_dirs: list[Path]) -> list[tuple[np.ndarray, np.ndarray]]:
    """(frames, greedy success) of each run's evaluation rows."""
    out = []
    for run_dir in run_dirs:
        rows = [r for r in read_metrics_rows(run_dir) if r.get(EVAL_SUCCESS, "") != ""]
        frames = np.array([float(r["frames"]) for r in rows])
        out.append((frames, np.array([float(r[EVAL_SUCCESS]) for r in rows])))
    return out


def window(runs: list[tuple[np.ndarray, np.ndarray]], x: float) -> float:
    """Mean over runs of each run's mean success at frames in (x - WINDOW, x]."""
    return float(np.mean([s[(f > x - WINDOW) & (f <= x)].mean() for f, s in runs]))


def budget(runs: list[tuple[np.ndarray, np.ndarray]], length: int) -> tuple[int, bool, list]:
    """(budget, flattened, [(B, gain)]) by the module docstring's rule."""
    grid = list(range(GRID_START, length + 1, GRID_STEP))
    gains = [(b, window(runs, b) - window(runs, 0.8 * b)) for b in grid]
    for i, (b, _) in enumerate(gains):
        if all(g < FLAT for _, g in gains[i:]):
            return b, True, gains
    return length, False, gains


def main(pilot: Path) -> None:
    for target in TARGETS:
        dirs = sorted(p.parent for p in pilot.glob(f"*/{target}/seed*/{METRICS_NAME}"))
        runs = curves(dirs)
        length = int(min(f.max() for f, _ in runs) // GRID_STEP * GRID_STEP)
        chosen, flat, gains = budget(runs, length)
        table = ", ".join(f"{b // 1000}k {g:+.3f}" for b, g in gains)
        state = "flat from there on" if flat else "NOT flattened within the pilot"
        print(f"{target}: {len(runs)} runs; gain over the last fifth: {table}")
        print(f"{target}: budget {chosen} ({state})")


if __name__ == "__main__":
    main(Path(sys.argv[1]))
