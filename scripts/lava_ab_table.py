"""Lava A/B with the source fixed (scripts/lava_ab.sh): gym vs batched transfers, per seed.

    python scripts/lava_ab_table.py [--data results/batched_learning/lava_ab]
    python scripts/lava_ab_table.py --collect runs/lava_ab   (copy the compact data first)

Reads ``DATA/{gym,batched}/seedK/{summary.json,metrics.csv}`` (the metrics rows with an
``eval/success``, which is all the scores read) and ``DATA/source/``. Prints per seed the
final greedy success (summary ``final_success``), the normalised AUC of ``eval/success``
over the budget and the frames to greedy 0.9 as ``infodist.report`` computes them; per
backend mean [min, max]; and for final success and AUC the difference of means (batched -
gym), its two-sided exact permutation p-value (every split of the 16 runs into 8 + 8), the
95% percentile bootstrap CI (100k resamples of each backend's seeds, seed 0) and Cohen's d.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pandas as pd

from infodist.runs.read import Run, load_run
from infodist.runs.scores import auc
from infodist.runs.tables import EVAL_SUCCESS, curve, final_success, frames_to_threshold

BACKENDS = ("gym", "batched")
#: The gym transfer of seed 0 made through the curriculum itself (``stage=transfer``, the
#: cached source): the recipe's run must equal it.
CHECK = "curriculum_check"
N_BOOTSTRAP = 100_000
SEED = 0
#: results/study's sparse multiroom_lava row (6 seeds, gym, stacked populations, older code;
#: its source has the same stage key as this one): context only.
STUDY = {"final_success": (0.627, 0.56, 0.69), "auc": (0.385, 0.343, 0.469)}


def collect(runs: Path, data: Path) -> None:
    """Copy each transfer's summary.json, its command-line overrides and its metrics.csv rows
    with an eval/success, and the source job's sources.json with the chosen source's
    summary.json."""
    for group in (*BACKENDS, f"{CHECK}/gym"):
        for run_dir in sorted((runs / group).glob("seed*")):
            if not (run_dir / "summary.json").exists():
                print(f"skipping unfinished {run_dir}")
                continue
            out = data / group / run_dir.name
            out.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(run_dir / "summary.json", out / "summary.json")
            shutil.copyfile(run_dir / ".hydra" / "overrides.yaml", out / "overrides.yaml")
            header, *rows = (run_dir / "metrics.csv").read_text().splitlines()
            column = header.split(",").index(EVAL_SUCCESS)  # the rows kept byte for byte
            kept = [row for row in rows if next(csv.reader([row]))[column] != ""]
            (out / "metrics.csv").write_text("\n".join([header, *kept]) + "\n")
    sources = json.loads((runs / "source_job" / "sources.json").read_text())
    out = data / "source"
    out.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(runs / "source_job" / "sources.json", out / "sources.json")
    shutil.copyfile(Path(sources["best"]["run_dir"]) / "summary.json", out / "summary.json")


def scores(run: Run) -> dict[str, float]:
    frames, success = curve(run.metrics, EVAL_SUCCESS)
    return {
        "seed": int(run.seed),
        "final_success": float(run.summary["final_success"]),
        "last_eval": final_success(run),
        "auc": auc(frames, success),
        "frames_to_threshold": frames_to_threshold(run),
    }


def load(data: Path) -> dict[str, pd.DataFrame]:
    tables = {}
    for backend in BACKENDS:
        runs = [load_run(d) for d in sorted((data / backend).glob("seed*"))]
        rows = [scores(r) for r in runs if r is not None]
        tables[backend] = pd.DataFrame(rows).sort_values("seed").reset_index(drop=True)
    return tables


def permutation_p(x: np.ndarray, y: np.ndarray) -> float:
    """Two-sided exact p of |mean(y) - mean(x)|: the share of all splits of the pooled runs
    into groups of the same sizes whose |difference| is at least the observed one."""
    pooled = np.concatenate([x, y])
    observed = abs(y.mean() - x.mean())
    total = pooled.sum()
    picks = np.array(list(itertools.combinations(range(pooled.size), y.size)))
    mean_y = pooled[picks].sum(axis=1) / y.size
    mean_x = (total - pooled[picks].sum(axis=1)) / x.size
    return float(np.mean(np.abs(mean_y - mean_x) >= observed - 1e-12))


def bootstrap_ci(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    rng = np.random.default_rng(SEED)
    xs = x[rng.integers(0, x.size, size=(N_BOOTSTRAP, x.size))].mean(axis=1)
    ys = y[rng.integers(0, y.size, size=(N_BOOTSTRAP, y.size))].mean(axis=1)
    low, high = np.percentile(ys - xs, [2.5, 97.5])
    return float(low), float(high)


def cohens_d(x: np.ndarray, y: np.ndarray) -> float:
    pooled = ((x.size - 1) * x.var(ddof=1) + (y.size - 1) * y.var(ddof=1)) / (x.size + y.size - 2)
    return float((y.mean() - x.mean()) / math.sqrt(pooled)) if pooled > 0 else math.nan


def frames_cell(value: float) -> str:
    return f"{value:,.0f}" if math.isfinite(value) else "never"


def report(data: Path) -> str:
    tables = load(data)
    source = json.loads((data / "source" / "summary.json").read_text())
    chosen = json.loads((data / "source" / "sources.json").read_text())
    lines = [
        f"Source: gym sparse on M1, seed {source['seed']} (best of seeds "
        f"{[s['seed'] for s in chosen['all']]}: final success "
        f"{[s['final_success'] for s in chosen['all']]}), final success "
        f"{source['final_success']:.3f}, frames to 0.9 "
        f"{frames_cell(frames_to_threshold_of(source))}",
        "",
        "| backend | seed | final greedy success | last eval/success | AUC | frames to 0.9 |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for backend, table in tables.items():
        for row in table.itertuples():
            lines.append(
                f"| {backend} | {row.seed} | {row.final_success:.2f} | {row.last_eval:.2f} "
                f"| {row.auc:.3f} | {frames_cell(row.frames_to_threshold)} |"
            )
    lines += [
        "",
        "| backend | seeds | final success mean [min, max] | AUC mean [min, max] | reached 0.9 |",
        "|---|---:|---|---|---:|",
    ]
    for backend, table in tables.items():
        fs, a = table["final_success"], table["auc"]
        reached = int(np.isfinite(table["frames_to_threshold"]).sum())
        lines.append(
            f"| {backend} | {len(table)} | {fs.mean():.3f} [{fs.min():.2f}, {fs.max():.2f}] "
            f"| {a.mean():.3f} [{a.min():.3f}, {a.max():.3f}] | {reached} of {len(table)} |"
        )
    fs, a = STUDY["final_success"], STUDY["auc"]
    lines += [
        f"| results/study sparse (gym; context) | 6 | {fs[0]:.3f} [{fs[1]:.2f}, "
        f"{fs[2]:.2f}] | {a[0]:.3f} [{a[1]:.3f}, {a[2]:.3f}] | 0 of 6 |",
        "",
        "| metric | batched - gym | permutation p (two-sided, exact) | 95% bootstrap CI "
        "| Cohen's d |",
        "|---|---:|---:|---|---:|",
    ]
    for metric in ("final_success", "auc"):
        x = tables["gym"][metric].to_numpy(float)
        y = tables["batched"][metric].to_numpy(float)
        low, high = bootstrap_ci(x, y)
        lines.append(
            f"| {metric} | {y.mean() - x.mean():+.4f} | {permutation_p(x, y):.3f} "
            f"| [{low:+.4f}, {high:+.4f}] | {cohens_d(x, y):+.2f} |"
        )
    lines += ["", *recipe_check(data)]
    return "\n".join(lines) + "\n"


def recipe_check(data: Path) -> list[str]:
    """Whether the curriculum's own transfers equal the recipe's runs of the same seed (every
    committed metrics row, every column but the timings, and the summary's scores)."""
    lines = []
    for check in sorted((data / CHECK / "gym").glob("seed*")):
        recipe = data / "gym" / check.name
        a, b = load_run(recipe), load_run(check)
        if a is None or b is None:
            continue
        cols = [c for c in a.metrics if not c.startswith("time/")]
        same = list(a.metrics.columns) == list(b.metrics.columns) and a.metrics[cols].equals(
            b.metrics[cols]
        )
        keys = ("final_success", "final_return", "final_length", "frames_to_threshold")
        same = same and all(a.summary.get(k) == b.summary.get(k) for k in keys)
        lines.append(
            f"Curriculum check, gym {check.name}: the stage=transfer run "
            f"{'equals' if same else 'DIFFERS FROM'} the recipe's run "
            f"({len(b.metrics)} evaluation rows, all columns but time/*, and the summary)"
        )
    return lines


def frames_to_threshold_of(summary: dict) -> float:
    value = summary.get("frames_to_threshold")
    return float(value) if value is not None else math.inf


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path("results/batched_learning/lava_ab"))
    parser.add_argument("--collect", type=Path, help="runs dir of scripts/lava_ab.sh to copy")
    args = parser.parse_args()
    if args.collect:
        collect(args.collect, args.data)
    print(report(args.data))


if __name__ == "__main__":
    main()
