"""The report's statistics: AUC over the budget, the interquartile mean and its stratified-bootstrap
confidence interval, and the probability of improvement P(X > Y) with its CI (Agarwal et al.
2021, rliable). numpy only, so they are testable in isolation.

The probability of improvement, bootstrap and permutation test here take every run as a unit
(rliable's setting); the report uses their replicate-level versions
(``infodist.runs.hierarchical``), whose unit is an independent source selection."""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping, Sequence

import numpy as np

N_RESAMPLES = 2000
BOOTSTRAP_SEED = 0
CI_LEVEL = 0.95
N_PERMUTATIONS = 10_000
#: Largest number of label splits a permutation test enumerates instead of sampling.
EXACT_PERMUTATION_LIMIT = 20_000


def auc(frames: Sequence[float], success: Sequence[float]) -> float:
    """Trapezoid area under success(frames) over the frame span, so in [0, 1].

    Normalising by the span makes runs with different budgets or eval schedules comparable:
    it is the mean success over the evaluated part of training (one point: that point).
    """
    x, y = np.asarray(frames, float), np.asarray(success, float)
    keep = ~(np.isnan(x) | np.isnan(y))
    x, y = x[keep], y[keep]
    if x.size == 0:
        return math.nan
    order = np.argsort(x, kind="stable")
    x, y = x[order], y[order]
    span = x[-1] - x[0]
    if span <= 0:
        return float(y.mean())
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(x)) / span)


def auc_over_budget(frames: Sequence[float], success: Sequence[float], budget: float) -> float:
    """Mean success over the budget: trapezoid area under success(frames) on [0, budget],
    divided by the budget, so in [0, 1] and comparable between runs evaluated on different
    schedules; evaluations past the budget are cut at it (interpolated), and before the first
    evaluation success is taken as that evaluation's. NaN successes count as 0 (a failure);
    no evaluation or no budget: NaN."""
    x, y = np.asarray(frames, float), np.asarray(success, float)
    keep = ~np.isnan(x)
    x, y = x[keep], np.nan_to_num(y[keep], nan=0.0)
    if x.size == 0 or not budget > 0:
        return math.nan
    order = np.argsort(x, kind="stable")
    x, y = x[order], y[order]
    grid = np.concatenate([[0.0], x[(x > 0) & (x < budget)], [float(budget)]])
    values = np.interp(grid, x, y)
    return float(np.sum(0.5 * (values[1:] + values[:-1]) * np.diff(grid)) / budget)


def iqm(values: Sequence[float] | np.ndarray) -> float | np.ndarray:
    """Interquartile mean along the last axis: mean of the middle 50% of the scores.

    Agarwal et al. (2021): robust to outlier seeds like the median, yet uses half the data
    so it is far less noisy with few seeds. Cuts ``int(0.25 n)`` scores at each end, exactly
    as ``scipy.stats.trim_mean(x, 0.25)`` (used by rliable); for ``n < 4`` it is the mean.
    """
    scores = np.sort(np.asarray(values, float), axis=-1)
    n = scores.shape[-1]
    if n == 0:
        return math.nan
    cut = int(0.25 * n)
    middle = scores[..., cut : n - cut].mean(axis=-1)
    return float(middle) if middle.ndim == 0 else middle


def percentile_interval(stats: np.ndarray, level: float = CI_LEVEL) -> tuple[float, float]:
    """The central ``level`` percentile interval of resampled statistics (1-d)."""
    tail = 100 * (1 - level) / 2
    low, high = np.percentile(stats, [tail, 100 - tail])
    return float(low), float(high)


def stratified_bootstrap_ci(
    scores_by_target: Mapping[str, Sequence[float]],
    statistic: Callable[[np.ndarray], np.ndarray] = iqm,
    n_resamples: int = N_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
    level: float = CI_LEVEL,
) -> tuple[float, float]:
    """Percentile CI of ``statistic`` over all scores, resampling seeds within each target.

    Stratifying keeps every target in every resample (Agarwal et al. 2021, rliable's
    ``StratifiedBootstrap``), so the interval reflects seed noise, not which tasks were
    drawn. ``statistic`` gets a ``(n_resamples, n_scores)`` array and reduces the last axis.
    A fixed ``seed`` makes the report reproducible.
    """
    strata = [np.asarray(s, float) for s in scores_by_target.values()]
    strata = [s[~np.isnan(s)] for s in strata]
    strata = [s for s in strata if s.size]
    if not strata:
        return math.nan, math.nan
    rng = np.random.default_rng(seed)
    resampled = np.concatenate(
        [s[rng.integers(0, s.size, size=(n_resamples, s.size))] for s in strata], axis=1
    )
    return percentile_interval(np.asarray(statistic(resampled), float), level)


def pairwise_wins(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """P(X > Y) of the runs on one target, ties counting a half, along the last axis
    (Mann-Whitney's U / (n m)); ``x`` [..., n], ``y`` [..., m]."""
    a, b = x[..., :, None], y[..., None, :]
    return ((a > b) + 0.5 * (a == b)).mean(axis=(-2, -1))


def probability_of_improvement(
    x_by_target: Mapping[str, Sequence[float]], y_by_target: Mapping[str, Sequence[float]]
) -> float:
    """rliable's P(X > Y): over the targets both have scores on, the mean of the chance that
    a run of X beats a run of Y on that target (ties count a half). Higher scores are better;
    negate a lower-is-better metric first (``-inf`` for a run that never got there ties
    with another such run)."""
    targets = _shared_targets(x_by_target, y_by_target)
    if not targets:
        return math.nan
    return float(np.mean([pairwise_wins(x, y) for x, y in targets]))


def probability_of_improvement_ci(
    x_by_target: Mapping[str, Sequence[float]],
    y_by_target: Mapping[str, Sequence[float]],
    n_resamples: int = N_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
    level: float = CI_LEVEL,
) -> tuple[float, float]:
    """Percentile CI of ``probability_of_improvement``, resampling each method's runs within
    each target independently (rliable's stratified bootstrap)."""
    targets = _shared_targets(x_by_target, y_by_target)
    if not targets:
        return math.nan, math.nan
    rng = np.random.default_rng(seed)
    per_target = []
    for x, y in targets:
        xs = x[rng.integers(0, x.size, size=(n_resamples, x.size))]
        ys = y[rng.integers(0, y.size, size=(n_resamples, y.size))]
        per_target.append(pairwise_wins(xs, ys))
    return percentile_interval(np.mean(per_target, axis=0), level)


def permutation_p_value(
    x_by_target: Mapping[str, Sequence[float]],
    y_by_target: Mapping[str, Sequence[float]],
    n_permutations: int = N_PERMUTATIONS,
    seed: int = BOOTSTRAP_SEED,
    exact_limit: int = EXACT_PERMUTATION_LIMIT,
) -> float:
    """One-sided p-value of ``probability_of_improvement(x, y)`` being this high by chance.

    Under the null the method labels are exchangeable within each target, so the runs of
    each target are re-split between X and Y (sizes kept) and P(X > Y) recomputed; p is the
    share of splits at least as high as the observed one. Every split is enumerated while
    there are at most ``exact_limit`` (3 vs 3 seeds on one target: 20, so p >= 0.05);
    beyond that ``n_permutations`` random splits with the ``(1 + hits) / (1 + n)`` estimate.
    Unlike a bootstrap CI of P, which collapses to a point when 3 runs beat 3 runs, it says
    how little a few seeds can show.
    """
    targets = _shared_targets(x_by_target, y_by_target)
    if not targets:
        return math.nan
    observed = np.mean([pairwise_wins(x, y) for x, y in targets])
    sizes = [(x.size, y.size) for x, y in targets]
    splits = math.prod(math.comb(n + m, n) for n, m in sizes)
    per_target = []
    if splits <= exact_limit:
        for x, y in targets:
            pooled = np.concatenate([x, y])
            picks = np.array(list(itertools.combinations(range(pooled.size), x.size)))
            chosen = np.zeros((len(picks), pooled.size), dtype=bool)
            chosen[np.arange(len(picks))[:, None], picks] = True
            xs = pooled[None, :].repeat(len(picks), 0)[chosen].reshape(len(picks), x.size)
            ys = pooled[None, :].repeat(len(picks), 0)[~chosen].reshape(len(picks), y.size)
            per_target.append(pairwise_wins(xs, ys))
        # Every combination of the targets' splits: an outer mean over the grid.
        grid = np.meshgrid(*per_target, indexing="ij")
        stats = np.mean([g.ravel() for g in grid], axis=0)
        return float(np.mean(stats >= observed - 1e-12))
    rng = np.random.default_rng(seed)
    for x, y in targets:
        pooled = np.concatenate([x, y])
        order = np.argsort(rng.random((n_permutations, pooled.size)), axis=1)
        shuffled = pooled[order]
        per_target.append(pairwise_wins(shuffled[:, : x.size], shuffled[:, x.size :]))
    stats = np.mean(per_target, axis=0)
    hits = int(np.sum(stats >= observed - 1e-12))
    return (1 + hits) / (1 + n_permutations)


def _shared_targets(
    x_by_target: Mapping[str, Sequence[float]], y_by_target: Mapping[str, Sequence[float]]
) -> list[tuple[np.ndarray, np.ndarray]]:
    pairs = []
    for target in sorted(set(x_by_target) & set(y_by_target)):
        x, y = np.asarray(x_by_target[target], float), np.asarray(y_by_target[target], float)
        x, y = x[~np.isnan(x)], y[~np.isnan(y)]
        if x.size and y.size:
            pairs.append((x, y))
    return pairs


__all__ = [
    "pairwise_wins",
    "BOOTSTRAP_SEED",
    "CI_LEVEL",
    "N_RESAMPLES",
    "auc",
    "auc_over_budget",
    "iqm",
    "percentile_interval",
    "permutation_p_value",
    "probability_of_improvement",
    "probability_of_improvement_ci",
    "stratified_bootstrap_ci",
]
