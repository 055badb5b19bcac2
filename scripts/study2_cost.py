"""study2's cost before it runs: every run of scripts/study2_design.py, its frames, and its
wall time on this 2-core VM for both backends, from the committed throughput figures. The
whole study runs on one backend: the source stages run on the study's BACKEND too.

    python -m scripts.study2_cost [--replicates 8] [--hard-seeds 3] [--lava 600000]
                                  [--n3-lava 800000]

Rates (frames per second per core; results/throughput/bench_2026-12-18.md, docs/benchmarks.md):

* source stages (2 solo jobs on 2 cores, on the study's backend): gym 8,333 / 2 = 4,167 for
  sparse; batched 4,167 x 1.15 = 4,791 (the bench: one default training on the batched
  engine runs at 1.15x the gym loop; source stages cannot pool, so the populations' 1.71x does
  not apply). Times a method factor, the same on both backends (InfODist's full-grid
  observation is cheap on the batched engine, so its gym factor is kept, if anything
  pessimistic): infodist 0.70 (results/infodist_reward/levers.md: 0.69-0.72x), the 7x7
  InfODist variants 0.88 (levers.md: 0.844-0.914x), the others assumed (explore's roll-in:
  0.8; distill's and capacity's extra loss terms: 0.9);
* transfers in stacked populations, 1 per core: gym 10,937 / 2 = 5,469, batched 18,421 / 2 =
  9,211 (the bench's training rows, no evaluation);
* what a run spends outside training (planning, setup, evaluations): ``bash
  scripts/time_sweep.sh`` measured 41.3 s (gym) and 5.7 s (batched) per 102,400-frame run with
  1,200 evaluation episodes; charged here per evaluation episode (34 ms, 4.8 ms), a transfer
  evaluating 100 episodes every 25k frames plus at its start and end, a source stage 200
  every 20,480 frames plus its end;
* InfODist's 2,000 demonstrations: 300 s per source seed (scripts/demo_frames.py replayed
  ~25k teacher steps in ~5 CPU-minutes on this VM, shared), the 7x7 variants' 200: 30 s,
  on either backend (not measured on the batched engine).

"Slow day": x1.7, the ratio between these rates and what results/study's own transfers ran at
(1,816 frames per CPU-second in gym populations, evaluations included, against ~2,970 here
for a 400k-frame run): the VM's speed varied 2.9-3.7x between days (docs/benchmarks.md).
Wall time: each step's groups (populations or source jobs) scheduled on 2 workers in order,
as the launchers do.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence

from scripts.study2_design import (
    EASY_SEEDS,
    HARD_SEEDS,
    HARD_TARGETS,
    METHODS,
    PILOT_REPLICATE,
    REPLICATES,
    SEED_BLOCK,
    SOURCE_ORDER,
    Step,
    population_size,
    source_budget,
    source_step,
    steps,
)

BATCH = 2048
WORKERS = 2
#: One solo training on the batched engine: 1.15x the gym loop (bench_2026-12-18.md).
BATCHED_SOLO = 1.15
SOURCE_RATE = {"gym": 8_333 / 2, "batched": 8_333 / 2 * BATCHED_SOLO}
TRANSFER_RATE = {"gym": 10_937 / 2, "batched": 18_421 / 2}
EPISODE_S = {"gym": 41.3 / 1_200, "batched": 5.7 / 1_200}
METHOD_SPEED = {
    "infodist": 0.70,
    "infodist_paper": 0.88,
    "infodist_control": 0.88,
    "explore": 0.8,
    "distill": 0.9,
    "capacity": 0.9,
}
DEMO_S = {"infodist": 300.0, "infodist_paper": 30.0}
SLOW_DAY = 1.7
TEACHER_BUDGET = 200_000
DEMO_FRAMES = {"infodist": 25_000, "infodist_paper": 2_500}
NEEDS_TEACHER = ("infodist", "infodist_paper", "infodist_control", "explore")
STUDY_BUDGETS = {
    "multiroom_key": 400_000,
    "multiroom_box": 400_000,
    "multiroom_n3": 100_000,
    "multiroom_ball": 100_000,
}


def trained(frames: int) -> int:
    """Frames a budget trains: whole 2,048-frame batches."""
    return -(-frames // BATCH) * BATCH


def makespan(durations: Sequence[float], workers: int = WORKERS) -> float:
    """Wall time of jobs handed, in order, to the first free of ``workers``."""
    free = [0.0] * workers
    for d in durations:
        i = free.index(min(free))
        free[i] += d
    return max(free)


def source_seconds(method: str, teacher: bool, backend: str) -> tuple[float, int]:
    """(CPU seconds, env frames) of one source seed of ``method`` on ``backend``, its teacher
    if it trains it."""
    rate, episode = SOURCE_RATE[backend], EPISODE_S[backend]
    frames = trained(source_budget(method))
    evals = (frames // 20_480 + 1) * 200
    cpu = frames / (rate * METHOD_SPEED.get(method, 1.0)) + evals * episode
    cpu += DEMO_S.get(method, 0.0)
    spent = frames + DEMO_FRAMES.get(method, 0)
    if teacher:
        t = trained(TEACHER_BUDGET)
        cpu += t / rate + (t // 20_480 + 1) * 200 * episode
        spent += t
    return cpu, spent


def transfer_seconds(frames: int, backend: str) -> float:
    """CPU seconds of one transfer run inside a population."""
    episodes = (frames // 25_000 + 2) * 100
    return frames / TRANSFER_RATE[backend] + episodes * EPISODE_S[backend]


def step_cost(step: Step, budgets: dict[str, int], backend: str) -> tuple[float, float, int]:
    """(wall s, CPU s, env frames) of one step."""
    if step.kind == "sources":
        jobs, frames = [], 0
        methods = [run.method for run in step.runs]
        first = next((m for m in methods if m in NEEDS_TEACHER), None)
        for method in methods:
            # The first job that needs the replicate's teachers trains them.
            cpu, spent = source_seconds(method, method == first, backend)
            jobs.append(SEED_BLOCK * cpu)
            frames += SEED_BLOCK * spent
        return makespan(jobs), sum(jobs), frames
    budget = trained(budgets[step.target])
    size = population_size(len(step.runs))
    groups = [min(size, len(step.runs) - i) for i in range(0, len(step.runs), size)]
    per_run = transfer_seconds(budget, backend)
    jobs = [k * per_run for k in groups]
    return makespan(jobs), sum(jobs), budget * len(step.runs)


def pilot_cost(backend: str, budget: int = 1_200_000, seeds: int = 3) -> tuple[float, int]:
    """(wall s, frames) of scripts/study2_pilot.sh: 3 explore sources (their 3 teachers) and
    explore on lava and n3_lava, ``seeds`` each, ``budget`` frames. The population launcher
    trains the sources while planning, one after the other; then two populations of
    ``seeds`` runs, one per core."""
    cpu_src, frames_src = source_seconds("explore", True, backend)
    per_run = transfer_seconds(trained(budget), backend)
    wall = 3 * cpu_src + seeds * per_run
    return wall, 3 * frames_src + 2 * seeds * trained(budget)


def summary(replicates: int, budgets: dict[str, int], hard_seeds: int = HARD_SEEDS) -> list[str]:
    plan = steps(replicates, hard_seeds)
    kinds = ("sources", "transfers", "robustness")
    lines = [
        f"R = {replicates} replicates, {hard_seeds} transfer seeds per hard target and "
        f"{EASY_SEEDS} per easy one; budgets "
        + ", ".join(f"{t.removeprefix('multiroom_')} {b // 1000}k" for t, b in budgets.items()),
        "",
        "| part | runs | env frames (M) | gym: wall h (slow day) | batched: wall h (slow day) |",
        "|---|---:|---:|---:|---:|",
    ]
    totals = {"gym": 0.0, "batched": 0.0}
    runs_total, frames_total = 0, 0
    for kind in kinds:
        chosen = [s for s in plan if s.kind == kind]
        if kind == "sources":
            n_runs = replicates * (3 * len(SOURCE_ORDER) + 3)  # + the replicate's 3 teachers
        else:
            n_runs = sum(len(s.runs) for s in chosen)
        cost = {b: [step_cost(s, budgets, b) for s in chosen] for b in totals}
        frames = sum(c[2] for c in cost["gym"])
        assert frames == sum(c[2] for c in cost["batched"])
        walls = {b: sum(c[0] for c in cost[b]) / 3600 for b in totals}
        for b in totals:
            totals[b] += walls[b]
        runs_total, frames_total = runs_total + n_runs, frames_total + frames
        label = {
            "sources": "source stages (+ teachers, demos)",
            "transfers": "transfers",
            "robustness": "robustness check",
        }[kind]
        lines.append(
            f"| {label} | {n_runs} | {frames / 1e6:.1f} | {walls['gym']:.1f} "
            f"({walls['gym'] * SLOW_DAY:.1f}) | {walls['batched']:.1f} "
            f"({walls['batched'] * SLOW_DAY:.1f}) |"
        )
    lines.append(
        f"| **study** | **{runs_total}** | **{frames_total / 1e6:.1f}** | "
        f"**{totals['gym']:.1f}** ({totals['gym'] * SLOW_DAY:.1f}) | "
        f"**{totals['batched']:.1f}** ({totals['batched'] * SLOW_DAY:.1f}) |"
    )
    pilot = {b: pilot_cost(b) for b in totals}
    lines.append(
        f"| pilot (not study data) | 18 | {pilot['gym'][1] / 1e6:.1f} | "
        f"{pilot['gym'][0] / 3600:.1f} ({pilot['gym'][0] / 3600 * SLOW_DAY:.1f}) | "
        f"{pilot['batched'][0] / 3600:.1f} ({pilot['batched'][0] / 3600 * SLOW_DAY:.1f}) |"
    )
    sittings = {b: math.ceil(totals[b] / 2.5) for b in totals}
    slow = {b: math.ceil(totals[b] * SLOW_DAY / 2.5) for b in totals}
    lines += [
        "",
        f"Sittings of 2.5 h: gym {sittings['gym']} ({slow['gym']} on slow days), batched "
        f"{sittings['batched']} ({slow['batched']}).",
    ]
    per_replicate = {
        b: sum(step_cost(s, budgets, b)[0] for s in plan if s.replicate == 0) / 3600 for b in totals
    }
    lines.append(
        f"One replicate (sources, transfers, robustness runs): gym {per_replicate['gym']:.2f} h, "
        f"batched {per_replicate['batched']:.2f} h."
    )
    # A sitting on a fresh machine that resumes a replicate whose source step is already in
    # the export retrains the transfer methods' sources first (scripts/study2.py).
    again = source_step(0, [m for m in SOURCE_ORDER if m in METHODS])
    retrain = {b: step_cost(again, budgets, b)[0] / 3600 for b in totals}
    lines.append(
        f"Retraining one replicate's transferred sources (a fresh machine resuming mid-"
        f"replicate, at most once a sitting): gym {retrain['gym']:.2f} h, batched "
        f"{retrain['batched']:.2f} h."
    )
    gym_rate, batched_rate = (math.floor(SOURCE_RATE[b] + 0.5) for b in ("gym", "batched"))
    lines.append(
        f"Source rates per core: gym {gym_rate:,}, batched {batched_rate:,} frames/s "
        f"(x{BATCHED_SOLO}, one solo training)."
    )
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--replicates", type=int, default=REPLICATES)
    parser.add_argument("--hard-seeds", type=int, default=HARD_SEEDS)
    parser.add_argument("--lava", type=int, default=600_000)
    parser.add_argument("--n3-lava", type=int, default=800_000)
    args = parser.parse_args()
    budgets = {
        **STUDY_BUDGETS,
        "multiroom_lava": args.lava,
        "multiroom_n3_lava": args.n3_lava,
    }
    assert set(budgets) >= set(HARD_TARGETS) and len(METHODS) == 9
    assert args.replicates <= PILOT_REPLICATE, "pilot seeds must lie outside the study's"
    print("\n".join(summary(args.replicates, budgets, args.hard_seeds)))


if __name__ == "__main__":
    main()
