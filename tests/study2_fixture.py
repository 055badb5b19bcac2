"""A tiny synthetic study laid out as training writes it, and the committed compact fixture.

``write_raw_study(root)`` writes 3 methods (infodist, sparse, random) x 2 hard targets (key,
lava) x 2 replicates x 2 transfer seeds as curriculum jobs do: each job dir holds
``summary.json``, ``metrics.csv`` (training and evaluation rows), Hydra's
``.hydra/config.yaml`` and ``sources.json``; the source stages (2 seeds per replicate) live in
a stage cache beside the sweep, infodist's with the final checkpoint's rank record. One random
run logged NaN evaluations (a failure to score as 0).

``python -m tests.study2_fixture`` regenerates ``tests/fixtures/study2_runs`` (the export of
those runs) and ``tests/fixtures/study2_report`` (the report's CSVs on it); the tests check both
are what the code writes today.
"""

from __future__ import annotations

import csv
import json
import shutil
import tempfile
from pathlib import Path

FIXTURES = Path(__file__).resolve().parent / "fixtures"
RUNS = FIXTURES / "study2_runs"
REPORT = FIXTURES / "study2_report"
REPORT_FILES = ("results.csv", "improvement.csv", "verdicts.csv")
#: Few resamples keep the fixture's report fast; the numbers are pinned, not their precision.
RESAMPLES = 200

METHODS = ("infodist", "sparse", "random")
TARGETS = ("multiroom_key", "multiroom_lava")
REPLICATES, SEEDS, SOURCE_SEEDS = 2, 2, 2
BUDGET, EVAL_EVERY, UPDATE = 8192, 2048, 1024
SOURCE_FRAMES = 4096
#: Final success per (method, target) before the replicate and seed offsets.
#: Replicates of infodist and sparse overlap on key, so its P(X > Y) has a real interval.
LEVEL = {
    ("infodist", "multiroom_key"): 0.91,
    ("infodist", "multiroom_lava"): 0.5,
    ("sparse", "multiroom_key"): 0.89,
    ("sparse", "multiroom_lava"): 0.6,
    ("random", "multiroom_key"): 0.1,
    ("random", "multiroom_lava"): 0.0,
}
NAN_RUN = ("random", "multiroom_lava", 1, 1)


def job_config(method: str, target: str, replicate: int, seed: int, cache: Path) -> str:
    """A curriculum job's ``.hydra/config.yaml``: the keys a real one has that matter here,
    interpolations and machine paths as Hydra writes them."""
    return f"""lr: 0.001
gamma: 0.99
entropy_coef: 0.01
seed: {seed}
total_frames: 200000
num_envs: 16
num_workers: 1
progress: false
run_dir: ${{hydra:runtime.output_dir}}
cache_dir: {cache}
stage: all
init_from: null
eval:
  episodes: 200
  every_frames: 20480
  num_envs: 20
  success_threshold: 0.9
  at_start: false
curriculum:
  source: multiroom_n2
  source_seeds: {SOURCE_SEEDS}
  replicate: {replicate}
  source_frames: {SOURCE_FRAMES}
  transfer_frames: 300000
  transfer_budgets:
    multiroom_key: {BUDGET}
    multiroom_lava: {BUDGET}
    multiroom_box: 400000
  eval_every: {EVAL_EVERY}
  eval_episodes: 100
  transfer_ppo:
    normalize_advantage: true
  source_analysis: true
  analysis_every: {UPDATE}
method:
  name: {method}
  source_stage: {"false" if method == "random" else "true"}
  shaping_discount: ${{gamma}}
env:
  name: {target}
  full_obs: false
  backend: gym
logger:
  backend: csv
"""


def write_csv(path: Path, rows: list[dict]) -> None:
    columns = list(dict.fromkeys(key for row in rows for key in row))
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, columns, restval="")
        writer.writeheader()
        writer.writerows(rows)


def success(method: str, target: str, replicate: int, seed: int, frames: int) -> float:
    final = max(0.0, LEVEL[(method, target)] - 0.05 * replicate + 0.02 * seed)
    return round(min(1.0, final) * min(1.0, frames / 6000), 4)


def transfer_rows(method: str, target: str, replicate: int, seed: int) -> list[dict]:
    broken = (method, target, replicate, seed) == NAN_RUN
    rows = []
    for update in range(BUDGET // UPDATE + 1):
        frames = update * UPDATE
        row: dict = {"update": update, "frames": frames}
        if frames % EVAL_EVERY == 0:
            value = success(method, target, replicate, seed, frames)
            row.update(
                {
                    "eval/success": "nan" if broken else value,
                    "eval/return": "nan" if broken else round(0.8 * value, 4),
                    "eval/length": round(40 - 20 * value, 2),
                }
            )
        if update:
            row.update(
                {
                    "ppo/entropy": round(1.9 - 0.1 * update - 0.05 * replicate, 4),
                    "train/episodes": 30 + update,
                    "train/success": round(
                        0.8 * success(method, target, replicate, seed, frames), 4
                    ),
                    "train/length": round(38 - update, 2),
                }
            )
        rows.append(row)
    return rows


def source_rows(method: str, seed: int) -> list[dict]:
    rows = []
    for update in range(1, SOURCE_FRAMES // UPDATE + 1):
        visits = 2.0 + seed if method == "sparse" else 1.0 + 0.5 * seed
        rows.append(
            {
                "update": update,
                "frames": update * UPDATE,
                "analysis/erank": 20.0 - update + (5 if method == "infodist" else 0) + seed,
                "analysis/srank": 12 - update + seed,
                "analysis/offpath_visits": round(visits / update, 4),
                "analysis/offpath_visits_running": round(visits / update + 0.1, 4),
                "train/episodes": 40 + update,
                "train/length": 30 - update - seed,
            }
        )
    return rows


def source_summary(method: str, seed: int) -> dict:
    return {
        "method": method,
        "env": "multiroom_n2",
        "seed": seed,
        "stage": "source",
        "frames": SOURCE_FRAMES,
        "final_success": round(0.9 + 0.02 * ((seed * 7) % 3), 3),
        "frames_to_threshold": None,
        "success_threshold": 0.9,
    }


def write_sources(cache: Path) -> dict[tuple[str, int], Path]:
    dirs = {}
    for method in METHODS[:2]:
        for seed in range(REPLICATES * SOURCE_SEEDS):
            run_dir = cache / "sources" / f"{method}-multiroom_n2-seed{seed}-0123456789abcdef"
            run_dir.mkdir(parents=True)
            (run_dir / "summary.json").write_text(json.dumps(source_summary(method, seed)))
            write_csv(run_dir / "metrics.csv", source_rows(method, seed))
            if method == "infodist":  # the end-of-stage record; sparse's predate it
                record = {"frames": SOURCE_FRAMES, "updates": 4, "analysis/erank": 30.5 + seed}
                (run_dir / "feature_rank.json").write_text(json.dumps(record))
            dirs[(method, seed)] = run_dir
    return dirs


def write_raw_study(root: Path) -> Path:
    """The raw study under ``root`` (module docstring); returns its sweep dir."""
    sweep, cache = root / "sweep", root / "cache"
    sources = write_sources(cache)
    for method in METHODS:
        for target in TARGETS:
            for replicate in range(REPLICATES):
                for seed in range(SEEDS):
                    run_dir = sweep / method / target / f"replicate={replicate}" / f"seed{seed}"
                    write_transfer(run_dir, method, target, replicate, seed, sources, cache)
    return sweep


def write_transfer(
    run_dir: Path,
    method: str,
    target: str,
    replicate: int,
    seed: int,
    sources: dict[tuple[str, int], Path],
    cache: Path,
) -> None:
    (run_dir / ".hydra").mkdir(parents=True)
    (run_dir / ".hydra" / "config.yaml").write_text(
        job_config(method, target, replicate, seed, cache)
    )
    rows = transfer_rows(method, target, replicate, seed)
    reached = [
        r["frames"]
        for r in rows
        if isinstance(r.get("eval/success"), float) and r["eval/success"] >= 0.9
    ]
    summary = {
        "method": method,
        "env": target,
        "seed": seed,
        "stage": "transfer",
        "frames": BUDGET,
        "final_success": rows[-1]["eval/success"]
        if (method, target, replicate, seed) != NAN_RUN
        else float("nan"),
        "frames_to_threshold": reached[0] if reached else None,
        "success_threshold": 0.9,
        "replicate": replicate,
    }
    if method != "random":
        seeds = list(range(replicate * SOURCE_SEEDS, (replicate + 1) * SOURCE_SEEDS))
        listed = [
            {**source_summary(method, s), "run_dir": str(sources[(method, s)])} for s in seeds
        ]
        best = max(listed, key=lambda entry: entry["final_success"])
        (run_dir / "sources.json").write_text(json.dumps({"best": best, "all": listed}))
        summary.update(
            source_env="multiroom_n2",
            source_run=best["run_dir"],
            source_seed=best["seed"],
            source_success=best["final_success"],
            source_seeds=seeds,
        )
    else:
        summary.update(source_env=None, source_run=None, source_seed=None, source_seeds=None)
    (run_dir / "summary.json").write_text(json.dumps(summary))
    write_csv(run_dir / "metrics.csv", rows)


def regenerate() -> None:
    """Rewrite the committed fixture and its report from ``write_raw_study``."""
    from infodist.report import make_report
    from infodist.runs.export import export

    with tempfile.TemporaryDirectory() as tmp:
        sweep = write_raw_study(Path(tmp))
        shutil.rmtree(RUNS, ignore_errors=True)
        export(sweep, RUNS)
        out = Path(tmp) / "report"
        make_report(RUNS, out, n_resamples=RESAMPLES)
        REPORT.mkdir(parents=True, exist_ok=True)
        for name in REPORT_FILES:
            shutil.copyfile(out / name, REPORT / name)


if __name__ == "__main__":
    regenerate()
