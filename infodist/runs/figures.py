"""The report's figures: transfer curves with min-max envelopes or bootstrap CI bands,
source-stage analyses, and per target the method x method probability of improvement."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from infodist.runs.files import (
    EVAL_SUCCESS,
    OFFPATH_VISITS,
)
from infodist.runs.read import Run
from infodist.runs.scores import BOOTSTRAP_SEED, CI_LEVEL, N_RESAMPLES, percentile_interval
from infodist.runs.tables import (  # noqa: E402
    AGGREGATE_TARGET,
    HARD_AGGREGATE,
    METHOD_ORDER,
    TARGET_ORDER,
    curve,
    ordered,
    success_curve,
)

SUCCESS, VISITS = EVAL_SUCCESS, OFFPATH_VISITS
REWARD_QUALITY = (
    ("analysis/reward_sign_agreement", "sign agreement"),
    ("analysis/reward_spearman", "Spearman with -d"),
    ("analysis/reward_argmax_optimal", "argmax optimal"),
    ("analysis/reward_visited_sign_agreement", "sign agreement (visited)"),
)

#: JSRL's roll-in during source training (``infodist.methods.jsrl``): if most successes are the
#: guide's alone, the learner's M1 success says little about its own policy.
JSRL_GUIDE = (
    ("jsrl/guide_frac", "share of frames the guide acted"),
    ("jsrl/guide_only_success_frac", "share of successes the guide's alone"),
    ("jsrl/horizon", "mean roll-in horizon h"),
)


def method_colours(methods: Iterable[str]) -> dict[str, str]:
    """Fixed colour per method: its position in METHOD_ORDER, unknown methods after."""
    extra = sorted(set(methods) - set(METHOD_ORDER))
    names = [*METHOD_ORDER, *extra]
    return {name: f"C{i % 10}" for i, name in enumerate(names)}


def stacked_curves(
    curves: Sequence[tuple[np.ndarray, np.ndarray]],
) -> tuple[np.ndarray, np.ndarray]:
    """(x, [n_curves, x.size]) on the union of the curves' x values, NaN outside a curve.

    Each curve is linearly interpolated inside its own x range only, so seeds evaluated at
    different frames still combine and nothing is extrapolated past a run's end.
    """
    curves = [(x, y) for x, y in curves if x.size]
    if not curves:
        return np.empty(0), np.empty((0, 0))
    grid = np.unique(np.concatenate([x for x, _ in curves]))
    stack = np.full((len(curves), grid.size), np.nan)
    for i, (x, y) in enumerate(curves):
        inside = (grid >= x[0]) & (grid <= x[-1])
        stack[i, inside] = np.interp(grid[inside], x, y)
    return grid, stack


def envelope(
    curves: Sequence[tuple[np.ndarray, np.ndarray]],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(x, mean, min, max) across curves on the union of their x values (``stacked_curves``)."""
    grid, stack = stacked_curves(curves)
    if not grid.size:
        return grid, grid, grid, grid
    return grid, np.nanmean(stack, 0), np.nanmin(stack, 0), np.nanmax(stack, 0)


def mean_ci(
    curves: Sequence[tuple[np.ndarray, np.ndarray]],
    n_resamples: int = N_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
    level: float = CI_LEVEL,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(x, mean, low, high): the mean curve and a percentile-bootstrap CI of it at each x,
    resampling the curves (seeds) present there."""
    grid, stack = stacked_curves(curves)
    if not grid.size:
        return grid, grid, grid, grid
    rng = np.random.default_rng(seed)
    low, high = np.empty(grid.size), np.empty(grid.size)
    for j in range(grid.size):
        values = stack[:, j][~np.isnan(stack[:, j])]
        means = values[rng.integers(0, values.size, (n_resamples, values.size))].mean(1)
        low[j], high[j] = percentile_interval(means, level)
    return grid, np.nanmean(stack, 0), low, high


#: How a figure shows the spread over seeds: the paper's min-max envelope, or a bootstrap CI.
BANDS = {"minmax": envelope, "ci": mean_ci}


def plot_envelopes(
    ax, runs: Sequence[Run], column: str, colours: Mapping[str, str], band: str = "minmax"
) -> bool:
    """Mean line and a band (``BANDS``) of ``column`` per method on ``ax``; False if nothing
    drawn."""
    drawn = False
    for method in ordered({r.method for r in runs}, METHOD_ORDER):
        read = success_curve if column == SUCCESS else lambda r: curve(r.metrics, column)
        curves = [read(r) for r in runs if r.method == method]
        x, mean, low, high = BANDS[band](curves)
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


def plot_transfer(transfer: Sequence[Run], path: Path, band: str = "minmax") -> None:
    """Figure 4: greedy success vs transfer frames, one panel per target env; the band is
    the min-max over seeds (the paper's) or the mean's 95% bootstrap CI (``band="ci"``)."""
    targets = ordered({r.env for r in transfer}, TARGET_ORDER)
    colours = method_colours(r.method for r in transfer)
    fig, axes = grid_axes(len(targets))
    for ax, target in zip(axes, targets, strict=True):
        runs = [r for r in transfer if r.env == target]
        if not plot_envelopes(ax, runs, SUCCESS, colours, band):
            ax.text(0.5, 0.5, "no evaluations logged", ha="center", transform=ax.transAxes)
        ax.set_title(target if band == "minmax" else f"{target} (mean, 95% CI)")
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


def plot_improvement(improvement: pd.DataFrame, path: Path, metric: str = "auc") -> bool:
    """A heat map per target (and per aggregate) of P(row method > column method) on
    ``metric`` between replicates, the value in each cell; False if there is nothing to draw.
    Red above 0.5 (the row method better), blue below."""
    rows = improvement[improvement["metric"] == metric]
    if rows.empty:
        return False
    aggregates = [a for a in (HARD_AGGREGATE, AGGREGATE_TARGET) if a in set(rows["target"])]
    targets = ordered(set(rows["target"]) - set(aggregates), TARGET_ORDER) + aggregates
    methods = ordered(set(rows["method"]) | set(rows["baseline"]), METHOD_ORDER)
    index = {m: i for i, m in enumerate(methods)}
    side = 0.5 * len(methods) + 1.8
    ncols = min(3, len(targets))
    nrows = -(-len(targets) // ncols)
    fig, grid_of_axes = plt.subplots(
        nrows,
        ncols,
        figsize=(side * ncols + 1.2, side * nrows),
        squeeze=False,
        layout="constrained",
    )
    axes = list(grid_of_axes.flat)
    for ax in axes[len(targets) :]:
        ax.set_visible(False)
    for n, (ax, target) in enumerate(zip(axes, targets, strict=False)):
        grid = np.full((len(methods), len(methods)), np.nan)
        for r in rows[rows["target"] == target].itertuples():
            grid[index[r.method], index[r.baseline]] = r.prob_improvement
        image = ax.imshow(grid, vmin=0, vmax=1, cmap="RdBu_r")
        for (i, j), value in np.ndenumerate(grid):
            if not np.isnan(value):
                ink = "white" if abs(value - 0.5) > 0.3 else "black"
                ax.text(j, i, f"{value:.2f}", ha="center", va="center", fontsize=7, color=ink)
        ax.set_xticks(range(len(methods)), methods, rotation=60, ha="right", fontsize=7)
        ax.set_yticks(range(len(methods)), methods if n % ncols == 0 else [], fontsize=7)
        ax.set_title(target, fontsize=9)
    fig.supxlabel("Y (column)", fontsize=9)
    fig.supylabel("X (row)", fontsize=9)
    fig.colorbar(image, ax=axes[: len(targets)], shrink=0.7, label=f"P(X > Y) on {metric}")
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return True
