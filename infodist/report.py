"""Figures and tables of a finished experiment: ``python -m infodist.report DIR [--out OUTDIR]``.

``DIR`` is one run dir or a Hydra multirun dir (any depth). Runs are found by their
``summary.json``; source runs also through the ``source_run`` paths of transfer runs and
the curriculum's ``sources.json`` lists (they live in the shared stage cache).
``OUTDIR`` (default ``DIR/report``) receives:

* ``transfer.png`` (paper Fig. 4): greedy success vs transfer frames, a panel per target,
  mean line and min-max envelope over transfer seeds per method;
* ``visitation.png`` (Fig. 5a): off-path visits of a room-1 square during source training;
* ``feature_rank.png`` (Fig. 5b): effective (and stable) rank of the value net's
  penultimate layer during source training;
* ``reward_quality.png``: how informative InfODist's learned reward is during source training
  (sign agreement, Spearman, argmax-optimal against exact distances, uniform and on the
  student's own path; ``infodist.analysis.reward_quality``);
* with ``--gifs N``, ``gifs/<method>-<target>.gif``: N greedy episodes of the best transferred
  seed of each (method, target) (``infodist.visualize``);
* ``results.csv`` / ``results.md``: final success and normalised AUC per (method, target),
  and per method the IQM over all (target, seed) scores with a stratified-bootstrap 95% CI.

Only numpy, pandas and matplotlib (Agg): it runs anywhere the results were copied to.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from infodist.errors import InfodistError  # noqa: E402
from infodist.run_files import (  # noqa: E402
    CHECKPOINT_NAME,
    ERANK,
    EVAL_SUCCESS,
    METRICS_NAME,
    OFFPATH_VISITS,
    SOURCES_NAME,
    SRANK,
    SUMMARY_NAME,
)
from infodist.scores import (  # noqa: E402
    BOOTSTRAP_SEED,
    CI_LEVEL,
    N_RESAMPLES,
    auc,
    iqm,
    stratified_bootstrap_ci,
)

REPORT_DIRNAME = "report"

#: Fixed legend/colour order (colours C0, C1, ... of matplotlib's default cycle).
METHOD_ORDER = (
    "infodist",
    "infodist_control",
    "explore",
    "distill",
    "sparse",
    "capacity",
    "random",
    "dense",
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
SOURCE_ENV = "multiroom_n2"
SOURCE_STAGES = ("source", "single")

SUCCESS, VISITS, ERANK, SRANK = EVAL_SUCCESS, OFFPATH_VISITS, ERANK, SRANK
REWARD_QUALITY = (
    ("analysis/reward_sign_agreement", "sign agreement"),
    ("analysis/reward_spearman", "Spearman with -d"),
    ("analysis/reward_argmax_optimal", "argmax optimal"),
    ("analysis/reward_visited_sign_agreement", "sign agreement (visited)"),
)

AGGREGATE_TARGET = "all"

OUTPUT_NAMES = (
    "transfer.png",
    "visitation.png",
    "feature_rank.png",
    "reward_quality.png",
    "results.csv",
    "results.md",
)
CSV_COLUMNS = (
    "method",
    "target",
    "n_targets",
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
)


class NoRunsError(InfodistError):
    """DIR holds no readable run (no ``summary.json``)."""


def note(message: str) -> None:
    print(f"[report] {message}")


# -- loading ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Run:
    """One run dir: its ``summary.json`` and its ``metrics.csv`` (empty frame if missing)."""

    path: Path
    summary: dict
    metrics: pd.DataFrame

    @property
    def method(self) -> str:
        return str(self.summary.get("method", "unknown"))

    @property
    def env(self) -> str:
        return str(self.summary.get("env", "unknown"))

    @property
    def seed(self) -> int | str:
        return self.summary.get("seed", "?")

    @property
    def stage(self) -> str:
        # Summaries written before stages existed are plain one-stage runs.
        return str(self.summary.get("stage", "single"))


def find_files(root: Path, name: str) -> list[Path]:
    """Every file ``name`` under ``root``, skipping earlier reports' ``report/`` dirs."""
    found = []
    for path in sorted(root.glob(f"**/{name}")):
        if REPORT_DIRNAME not in path.relative_to(root).parts[:-1]:
            found.append(path)
    return found


def find_summaries(root: Path) -> list[Path]:
    return find_files(root, SUMMARY_NAME)


def read_metrics(path: Path) -> pd.DataFrame:
    """``metrics.csv`` as numbers (empty cells, e.g. rows without an evaluation, are NaN)."""
    if not path.exists():
        note(f"no {METRICS_NAME} in {path.parent}")
        return pd.DataFrame()
    try:
        frame = pd.read_csv(path)
    except (pd.errors.EmptyDataError, pd.errors.ParserError) as err:
        note(f"unreadable {path}: {err}")
        return pd.DataFrame()
    return frame.apply(pd.to_numeric, errors="coerce")


def load_run(run_dir: Path) -> Run | None:
    """The run in ``run_dir``, or ``None`` (with a note) if its summary is missing or broken."""
    try:
        summary = json.loads((run_dir / SUMMARY_NAME).read_text())
    except (OSError, json.JSONDecodeError) as err:
        note(f"skipping {run_dir}: cannot read {SUMMARY_NAME} ({err})")
        return None
    if not isinstance(summary, dict):
        note(f"skipping {run_dir}: {SUMMARY_NAME} is not an object")
        return None
    return Run(run_dir.resolve(), summary, read_metrics(run_dir / METRICS_NAME))


def load_runs(dirs: Iterable[Path]) -> list[Run]:
    """The readable runs among ``dirs``, once per resolved path."""
    runs: dict[Path, Run] = {}
    for run_dir in dirs:
        if run_dir.resolve() in runs:
            continue
        if not (run_dir / SUMMARY_NAME).exists():
            note(f"source run {run_dir} not found (cache moved or deleted?)")
            continue
        run = load_run(run_dir)
        if run is not None:
            runs[run.path] = run
    return list(runs.values())


def linked_source_dirs(transfer: Iterable[Run]) -> list[Path]:
    """The source runs whose weights transfer runs loaded (``source_run``; null for random)."""
    return sorted({Path(r.summary["source_run"]) for r in transfer if r.summary.get("source_run")})


def listed_source_dirs(root: Path) -> list[Path]:
    """Every source seed named in the curriculum's ``sources.json`` files under ``root``.

    ``source_run`` names only the best seed; these lists (``{"all": [{"run_dir": ...}]}``,
    optional) give Figure 5 the other seeds too, and cover ``stage=source`` jobs, which
    write no ``summary.json`` of their own.
    """
    dirs = set()
    for path in find_files(root, SOURCES_NAME):
        try:
            listed = json.loads(path.read_text()).get("all", [])
            dirs |= {Path(entry["run_dir"]) for entry in listed if entry.get("run_dir")}
        except (OSError, json.JSONDecodeError, AttributeError, TypeError) as err:
            note(f"ignoring unreadable {path} ({err})")
    return sorted(dirs)


def collect_runs(root: Path) -> list[Run]:
    """Runs under ``root`` plus the source runs they point to (outside it, in the cache)."""
    if not root.is_dir():
        return []
    found = load_runs(path.parent for path in find_summaries(root))
    transfer = [r for r in found if r.stage == "transfer"]
    linked = load_runs([*linked_source_dirs(transfer), *listed_source_dirs(root)])
    seen = {r.path for r in found}
    return found + [r for r in linked if r.path not in seen]


def split_runs(runs: Sequence[Run]) -> tuple[list[Run], list[Run]]:
    """(transfer runs, source-stage runs).

    Single runs count as source runs only on a source env (M1), as in Figure 5.
    """
    transfer = [r for r in runs if r.stage == "transfer"]
    source_envs = {SOURCE_ENV} | {
        str(r.summary["source_env"]) for r in transfer if r.summary.get("source_env")
    }
    sources = []
    for run in runs:
        if run.stage == "source" or (run.stage == "single" and run.env in source_envs):
            sources.append(run)
        elif run.stage != "transfer":
            note(f"ignoring {run.stage} run on {run.env}: {run.path}")
    return transfer, sources


# -- scores -------------------------------------------------------------------------------
def curve(metrics: pd.DataFrame, column: str) -> tuple[np.ndarray, np.ndarray]:
    """(frames, values) of the rows where ``column`` was logged, sorted by frames."""
    if column not in metrics or "frames" not in metrics:
        return np.empty(0), np.empty(0)
    rows = metrics[["frames", column]].dropna().sort_values("frames")
    return rows["frames"].to_numpy(float), rows[column].to_numpy(float)


def final_success(run: Run) -> float:
    """Last logged greedy evaluation; the summary's ``final_success`` if none was logged."""
    _, success = curve(run.metrics, SUCCESS)
    if success.size:
        return float(success[-1])
    value = run.summary.get("final_success")
    return float(value) if value is not None else math.nan


def stage_success(run: Run) -> float:
    """A source run's success as its pipeline ranked it: summary ``final_success`` first.

    (The end-of-stage evaluation uses more episodes than the periodic ``eval/success``.)
    """
    value = run.summary.get("final_success")
    return float(value) if value is not None else final_success(run)


def transfer_scores(transfer: Iterable[Run]) -> pd.DataFrame:
    """One row per transfer run: method, target, seed, final success, AUC."""
    rows = []
    for run in transfer:
        frames, success = curve(run.metrics, SUCCESS)
        rows.append(
            {
                "method": run.method,
                "target": run.env,
                "seed": run.seed,
                "final_success": final_success(run),
                "auc": auc(frames, success),
                "path": str(run.path),
            }
        )
    scores = pd.DataFrame(
        rows, columns=["method", "target", "seed", "final_success", "auc", "path"]
    )
    dupes = scores[scores.duplicated(["method", "target", "seed"], keep=False)]
    for (method, target, seed), group in dupes.groupby(["method", "target", "seed"]):
        note(f"{len(group)} runs of {method} on {target} seed {seed}; all are counted")
    return scores


def ordered(names: Iterable[str], order: Sequence[str]) -> list[str]:
    """``names`` in ``order`` first, then the rest alphabetically."""
    names = set(names)
    return [n for n in order if n in names] + sorted(names - set(order))


def summarise(values: pd.Series) -> dict[str, float]:
    v = values.dropna()
    if v.empty:
        return {"mean": math.nan, "min": math.nan, "max": math.nan}
    return {"mean": float(v.mean()), "min": float(v.min()), "max": float(v.max())}


def per_target_rows(scores: pd.DataFrame) -> list[dict]:
    """Mean, min, max over seeds of final success and AUC per (method, target)."""
    rows = []
    for (method, target), group in scores.groupby(["method", "target"]):
        row = {"method": method, "target": target, "n_targets": 1, "n_seeds": len(group)}
        for metric in ("final_success", "auc"):
            row.update({f"{metric}_{k}": v for k, v in summarise(group[metric]).items()})
        rows.append(row)
    return rows


def aggregate_rows(
    scores: pd.DataFrame, n_resamples: int = N_RESAMPLES, seed: int = BOOTSTRAP_SEED
) -> list[dict]:
    """Per method over all (target, seed) scores: IQM with a stratified-bootstrap CI."""
    rows = []
    for method, group in scores.groupby("method"):
        row = {
            "method": method,
            "target": AGGREGATE_TARGET,
            "n_targets": group["target"].nunique(),
            "n_seeds": len(group),
        }
        for metric in ("final_success", "auc"):
            row.update({f"{metric}_{k}": v for k, v in summarise(group[metric]).items()})
            by_target = {t: g[metric].dropna().to_numpy() for t, g in group.groupby("target")}
            row[f"{metric}_iqm"] = iqm(group[metric].dropna().to_numpy())
            low, high = stratified_bootstrap_ci(by_target, n_resamples=n_resamples, seed=seed)
            row[f"{metric}_iqm_ci_low"], row[f"{metric}_iqm_ci_high"] = low, high
        rows.append(row)
    return rows


def results_table(
    scores: pd.DataFrame, n_resamples: int = N_RESAMPLES, seed: int = BOOTSTRAP_SEED
) -> pd.DataFrame:
    """Per-(method, target) rows then each method's aggregate row, in the fixed orders."""
    table = pd.DataFrame(
        per_target_rows(scores) + aggregate_rows(scores, n_resamples, seed), columns=CSV_COLUMNS
    )
    methods = ordered(table["method"], METHOD_ORDER)
    targets = ordered(set(table["target"]) - {AGGREGATE_TARGET}, TARGET_ORDER) + [AGGREGATE_TARGET]
    table["method"] = pd.Categorical(table["method"], methods, ordered=True)
    table["target"] = pd.Categorical(table["target"], targets, ordered=True)
    table = table.sort_values(["method", "target"]).reset_index(drop=True)
    return table.astype({"method": str, "target": str})


def source_stage_table(transfer: Sequence[Run], sources: Sequence[Run]) -> pd.DataFrame:
    """Per method: the source seed that was transferred and its M1 success, plus all seeds.

    The transferred seed comes from the transfer summaries (``source_seed``,
    ``source_success``); without transfer runs it is the best source run found.
    """
    rows = []
    for method in ordered({r.method for r in [*transfer, *sources]}, METHOD_ORDER):
        mine = sorted((r for r in sources if r.method == method), key=lambda r: str(r.seed))
        linked = [r for r in transfer if r.method == method and r.summary.get("source_run")]
        if linked:
            picked = {
                (r.summary.get("source_seed"), r.summary.get("source_success")) for r in linked
            }
            choices = sorted(picked, key=str)
            if len(choices) > 1:
                note(f"{method}: transfer runs loaded different source seeds {choices}")
            best_seed, best_success = choices[0]
            env = linked[0].summary.get("source_env") or (mine[0].env if mine else "")
        elif mine:
            best = max(mine, key=stage_success)
            best_seed, best_success, env = best.seed, stage_success(best), best.env
        else:
            continue  # e.g. random: trained from scratch, no source stage
        rows.append(
            {
                "method": method,
                "source_env": env,
                "best_seed": best_seed,
                "best_success": best_success,
                "seeds": ", ".join(f"{r.seed}: {stage_success(r):.3f}" for r in mine),
            }
        )
    return pd.DataFrame(
        rows, columns=["method", "source_env", "best_seed", "best_success", "seeds"]
    )


# -- figures ------------------------------------------------------------------------------
def method_colours(methods: Iterable[str]) -> dict[str, str]:
    """Fixed colour per method: its position in METHOD_ORDER, unknown methods after."""
    extra = sorted(set(methods) - set(METHOD_ORDER))
    names = [*METHOD_ORDER, *extra]
    return {name: f"C{i % 10}" for i, name in enumerate(names)}


def envelope(
    curves: Sequence[tuple[np.ndarray, np.ndarray]],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(x, mean, min, max) across curves on the union of their x values.

    Each curve is linearly interpolated inside its own x range only, so seeds evaluated at
    different frames still combine and nothing is extrapolated past a run's end.
    """
    curves = [(x, y) for x, y in curves if x.size]
    if not curves:
        empty = np.empty(0)
        return empty, empty, empty, empty
    grid = np.unique(np.concatenate([x for x, _ in curves]))
    stack = np.full((len(curves), grid.size), np.nan)
    for i, (x, y) in enumerate(curves):
        inside = (grid >= x[0]) & (grid <= x[-1])
        stack[i, inside] = np.interp(grid[inside], x, y)
    return grid, np.nanmean(stack, 0), np.nanmin(stack, 0), np.nanmax(stack, 0)


def plot_envelopes(ax, runs: Sequence[Run], column: str, colours: Mapping[str, str]) -> bool:
    """Mean line and min-max band of ``column`` per method on ``ax``; False if nothing drawn."""
    drawn = False
    for method in ordered({r.method for r in runs}, METHOD_ORDER):
        curves = [curve(r.metrics, column) for r in runs if r.method == method]
        x, mean, low, high = envelope(curves)
        if not x.size:
            continue
        n = sum(1 for c in curves if c[0].size)
        colour = colours[method]
        ax.plot(x, mean, color=colour, label=f"{method} (n={n})", lw=1.6)
        ax.fill_between(x, low, high, color=colour, alpha=0.2, lw=0)
        drawn = True
    return drawn


def grid_axes(n: int, ncols: int = 3, size: tuple[float, float] = (4.2, 3.2)):
    ncols = min(ncols, n)
    nrows = math.ceil(n / ncols)
    fig, axes = plt.subplots(
        nrows, ncols, figsize=(size[0] * ncols, size[1] * nrows), squeeze=False
    )
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    return fig, list(axes.flat[:n])


def save_figure(fig, axes: Sequence, path: Path) -> None:
    """One legend (the union of all panels' methods) under the panels, then save and close."""
    handles: dict[str, object] = {}
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(label.split(" (n=")[0], handle)
    labels = ordered(handles, METHOD_ORDER)
    # A narrow (one-panel) figure wraps the legend onto more rows instead of clipping it.
    columns = max(1, min(len(labels), 7, int(fig.get_figwidth() // 1.5)))
    rows = -(-len(labels) // columns)
    fig.legend(
        [handles[k] for k in labels],
        labels,
        loc="lower center",
        ncol=columns,
        frameon=False,
    )
    fig.tight_layout(rect=(0, 0.06 * rows + 0.02, 1, 1))
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_transfer(transfer: Sequence[Run], path: Path) -> None:
    """Figure 4: greedy success vs transfer frames, one panel per target env."""
    targets = ordered({r.env for r in transfer}, TARGET_ORDER)
    colours = method_colours(r.method for r in transfer)
    fig, axes = grid_axes(len(targets))
    for ax, target in zip(axes, targets, strict=True):
        runs = [r for r in transfer if r.env == target]
        if not plot_envelopes(ax, runs, SUCCESS, colours):
            ax.text(0.5, 0.5, "no evaluations logged", ha="center", transform=ax.transAxes)
        ax.set_title(target)
        ax.set_xlabel("transfer frames")
        ax.set_ylabel("greedy success")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    save_figure(fig, axes, path)


def plot_source_metric(
    sources: Sequence[Run], panels: Sequence[tuple[str, str]], path: Path, title: str
) -> bool:
    """Figure 5 panels: each ``(column, y label)`` vs source frames; False if no data at all."""
    panels = [
        (col, label) for col, label in panels if any(curve(r.metrics, col)[0].size for r in sources)
    ]
    if not panels:
        return False
    colours = method_colours(r.method for r in sources)
    fig, axes = grid_axes(len(panels), size=(5.0, 3.6))
    for ax, (column, label) in zip(axes, panels, strict=True):
        plot_envelopes(ax, sources, column, colours)
        ax.set_title(f"{title}: {column}")
        ax.set_xlabel("source frames")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    save_figure(fig, axes, path)
    return True


# -- writing ------------------------------------------------------------------------------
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
    header = ["method", "source env", "best seed", "its M1 success", "seeds found: success"]
    lines += markdown_table(header, stages.itertuples(index=False))
    lines += [
        "Best seed: the source seed the transfer runs loaded (`source_seed`, `source_success`);"
        " without transfer runs, the source run found with the highest `final_success`.",
        "",
    ]
    return lines


def transfer_markdown(table: pd.DataFrame) -> list[str]:
    """Per-target tables (``mean [min, max]``, n seeds) and the per-method IQM table."""
    per_target = table[table["target"] != AGGREGATE_TARGET]
    targets = list(dict.fromkeys(per_target["target"]))
    methods = list(dict.fromkeys(table["method"]))
    lines = []
    for metric, name in (("final_success", "Final greedy success"), ("auc", "Normalised AUC")):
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
    level = int(round(100 * CI_LEVEL))
    lines += [f"## Aggregate over targets: IQM [{level}% stratified-bootstrap CI]", ""]
    agg = table[table["target"] == AGGREGATE_TARGET]
    rows = [
        [
            r["method"],
            r["n_targets"],
            r["n_seeds"],
            f"{fmt(r['final_success_iqm'])} [{fmt(r['final_success_iqm_ci_low'])}, "
            f"{fmt(r['final_success_iqm_ci_high'])}]",
            f"{fmt(r['auc_iqm'])} [{fmt(r['auc_iqm_ci_low'])}, {fmt(r['auc_iqm_ci_high'])}]",
        ]
        for _, r in agg.iterrows()
    ]
    lines += markdown_table(["method", "targets", "scores", "final success IQM", "AUC IQM"], rows)
    return lines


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
            "Final success: last logged `eval/success` of a transfer run (summary "
            "`final_success` if none). AUC: trapezoid of `eval/success` over transfer frames "
            "divided by the evaluated frame span (in [0, 1]). IQM: mean of the middle 50% of "
            f"all (target, seed) scores; CI: {n_resamples} stratified-bootstrap resamples of "
            f"seeds within each target, percentile interval, RNG seed {seed}.",
            "",
        ]
    path.write_text("\n".join(lines))


def remove_stale(out: Path, written: Iterable[str]) -> None:
    """Drop outputs of an earlier report that this one did not rewrite."""
    for name in set(OUTPUT_NAMES) - set(written):
        (out / name).unlink(missing_ok=True)


def make_report(
    root: Path, out: Path, n_resamples: int = N_RESAMPLES, seed: int = BOOTSTRAP_SEED
) -> list[Path]:
    """Write every output the runs under ``root`` allow into ``out``; returns their paths."""
    runs = collect_runs(root)
    if not runs:
        raise NoRunsError(f"no runs ({SUMMARY_NAME}) found under {root}")
    transfer, sources = split_runs(runs)
    out.mkdir(parents=True, exist_ok=True)
    written: list[str] = []
    table = None
    if transfer:
        plot_transfer(transfer, out / "transfer.png")
        table = results_table(transfer_scores(transfer), n_resamples, seed)
        table.to_csv(out / "results.csv", index=False, float_format="%.6g")
        written += ["transfer.png", "results.csv"]
    else:
        note("no transfer runs: skipping transfer.png and results.csv")
    if not sources:
        note("no source runs: skipping visitation.png and feature_rank.png")
    else:
        figures = (
            ("visitation.png", [(VISITS, "off-path visits (running)")], "Fig. 5a"),
            ("feature_rank.png", [(ERANK, "effective rank"), (SRANK, "stable rank")], "Fig. 5b"),
            ("reward_quality.png", list(REWARD_QUALITY), "learned reward"),
        )
        for name, panels, title in figures:
            if plot_source_metric(sources, panels, out / name, title):
                written.append(name)
            else:
                columns = ", ".join(col for col, _ in panels)
                note(f"no source run logged {columns}: skipping {name}")
    write_markdown(
        out / "results.md", root, table, source_stage_table(transfer, sources), n_resamples, seed
    )
    written.append("results.md")
    remove_stale(out, written)
    return [out / name for name in OUTPUT_NAMES if name in written]


GIF_DIRNAME = "gifs"


def episode_gifs(runs: Sequence[Run], out: Path, episodes: int) -> list[Path]:
    """One GIF per (method, target): the best transfer seed's policy (highest final success,
    then fewest frames to the threshold) on the target's evaluation layouts of seed 0."""
    from infodist.visualize import write_gif

    def rank(run: Run) -> tuple[float, float]:
        frames = run.summary.get("frames_to_threshold")
        return final_success(run), -(math.inf if frames is None else frames)

    transfer, _ = split_runs(runs)
    best: dict[tuple[str, str], Run] = {}
    for run in transfer:
        key = (run.method, run.env)
        if key not in best or rank(run) > rank(best[key]):
            best[key] = run
    written = []
    for (method, env), run in sorted(best.items()):
        checkpoint = run.path / CHECKPOINT_NAME
        if not checkpoint.exists():
            note(f"{method} on {env}: seed {run.seed} has no checkpoint.pt, skipping its GIF")
            continue
        path = out / f"{method}-{env}.gif"
        write_gif(str(checkpoint), path, env, episodes, seed=0)
        written.append(path)
    return written


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m infodist.report", description=__doc__.split("\n")[0]
    )
    parser.add_argument("dir", type=Path, help="a run dir or a Hydra multirun dir")
    parser.add_argument("--out", type=Path, default=None, help="output dir (default DIR/report)")
    parser.add_argument("--resamples", type=int, default=N_RESAMPLES, help="bootstrap resamples")
    parser.add_argument("--seed", type=int, default=BOOTSTRAP_SEED, help="bootstrap RNG seed")
    parser.add_argument(
        "--gifs",
        type=int,
        default=0,
        metavar="EPISODES",
        help="also write gifs/<method>-<target>.gif: EPISODES greedy episodes of each "
        "(method, target)'s best transferred seed (default 0: none)",
    )
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    root = args.dir.expanduser()
    out = args.out if args.out is not None else root / REPORT_DIRNAME
    try:
        written = make_report(root, out, args.resamples, args.seed)
        if args.gifs:
            written += episode_gifs(collect_runs(root), out / GIF_DIRNAME, args.gifs)
    except NoRunsError as err:
        print(f"infodist.report: {err}", file=sys.stderr)
        return 2
    for path in written:
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
