"""async_collection's effect on learning: sync vs async, per task and seed (scripts/async_ab.sh).

    python scripts/async_ab_table.py runs/async_ab runs/study [--out results/throughput/async_ab.md]

M1 rows: both arms from ``AB/m1`` (single-stage runs, ``async_collection`` in the summary's
run dir name). Target rows: the async arm from ``AB/transfer``, the sync arm the study's
sparse transfers of the same targets and seeds (same sources, budgets and settings).
Prints final greedy success, AUC over the budget, frames to 0.9 and the run's frames/s.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from infodist.runs.read import Run, find_summaries, load_run
from infodist.runs.scores import auc
from infodist.runs.tables import EVAL_SUCCESS, curve, final_success, frames_to_threshold


def runs_under(root: Path) -> list[Run]:
    return [r for r in (load_run(p.parent) for p in find_summaries(root)) if r is not None]


def scores(run: Run) -> tuple[float, float, float, float]:
    frames, success = curve(run.metrics, EVAL_SUCCESS)
    return final_success(run), auc(frames, success), frames_to_threshold(run), run.summary["fps"]


def cell(values: list[float], fmt: str) -> str:
    finite = [v for v in values if np.isfinite(v)]
    shown = ", ".join("-" if not np.isfinite(v) else format(v, fmt) for v in values)
    mean = format(np.mean(finite), fmt) if finite else "-"
    return f"{mean} ({shown})"


def table(groups: dict[tuple[str, str], list[Run]]) -> str:
    lines = [
        "| task | collection | seeds | final success | AUC | frames to 0.9 | frames/s |",
        "|---|---|---:|---|---|---|---|",
    ]
    for (task, mode), runs in sorted(groups.items()):
        runs = sorted(runs, key=lambda r: r.seed)
        cols = list(zip(*(scores(r) for r in runs), strict=True))
        lines.append(
            f"| {task} | {mode} | {len(runs)} | {cell(cols[0], '.3f')} | {cell(cols[1], '.3f')} "
            f"| {cell(cols[2], '.0f')} | {cell(cols[3], '.0f')} |"
        )
    return "\n".join(lines) + "\n\nmean (per seed, seeds in order); frames to 0.9: - = never.\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("ab", type=Path)
    parser.add_argument("study", type=Path)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    groups: dict[tuple[str, str], list[Run]] = {}
    for run in runs_under(args.ab / "m1"):
        mode = "async" if "async_collection=True" in str(run.path) else "sync"
        groups.setdefault(("M1 " + run.env, mode), []).append(run)
    targets = {}
    for run in runs_under(args.ab / "transfer"):
        groups.setdefault((run.env, "async"), []).append(run)
        targets.setdefault(run.env, set()).add(run.seed)
    for env, seeds in targets.items():
        for seed in sorted(seeds):
            run = load_run(args.study / "sparse" / env / f"seed{seed}")
            if run is not None:
                groups.setdefault((env, "sync (the study's run)"), []).append(run)
    text = table(groups)
    print(text)
    if args.out:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
