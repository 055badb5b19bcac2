"""The report's markdown: results tables and the source-stage table as text."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from infodist.runs.read import GIF_DIRNAME
from infodist.runs.scores import (
    CI_LEVEL,
)
from infodist.runs.tables import AGGREGATE_TARGET, HARD_AGGREGATE, HARD_TARGETS


def fmt(value: object, digits: int = 3) -> str:
    if isinstance(value, float | np.floating):
        return "" if math.isnan(value) else f"{value:.{digits}f}"
    return "" if value is None else str(value)


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[object]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(fmt(v) for v in row) + " |" for row in rows]
    return [*lines, ""]


def source_markdown(stages: pd.DataFrame) -> list[str]:
    lines = ["## Source stage (M1)", ""]
    if stages.empty:
        return [*lines, "No source runs found.", ""]
    header = [
        "method",
        "source env",
        "best seed",
        "its M1 success",
        "seeds found: success",
        "replicate",
    ]
    lines += markdown_table(header, stages.itertuples(index=False))
    lines += [
        "Best seed: the source seed the replicate's transfer runs loaded (`source_seed`, "
        "`source_success`; replicate r selects among source seeds `source_seeds`); without "
        "transfer runs, the source run found with the highest `final_success`.",
        "",
    ]
    return lines


def transfer_markdown(table: pd.DataFrame) -> list[str]:
    """Per-target tables (``mean [min, max]``, n seeds) and the per-method IQM table."""
    per_target = table[~table["target"].isin([AGGREGATE_TARGET, HARD_AGGREGATE])]
    targets = list(dict.fromkeys(per_target["target"]))
    methods = list(dict.fromkeys(table["method"]))
    lines = []
    for metric, name in (("final_success", "Final greedy success"), ("auc", "AUC over the budget")):
        lines += [f"## {name} per target: mean [min, max] (seeds)", ""]
        rows = []
        for method in methods:
            cells = [method]
            for target in targets:
                hit = per_target[
                    (per_target["method"] == method) & (per_target["target"] == target)
                ]
                if hit.empty:
                    cells.append("")
                    continue
                r = hit.iloc[0]
                cells.append(
                    f"{fmt(r[f'{metric}_mean'])} [{fmt(r[f'{metric}_min'], 2)}, "
                    f"{fmt(r[f'{metric}_max'], 2)}] ({r['n_seeds']})"
                )
            rows.append(cells)
        lines += markdown_table(["method", *targets], rows)
    lines += frames_markdown(per_target, methods, targets)
    level = int(round(100 * CI_LEVEL))
    titles = {
        AGGREGATE_TARGET: "Aggregate over targets",
        HARD_AGGREGATE: f"Aggregate over the hard targets ({', '.join(HARD_TARGETS)})",
    }
    for label, title in titles.items():
        agg = table[table["target"] == label]
        if agg.empty:
            continue
        lines += [
            f"## {title}: mean over targets of the IQM over replicates "
            f"[{level}% hierarchical-bootstrap CI]",
            "",
        ]
        rows = [
            [
                r["method"],
                r["n_targets"],
                r["n_replicates"],
                r["n_seeds"],
                f"{fmt(r['final_success_iqm'])} [{fmt(r['final_success_iqm_ci_low'])}, "
                f"{fmt(r['final_success_iqm_ci_high'])}]",
                f"{fmt(r['auc_iqm'])} [{fmt(r['auc_iqm_ci_low'])}, {fmt(r['auc_iqm_ci_high'])}]",
            ]
            for _, r in agg.iterrows()
        ]
        header = ["method", "targets", "replicates", "runs", "final success", "AUC"]
        lines += markdown_table(header, rows)
    return lines


def kilo_frames(frames: float) -> str:
    return "never" if math.isinf(frames) else f"{frames / 1000:.0f}k"


def frames_markdown(
    per_target: pd.DataFrame, methods: Sequence[str], targets: Sequence[str]
) -> list[str]:
    """The second primary metric: frames to greedy 0.9, median [min, max] over seeds."""
    cells = {
        (r["method"], r["target"]): (
            f"{kilo_frames(r['frames_to_threshold_median'])} "
            f"[{kilo_frames(r['frames_to_threshold_min'])}, "
            f"{kilo_frames(r['frames_to_threshold_max'])}] "
            f"({int(r['frames_to_threshold_reached'])}/{r['n_seeds']})"
        )
        for _, r in per_target.iterrows()
    }
    rows = [[m, *(cells.get((m, t), "") for t in targets)] for m in methods]
    return [
        "## Frames to greedy success 0.9 per target: median [min, max] (seeds reaching it / seeds)",
        "",
        *markdown_table(["method", *targets], rows),
        "`never`: not reached within the target's budget (the median is `never` once half the "
        "seeds never reach it).",
        "",
    ]


def portable_path(path: Path) -> str:
    """``path`` relative to the working directory (the repository, when run from it), or its
    last two parts: a report names no machine's absolute paths, so it can be committed and
    read anywhere."""
    resolved, cwd = Path(path).resolve(), Path.cwd().resolve()
    if cwd != Path(cwd.anchor) and resolved.is_relative_to(cwd):
        return resolved.relative_to(cwd).as_posix() or "."
    return Path(*resolved.parts[-2:]).as_posix()


def write_markdown(
    path: Path,
    root: Path,
    table: pd.DataFrame | None,
    stages: pd.DataFrame,
    n_resamples: int,
    seed: int,
    improvement: pd.DataFrame | None = None,
    verdicts: pd.DataFrame | None = None,
    start: dict[str, pd.DataFrame] | None = None,
    gifs: Sequence[str] = (),
) -> None:
    lines = ["# infodist report", "", f"Runs under `{portable_path(root)}`.", ""]
    lines += source_markdown(stages)
    if table is None:
        lines += [
            "## Transfer",
            "",
            "No transfer runs found: only the source-stage figures were written.",
            "",
        ]
    else:
        lines += transfer_markdown(table)
        lines += [
            "Final success: greedy success at the end of the budget (the last evaluation, or "
            "the summary's final one where the run trained past it). AUC: trapezoid of "
            "`eval/success` over [0, budget] divided by the budget (in [0, 1]). A run's NaN "
            "evaluation counts as success 0. IQM: per target, the mean of the middle 50% of "
            "the replicates' scores (a replicate's score: the mean over its transfer seeds); "
            "aggregates are the mean of those over the targets, so no target is trimmed. "
            f"CI: {n_resamples} hierarchical-bootstrap resamples (replicates, drawn jointly "
            "across targets, then seeds within each), percentile interval, RNG seed "
            f"{seed}.",
            "",
        ]
    if improvement is not None and len(improvement):
        lines += improvement_markdown(improvement)
    for name, frame in (start or {}).items():
        if len(frame):
            lines += start_markdown(name, frame)
    if verdicts is not None and len(verdicts):
        lines += verdicts_markdown(verdicts)
    if gifs:
        lines += gifs_markdown(gifs)
    path.write_text("\n".join(lines))


def gifs_markdown(gifs: Sequence[str]) -> list[str]:
    """Links to the episode GIFs in the report's ``gifs/`` (``infodist.visualize --best-of``)."""
    lines = [
        "## Episodes",
        "",
        "Greedy episodes of each (method, target)'s best transferred seed "
        "(`python -m infodist.visualize --best-of DIR`):",
        "",
    ]
    lines += [f"- [{name}]({GIF_DIRNAME}/{name})" for name in gifs]
    return [*lines, ""]


METRIC_NAMES = {
    "auc": "AUC",
    "frames_to_threshold": "frames to 0.9 (fewer is better)",
    "final_success": "final success",
}


def improvement_markdown(improvement: pd.DataFrame, method: str = "infodist") -> list[str]:
    """P(``method`` > baseline): a row per baseline, a ``P [low, high]`` column per metric over
    the hard targets (all targets when there are no easy ones), then per target on AUC."""
    mine = improvement[improvement["method"] == method]
    if mine.empty:
        return []
    aggregate = HARD_AGGREGATE if HARD_AGGREGATE in set(mine["target"]) else AGGREGATE_TARGET
    metrics = list(dict.fromkeys(mine["metric"]))
    baselines = list(dict.fromkeys(mine["baseline"]))
    targets = [
        t for t in dict.fromkeys(mine["target"]) if t not in (AGGREGATE_TARGET, HARD_AGGREGATE)
    ]

    def cell(rows: pd.DataFrame) -> str:
        if rows.empty:
            return ""
        r = rows.iloc[0]
        return f"{fmt(r.prob_improvement, 2)} [{fmt(r.ci_low, 2)}, {fmt(r.ci_high, 2)}]"

    def pick(baseline: str, metric: str, target: str) -> pd.DataFrame:
        m = mine[(mine["baseline"] == baseline) & (mine["metric"] == metric)]
        return m[m["target"] == target]

    rows = [[b, *(cell(pick(b, m, aggregate)) for m in metrics)] for b in baselines]
    header = ["baseline", *(f"P({method} > baseline): {METRIC_NAMES.get(m, m)}" for m in metrics)]
    per_target = [[b, *(cell(pick(b, "auc", t)) for t in targets)] for b in baselines]
    return [
        f"## Probability of improvement of {method} ({aggregate} targets)",
        "",
        *markdown_table(header, rows),
        f"## Probability of improvement of {method} per target: AUC",
        "",
        *markdown_table(["baseline", *targets], per_target),
        "P(X > Y) between replicates (`infodist.runs.hierarchical`): per target, the share "
        "of (X replicate, Y replicate) pairs in which X's replicate scores higher (a "
        "replicate's score is the mean over its transfer seeds; ties a half), then the mean "
        "over the targets; 0.5 is no difference. CI: the hierarchical bootstrap. Frames to "
        "0.9 are scored as the share of the budget left after reaching 0.9 (never: 0), on "
        "the targets where some run of either method reached it. `improvement.csv` has "
        "every ordered pair of methods; `improvement.png` the AUC matrices.",
        "",
    ]


def holm_cell(p: float, p_reverse: float) -> str:
    return "no data" if math.isnan(p) else f"{fmt(p)} ({fmt(p_reverse)})"


def verdicts_markdown(verdicts: pd.DataFrame) -> list[str]:
    """A line per claim (its verdict and Holm-adjusted p), then each comparison's numbers."""
    lines = ["## Verdicts, claim by claim", ""]
    header = [
        "claim",
        "verdict",
        "Holm p (reverse)",
        "comparison",
        "metric",
        "tasks",
        "replicates",
        "P [CI]",
        "p (reverse)",
        "outcome",
    ]
    rows = []
    for claim, group in verdicts.groupby("claim", sort=False):
        for i, r in enumerate(group.itertuples()):
            first = i == 0
            rows.append(
                [
                    f"{claim} ({r.where})" if first else "",
                    f"**{r.verdict}**" if first else "",
                    holm_cell(r.claim_p_holm, r.claim_p_reverse_holm) if first else "",
                    f"{r.better} beats {r.worse}",
                    r.metric,
                    r.tasks,
                    f"{r.n_replicates_better} v {r.n_replicates_worse}",
                    f"{fmt(r.effect, 2)} [{fmt(r.ci_low, 2)}, {fmt(r.ci_high, 2)}]",
                    f"{fmt(r.p_value)} ({fmt(r.p_value_reverse)})",
                    r.outcome,
                ]
            )
    lines += markdown_table(header, rows)
    alpha, margin = verdicts["alpha"].iloc[0], verdicts["margin"].iloc[0]
    lines += [
        f"Rule (`infodist.runs.verdicts`, fixed before the numbers; alpha {alpha:g}, "
        f"equivalence margin {margin:g}): each comparison's effect is P(X > Y) between "
        "replicates, averaged over the hard targets for transfers, with its 95% "
        "hierarchical-bootstrap CI and one-sided replicate-level permutation p-values both "
        "ways. A claim's p is its comparisons' largest p (intersection-union), its reverse p "
        "the smallest reverse p times the number of comparisons; both are Holm-adjusted over "
        "the claims. *Reproduced*: Holm p <= alpha, every CI above 0.5 and no comparison "
        "reversed on frames to 0.9; *reversed*: Holm reverse p <= alpha with that "
        "comparison's CI below 0.5; *no difference*: every CI within 0.5 +- the margin, over "
        "the targets and on each; else "
        "*undecided*. Source-stage claims take each source seed as a unit. With n v m "
        "units the smallest p is 1 / C(n + m, n) (`min_p` in `verdicts.csv`; 0.0040 at 5 v "
        "5 replicates), and Holm's first step needs it times the number of claims tested "
        "to be <= alpha.",
        "",
    ]
    return lines


#: Title and footnote of each transfer-start table (infodist.runs.tables.START_METRICS).
START_TEXT = {
    "entropy": (
        "Policy entropy at transfer start",
        "`ppo/entropy` of each transfer run's first PPO update (uniform over 7 actions: 1.95).",
    ),
    "zero_shot_success": (
        "Greedy success at transfer start (zero-shot)",
        "`eval/success` of the evaluation before the first target update.",
    ),
    "early_train_success": (
        "Training success over the first 50k target frames",
        "mean `train/success` of the sampled policy's episodes, updates up to 50k frames.",
    ),
    "early_train_length": (
        "Training episode length over the first 50k target frames",
        "mean `train/length` of the same episodes; horizons 40 (two rooms) and 60 (three): on "
        "the lava targets a short mean at low success means episodes ending in lava.",
    ),
}


def start_markdown(name: str, table: pd.DataFrame) -> list[str]:
    """Methods x targets: one transfer-start quantity, mean [min, max] (seeds)."""
    title, footnote = START_TEXT[name]
    targets = list(dict.fromkeys(table["target"]))
    rows = []
    for method, group in table.groupby("method", sort=False):
        cells = {
            r.target: f"{r.mean:.2f} [{r.min:.2f}, {r.max:.2f}] ({r.count})"
            for r in group.itertuples()
        }
        rows.append([method, *(cells.get(t, "") for t in targets)])
    return [
        f"## {title}: mean [min, max] (seeds)",
        "",
        *markdown_table(["method", *targets], rows),
        footnote,
        "",
    ]
