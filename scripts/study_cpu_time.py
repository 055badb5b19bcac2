"""CPU time of a study: the wall time of every training stage it used, one core each.

    python scripts/study_cpu_time.py runs/paper-small
    python -m scripts.study_cpu_time results/study2/runs      (an export: infodist.runs.export)

Counts each source run (found through the jobs' ``sources.json``) once, the teachers and
experts trained while the study ran (by file time: a shared cache may hold older ones), and
every transfer job; ``wall_time_s + setup_time_s`` per stage (evaluations included). The K
runs of a stacked population (``hydra/launcher=population``: ``population`` in the summary)
shared one core for their wall time, so each counts ``wall_time_s / K``. Transfers are also
split by how they ran, with their frames per CPU-second: the launchers side by side.
"""

from __future__ import annotations

import sys
from collections.abc import Collection, Sequence
from pathlib import Path

from infodist.runs.files import SOURCES_NAME, SUMMARY_NAME, read_sources, read_summary

#: A teacher finishes at most this long before the first source stage that needs it.
TEACHER_WINDOW_S = 900


def stage_seconds(run_dir: Path) -> float:
    summary = read_summary(run_dir)
    shared = int(summary.get("population") or 1)
    wall = float(summary.get("wall_time_s", 0.0)) / shared
    return wall + float(summary.get("setup_time_s") or 0.0)


def transfer_modes(jobs: list[Path]) -> dict[str, tuple[int, float, float]]:
    """Per way of running ("alone", "population of K"): runs, CPU-seconds, frames."""
    modes: dict[str, list[float]] = {}
    for path in jobs:
        summary = read_summary(path)
        size = summary.get("population")
        mode = f"population of {size}" if size else "alone"
        runs, seconds, frames = modes.get(mode, [0, 0.0, 0.0])
        modes[mode] = [runs + 1, seconds + stage_seconds(path), frames + summary["frames"]]
    return {mode: (int(r), s, f) for mode, (r, s, f) in sorted(modes.items())}


def print_cpu_time(stages: dict[str, Collection[Path]], jobs: Sequence[Path]) -> None:
    """Each group of stages' runs and CPU-hours, then the transfer jobs' (split by how they
    ran, with their frames per CPU-second) and the total."""
    total = 0.0
    for label, runs in {**stages, "transfer jobs": jobs}.items():
        seconds = sum(stage_seconds(p) for p in runs)
        total += seconds
        print(f"{label}: {len(runs)} runs, {seconds / 3600:.2f} CPU-hours")
    for mode, (runs, seconds, frames) in transfer_modes(jobs).items():
        rate = frames / seconds if seconds else float("nan")
        print(f"  {mode}: {runs} runs, {seconds / 3600:.2f} CPU-hours, {rate:,.0f} frames/CPU-s")
    print(f"total: {total / 3600:.2f} CPU-hours")


def exported(study: Path) -> None:
    """An export holds each stage once (``<method>/source/seed<s>``, ``<method>/<env>/r<r>/
    seed<s>``): its CPU time, without what the export keeps no record of (sources retrained
    on a fresh machine, InfODist's demonstrations, evaluations outside a stage)."""
    stages = [p.parent for p in study.glob(f"**/{SUMMARY_NAME}")]
    sources = [p for p in stages if p.parent.name == "source"]
    jobs = [p for p in stages if p.parent.name != "source"]
    print_cpu_time({"source stages": sources}, jobs)


def main(study: Path) -> None:
    listings = list(study.glob(f"**/{SOURCES_NAME}"))
    if not listings:
        exported(study)
        return
    sources: set[Path] = set()
    for listing in listings:
        for run in read_sources(listing.parent)["all"]:
            sources.add(Path(run["run_dir"]))
    jobs = [p.parent for p in study.glob(f"**/{SUMMARY_NAME}") if "sources" not in p.parts]
    # Teachers/experts live beside the sources; count those trained while the study ran.
    caches = {p.parent.parent for p in sources}
    first = min((p / SUMMARY_NAME).stat().st_mtime for p in sources) - TEACHER_WINDOW_S
    teachers = {
        p.parent
        for c in caches
        for p in (c / "teachers").glob(f"*/{SUMMARY_NAME}")
        if p.stat().st_mtime >= first
    }
    print_cpu_time({"source stages": sources, "teachers/experts in the cache": teachers}, jobs)


if __name__ == "__main__":
    main(Path(sys.argv[1]))
