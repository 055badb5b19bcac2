"""Score tables of transfer runs: per (method, target) final success, AUC over the budget and
frames to 0.9, the IQM over replicates with its hierarchical-bootstrap CI and the mean of those
over targets; the per-target probability of improvement between every two methods; and the
source stages."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np
import pandas as pd

from infodist.runs.files import EVAL_SUCCESS, TRAIN_LENGTH
from infodist.runs.hierarchical import design, improvement_with_ci, iqm_with_ci
from infodist.runs.read import Run, note
from infodist.runs.scores import BOOTSTRAP_SEED, N_RESAMPLES, auc_over_budget

#: Fixed legend/colour order (colours C0, C1, ... of matplotlib's default cycle); methods added
#: later go last, so every earlier method keeps its colour.
METHOD_ORDER = (
    "infodist",
    "infodist_control",
    "explore",
    "distill",
    "sparse",
    "capacity",
    "random",
    "dense",
    "infodist_paper",
    "sparse_matched",
)
#: The six M2 targets in the paper's order; others found are appended alphabetically.
TARGET_ORDER = (
    "multiroom_n3",
    "multiroom_n3_lava",
    "multiroom_lava",
    "multiroom_key",
    "multiroom_ball",
    "multiroom_box",
)

AGGREGATE_TARGET = "all"
#: The targets where the paper's methods differ (infodist.runs.verdicts decides on them).
HARD_TARGETS = ("multiroom_key", "multiroom_box", "multiroom_lava", "multiroom_n3_lava")
HARD_AGGREGATE = "hard"
CSV_COLUMNS = (
    "method",
    "target",
    "n_targets",
    "n_replicates",
    "n_seeds",
    "final_success_mean",
    "final_success_min",
    "final_success_max",
    "auc_mean",
    "auc_min",
    "auc_max",
    "final_success_iqm",
    "final_success_iqm_ci_low",
    "final_success_iqm_ci_high",
    "auc_iqm",
    "auc_iqm_ci_low",
    "auc_iqm_ci_high",
    "frames_to_threshold_median",
    "frames_to_threshold_min",
    "frames_to_threshold_max",
    "frames_to_threshold_reached",
)


def curve(metrics: pd.DataFrame, column: str) -> tuple[np.ndarray, np.ndarray]:
    """(frames, values) of the rows where ``column`` was logged, sorted by frames."""
    if column not in metrics or "frames" not in metrics:
        return np.empty(0), np.empty(0)
    rows = metrics[["frames", column]].dropna().sort_values("frames")
    return rows["frames"].to_numpy(float), rows[column].to_numpy(float)


def summary_success(run: Run) -> float:
    """The summary's ``final_success``; a missing or NaN one is a failure (0)."""
    value = run.summary.get("final_success")
    return 0.0 if value is None or math.isnan(float(value)) else float(value)


def success_curve(run: Run) -> tuple[np.ndarray, np.ndarray]:
    """(frames, greedy success) of a transfer run: its logged evaluations, and the summary's
    final evaluation where the run trained past the last of them."""
    frames, success = curve(run.metrics, EVAL_SUCCESS)
    end = run.summary.get("frames")
    if end is not None and (not frames.size or float(end) > frames[-1]):
        frames, success = np.append(frames, float(end)), np.append(success, summary_success(run))
    return frames, success


def final_success(run: Run) -> float:
    """Greedy success at the end of the run (``success_curve``'s last point)."""
    _, success = success_curve(run)
    return float(success[-1]) if success.size else math.nan


def best_transfer_runs(runs: Iterable[Run]) -> dict[tuple[str, str], Run]:
    """(method, target) -> its best transfer run: highest final success, then fewest frames to
    the success threshold (a run that never reached it ranks last); the first found wins a tie.
    Runs of other stages are ignored."""

    def rank(run: Run) -> tuple[float, float]:
        frames = run.summary.get("frames_to_threshold")
        return final_success(run), -(math.inf if frames is None else frames)

    best: dict[tuple[str, str], Run] = {}
    for run in runs:
        if run.stage != "transfer":
            continue
        key = (run.method, run.env)
        if key not in best or rank(run) > rank(best[key]):
            best[key] = run
    return dict(sorted(best.items()))


def stage_success(run: Run) -> float:
    """A source run's success as its pipeline ranked it: summary ``final_success`` first.

    (The end-of-stage evaluation uses more episodes than the periodic ``eval/success``.)
    """
    value = run.summary.get("final_success")
    return float(value) if value is not None else final_success(run)


def frames_to_threshold(run: Run) -> float:
    """Frames to the summary's success threshold (greedy 0.9); ``inf`` if never reached."""
    value = run.summary.get("frames_to_threshold")
    return float(value) if value is not None else math.inf


def run_budget(run: Run) -> float:
    """The run's configured budget; without a recorded config, the frames it trained."""
    value = run.summary.get("budget", run.summary.get("frames"))
    if value is None:
        value = run.summary.get("frames")
    return math.nan if value is None else float(value)


def reach_score(frames: float, budget: float) -> float:
    """Frames to 0.9 as a score, higher better: the share of the budget left after first
    reaching 0.9 (the AUC over the budget of "has reached 0.9"); never reached: 0."""
    return max(0.0, 1.0 - frames / budget) if math.isfinite(frames) else 0.0


SCORE_COLUMNS = (
    "method",
    "target",
    "replicate",
    "seed",
    "fingerprint",
    "budget",
    "final_success",
    "auc",
    "frames_to_threshold",
    "reach",
    "path",
)


def transfer_scores(transfer: Iterable[Run]) -> pd.DataFrame:
    """One row per transfer run: its cell and unit, and its scores (failures score 0)."""
    rows = []
    for run in transfer:
        frames, success = success_curve(run)
        budget, to_threshold = run_budget(run), frames_to_threshold(run)
        rows.append(
            {
                "method": run.method,
                "target": run.env,
                "replicate": run.replicate,
                "seed": run.seed,
                "fingerprint": run.summary.get("fingerprint"),
                "budget": budget,
                "final_success": final_success(run),
                "auc": auc_over_budget(frames, success, budget),
                "frames_to_threshold": to_threshold,
                "reach": reach_score(to_threshold, budget),
                "path": str(run.path),
            }
        )
    scores = pd.DataFrame(rows, columns=list(SCORE_COLUMNS))
    return scores.sort_values(["method", "target", "replicate", "seed"], kind="stable")


def ordered(names: Iterable[str], order: Sequence[str]) -> list[str]:
    """``names`` in ``order`` first, then the rest alphabetically."""
    names = set(names)
    return [n for n in order if n in names] + sorted(names - set(order))


def summarise(values: pd.Series) -> dict[str, float]:
    v = values.dropna()
    if v.empty:
        return {"mean": math.nan, "min": math.nan, "max": math.nan}
    return {"mean": float(v.mean()), "min": float(v.min()), "max": float(v.max())}


def frames_summary(frames: pd.Series) -> dict[str, float]:
    """Median, min, max over seeds of frames to 0.9 (``inf``: not reached; the median is
    ``inf`` once half the seeds never reach it) and how many seeds reached it."""
    return {
        "median": float(frames.median()),
        "min": float(frames.min()),
        "max": float(frames.max()),
        "reached": int(np.isfinite(frames).sum()),
    }


def with_replicates(scores: pd.DataFrame) -> pd.DataFrame:
    """Scores made before replicates existed are all of replicate 0."""
    return scores if "replicate" in scores else scores.assign(replicate=0)


def per_target_rows(
    scores: pd.DataFrame, n_resamples: int = N_RESAMPLES, seed: int = BOOTSTRAP_SEED
) -> list[dict]:
    """Per (method, target): mean, min, max over its runs of final success and AUC, the IQM over
    its replicates with a hierarchical-bootstrap CI, and frames to 0.9's median, min, max and
    runs reaching it."""
    scores = with_replicates(scores)
    rows = []
    for (method, target), group in scores.groupby(["method", "target"]):
        row = {
            "method": method,
            "target": target,
            "n_targets": 1,
            "n_replicates": group["replicate"].nunique(),
            "n_seeds": len(group),
        }
        for metric in ("final_success", "auc"):
            row.update({f"{metric}_{k}": v for k, v in summarise(group[metric]).items()})
            per_target, _ = iqm_with_ci(design(group, method, metric), None, n_resamples, seed)
            value, low, high = per_target.get(target, (math.nan,) * 3)
            row[f"{metric}_iqm"], row[f"{metric}_iqm_ci_low"] = value, low
            row[f"{metric}_iqm_ci_high"] = high
        frames = frames_summary(group["frames_to_threshold"])
        row.update({f"frames_to_threshold_{k}": v for k, v in frames.items()})
        rows.append(row)
    return rows


def aggregate_rows(
    scores: pd.DataFrame,
    n_resamples: int = N_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
    label: str = AGGREGATE_TARGET,
) -> list[dict]:
    """Per method over its targets: the mean of the per-target IQMs over replicates, with a
    hierarchical-bootstrap CI (replicates drawn jointly across targets). Every target weighs
    the same; none is trimmed away, whatever its scale. Mean, min and max are over all runs."""
    scores = with_replicates(scores)
    rows = []
    for method, group in scores.groupby("method"):
        row = {
            "method": method,
            "target": label,
            "n_targets": group["target"].nunique(),
            "n_replicates": group["replicate"].nunique(),
            "n_seeds": len(group),
        }
        for metric in ("final_success", "auc"):
            row.update({f"{metric}_{k}": v for k, v in summarise(group[metric]).items()})
            _, overall = iqm_with_ci(design(group, method, metric), None, n_resamples, seed)
            row[f"{metric}_iqm"], row[f"{metric}_iqm_ci_low"] = overall[0], overall[1]
            row[f"{metric}_iqm_ci_high"] = overall[2]
        rows.append(row)
    return rows


def results_table(
    scores: pd.DataFrame, n_resamples: int = N_RESAMPLES, seed: int = BOOTSTRAP_SEED
) -> pd.DataFrame:
    """Per-(method, target) rows then each method's aggregate row, in the fixed orders; when
    the runs mix hard and easy targets, also an aggregate over the hard ones (``hard``)."""
    rows = per_target_rows(scores, n_resamples, seed) + aggregate_rows(scores, n_resamples, seed)
    aggregates = [AGGREGATE_TARGET]
    hard = scores[scores["target"].isin(HARD_TARGETS)]
    if 0 < hard["target"].nunique() < scores["target"].nunique():
        rows += aggregate_rows(hard, n_resamples, seed, HARD_AGGREGATE)
        aggregates.append(HARD_AGGREGATE)
    return in_fixed_order(pd.DataFrame(rows, columns=CSV_COLUMNS), aggregates)


def in_fixed_order(table: pd.DataFrame, aggregates: Sequence[str] = ()) -> pd.DataFrame:
    """Rows sorted by method then target in the report's orders, ``aggregates`` (pseudo
    targets such as ``all``) after each method's real targets."""
    methods = ordered(table["method"], METHOD_ORDER)
    targets = ordered(set(table["target"]) - set(aggregates), TARGET_ORDER) + list(aggregates)
    table["method"] = pd.Categorical(table["method"], methods, ordered=True)
    table["target"] = pd.Categorical(table["target"], targets, ordered=True)
    table = table.sort_values(["method", "target"]).reset_index(drop=True)
    return table.astype({"method": str, "target": str})


SOURCE_STAGE_COLUMNS = ("method", "source_env", "best_seed", "best_success", "seeds", "replicate")


def source_stage_table(transfer: Sequence[Run], sources: Sequence[Run]) -> pd.DataFrame:
    """Per method and replicate: the source seed that was transferred and its M1 success, and
    every source seed of the replicate found.

    The transferred seed comes from the transfer summaries (``source_seed``,
    ``source_success``; the replicate's seeds from ``source_seeds``); without transfer runs
    it is the best source run found, and all seeds found count as one replicate.
    """
    rows = []
    for method in ordered({r.method for r in [*transfer, *sources]}, METHOD_ORDER):
        mine = sorted((r for r in sources if r.method == method), key=lambda r: str(r.seed))
        linked = [r for r in transfer if r.method == method and r.summary.get("source_run")]
        if not linked and mine:
            best = max(mine, key=stage_success)
            seeds = ", ".join(f"{r.seed}: {stage_success(r):.3f}" for r in mine)
            rows.append([method, best.env, best.seed, stage_success(best), seeds, 0])
        for replicate in sorted({r.replicate for r in linked}):
            chosen = [r for r in linked if r.replicate == replicate]
            picked = {
                (r.summary.get("source_seed"), r.summary.get("source_success")) for r in chosen
            }
            choices = sorted(picked, key=str)
            if len(choices) > 1:
                note(f"{method} replicate {replicate}: transfers loaded source seeds {choices}")
            best_seed, best_success = choices[0]
            env = chosen[0].summary.get("source_env") or (mine[0].env if mine else "")
            listed = chosen[0].summary.get("source_seeds")
            members = [r for r in mine if listed is None or r.seed in listed]
            seeds = ", ".join(f"{r.seed}: {stage_success(r):.3f}" for r in members)
            rows.append([method, env, best_seed, best_success, seeds, replicate])
    return pd.DataFrame(rows, columns=list(SOURCE_STAGE_COLUMNS))


#: The metrics of the probability-of-improvement table: (column, higher is better). Frames to
#: 0.9 enter as ``reach`` (``reach_score``), on the targets where a run of either method
#: reached 0.9: where neither did, P is 0.5 by construction and would only dilute the mean.
IMPROVEMENT_METRICS = (
    ("auc", "auc"),
    ("frames_to_threshold", "reach"),
    ("final_success", "final_success"),
)
IMPROVEMENT_COLUMNS = (
    "method",
    "baseline",
    "metric",
    "target",
    "n_targets",
    "n_replicates",
    "n_replicates_baseline",
    "n_seeds",
    "n_seeds_baseline",
    "prob_improvement",
    "ci_low",
    "ci_high",
)


def informative_targets(scores: pd.DataFrame, methods: Sequence[str], metric: str) -> list[str]:
    """The targets a comparison of ``methods`` on ``metric`` can tell apart: all of them, but
    for frames to 0.9 only those where some run of the methods reached 0.9."""
    mine = scores[scores["method"].isin(list(methods))]
    if metric != "frames_to_threshold":
        return sorted(set(mine["target"]))
    reached = mine[np.isfinite(mine["frames_to_threshold"].to_numpy(float))]
    return sorted(set(reached["target"]))


def improvement_rows(
    scores: pd.DataFrame,
    method: str,
    baseline: str,
    n_resamples: int = N_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> list[dict]:
    """P(``method`` > ``baseline``) on each metric: per target, over all targets (``all``)
    and over the hard ones (``hard``), each with its hierarchical-bootstrap CI."""
    rows = []
    counts = with_replicates(scores).groupby(["method", "target"])
    n_rep, n_runs = counts["replicate"].nunique(), counts.size()
    for metric, column in IMPROVEMENT_METRICS:
        targets = informative_targets(scores, (method, baseline), metric)
        x, y = (design(with_replicates(scores), m, column, targets) for m in (method, baseline))
        groups = {AGGREGATE_TARGET: None, HARD_AGGREGATE: HARD_TARGETS}
        per_target, _ = improvement_with_ci(x, y, None, n_resamples, seed)
        for target, (p, low, high) in per_target.items():
            rows.append(
                {
                    "method": method,
                    "baseline": baseline,
                    "metric": metric,
                    "target": target,
                    "n_targets": 1,
                    "n_replicates": n_rep[(method, target)],
                    "n_replicates_baseline": n_rep[(baseline, target)],
                    "n_seeds": n_runs[(method, target)],
                    "n_seeds_baseline": n_runs[(baseline, target)],
                    "prob_improvement": p,
                    "ci_low": low,
                    "ci_high": high,
                }
            )
        for label, within in groups.items():
            chosen = [t for t in per_target if within is None or t in within]
            if not chosen or (label == HARD_AGGREGATE and len(chosen) == len(per_target)):
                continue
            _, (p, low, high) = improvement_with_ci(x, y, chosen, n_resamples, seed)
            rows.append(
                {
                    "method": method,
                    "baseline": baseline,
                    "metric": metric,
                    "target": label,
                    "n_targets": len(chosen),
                    "n_replicates": max(n_rep[(method, t)] for t in chosen),
                    "n_replicates_baseline": max(n_rep[(baseline, t)] for t in chosen),
                    "n_seeds": sum(n_runs[(method, t)] for t in chosen),
                    "n_seeds_baseline": sum(n_runs[(baseline, t)] for t in chosen),
                    "prob_improvement": p,
                    "ci_low": low,
                    "ci_high": high,
                }
            )
    return rows


def improvement_table(
    scores: pd.DataFrame, n_resamples: int = N_RESAMPLES, seed: int = BOOTSTRAP_SEED
) -> pd.DataFrame:
    """P(X > Y) for every ordered pair of methods (``improvement_rows``), X and Y in the
    report's method order. The reverse pair is computed, not mirrored: its CI is the mirror
    image only up to the percentile interval's rounding."""
    methods = ordered(set(scores["method"]), METHOD_ORDER)
    rows = [
        row
        for method in methods
        for baseline in methods
        if baseline != method
        for row in improvement_rows(scores, method, baseline, n_resamples, seed)
    ]
    return pd.DataFrame(rows, columns=list(IMPROVEMENT_COLUMNS))


#: The policy entropy a transfer run logged at its first PPO update (``ppo/entropy``): how
#: deterministic the transferred policy is on the target before the target shaped it.
ENTROPY_KEY = "ppo/entropy"
TRAIN_SUCCESS = "train/success"
#: Training episodes' length (``TRAIN_LENGTH``): on the lava targets an unsuccessful episode
#: shorter than the horizon ended in lava, so a short mean at low success means early deaths.
#: Frames over which the transfer's early training success is averaged.
EARLY_FRAMES = 50_000


def start_value(run: Run, column: str, until_frames: float | None = None) -> float:
    """``column``'s first logged value, or its mean over rows up to ``until_frames``."""
    frames, values = curve(run.metrics, column)
    if not values.size:
        return math.nan
    if until_frames is None:
        return float(values[0])
    early = values[frames <= until_frames]
    return float(early.mean()) if early.size else math.nan


#: The transfer-start panel: (column in the table, metric, frames averaged or None = first).
START_METRICS = (
    ("entropy", ENTROPY_KEY, None),
    ("zero_shot_success", EVAL_SUCCESS, None),
    ("early_train_success", TRAIN_SUCCESS, EARLY_FRAMES),
    ("early_train_length", TRAIN_LENGTH, EARLY_FRAMES),
)


def start_table(
    transfer: Iterable[Run], column: str, until_frames: float | None = None, name: str = ""
) -> pd.DataFrame:
    """Per (method, target): mean, min and max over seeds of how a transfer run starts; an
    exported run (its metrics are its evaluations) has it as ``start[name]`` in its summary."""
    rows = []
    for run in transfer:
        value = start_value(run, column, until_frames)
        recorded = (run.summary.get("start") or {}).get(name)
        if math.isnan(value) and recorded is not None:
            value = float(recorded)
        if not math.isnan(value):
            rows.append({"method": run.method, "target": run.env, "value": value})
    frame = pd.DataFrame(rows, columns=["method", "target", "value"])
    table = frame.groupby(["method", "target"])["value"].agg(["mean", "min", "max", "count"])
    return in_fixed_order(table.reset_index())


def start_tables(transfer: Sequence[Run]) -> dict[str, pd.DataFrame]:
    """The transfer-start panel: the cheap tests of why a source transfers worse."""
    return {name: start_table(transfer, col, until, name) for name, col, until in START_METRICS}


def start_record(run: Run) -> dict[str, float | None]:
    """The run's ``START_METRICS`` (None: not logged), for its exported summary."""
    values = {name: start_value(run, col, until) for name, col, until in START_METRICS}
    return {name: None if math.isnan(v) else v for name, v in values.items()}
