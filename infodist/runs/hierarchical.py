"""Statistics with the replicate as the unit: a hierarchical bootstrap, the probability of
improvement between replicates, a replicate-level permutation test and Holm's correction.

A claim about a *method* needs independent draws of the method: a replicate is one source
selection (the best of its source seeds), transferred with a few seeds to each target. The
transfer seeds of one replicate share its source checkpoint, so they are not independent
draws of the method; treating them as such (results/study: 24 v 24 "runs" that were 1 v 1
checkpoints) measures transfer noise around one checkpoint. Here:

* a method's scores on one metric are a :data:`Design`: target -> replicate -> the scores of
  that replicate's transfer seeds there; a replicate's score is the mean over its seeds;
* the bootstrap resamples replicates with replacement, then seeds with replacement within
  each drawn replicate. The replicate draws are shared by all targets (a replicate is one
  source checkpoint for every target, so its scores on key and on lava are dependent), so an
  aggregate over targets sees that dependence; two methods are resampled independently;
* P(X > Y) on a target is the probability that a replicate of X scores above one of Y
  (ties a half: Mann-Whitney's U / (n m) on replicate scores), rliable's probability of
  improvement with the replicate as the run; over targets it is the mean of the per-target
  values, so every target weighs the same and none can be trimmed away;
* the permutation test re-splits the replicates of X and Y (each replicate carrying its
  scores on every target) between the two labels; with n v m replicates its smallest
  p-value is 1 / C(n + m, n) (0.004 at 5 v 5), whatever the number of seeds.

numpy (and a pandas frame as input to :func:`design`) only, testable in isolation.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from infodist.runs.scores import (
    BOOTSTRAP_SEED,
    CI_LEVEL,
    EXACT_PERMUTATION_LIMIT,
    N_PERMUTATIONS,
    N_RESAMPLES,
    iqm,
    pairwise_wins,
    percentile_interval,
)

#: target -> replicate -> the scores of that replicate's transfer seeds on the target.
Design = Mapping[str, Mapping[int, np.ndarray]]


def design(
    scores: pd.DataFrame,
    method: str,
    column: str,
    targets: Sequence[str] | None = None,
    sign: float = 1.0,
) -> dict[str, dict[int, np.ndarray]]:
    """``method``'s :data:`Design` on ``column`` of a scores frame (columns ``method``,
    ``target``, ``replicate``, ``seed``), times ``sign`` (-1: lower is better). NaN scores are
    left out (a metric a run did not measure; failures are scored 0 before this)."""
    mine = scores[scores["method"] == method]
    if targets is not None:
        mine = mine[mine["target"].isin(list(targets))]
    found: dict[str, dict[int, np.ndarray]] = {}
    for (target, replicate), group in mine.groupby(["target", "replicate"], sort=True):
        values = sign * group.sort_values("seed", kind="stable")[column].to_numpy(float)
        values = values[~np.isnan(values)]
        if values.size:
            found.setdefault(str(target), {})[int(replicate)] = values
    return found


def replicate_means(cells: Mapping[int, np.ndarray]) -> np.ndarray:
    """The replicates' scores on one target (mean over seeds), in replicate order."""
    return np.array([float(np.mean(cells[r])) for r in sorted(cells)])


def bootstrap_means(
    data: Design, targets: Sequence[str], n_resamples: int, rng: np.random.Generator
) -> dict[str, np.ndarray]:
    """target -> ``(n_resamples, R_t)`` resampled replicate scores (module docstring).

    One uniform draw per (resample, replicate slot) picks the replicate on every target, so
    a method with the same replicates on all targets draws the same ones on each; a target
    missing some replicate maps the same draws onto the replicates it has.
    """
    width = max((len(data[t]) for t in targets), default=0)
    slots = rng.random((n_resamples, width))
    resampled = {}
    for target in targets:
        cells = data[target]
        ids = sorted(cells)
        counts = np.array([cells[r].size for r in ids])
        padded = np.zeros((len(ids), counts.max()))
        for i, r in enumerate(ids):
            padded[i, : counts[i]] = cells[r]
        picked = np.floor(slots[:, : len(ids)] * len(ids)).astype(int)
        n_seeds = counts[picked]
        draws = np.floor(rng.random((*picked.shape, padded.shape[1])) * n_seeds[..., None])
        values = padded[picked[..., None], draws.astype(int)]
        used = np.arange(padded.shape[1]) < n_seeds[..., None]
        resampled[target] = (values * used).sum(-1) / n_seeds
    return resampled


def shared_targets(x: Design, y: Design, targets: Sequence[str] | None = None) -> list[str]:
    """The targets (of ``targets``, default all) on which both designs have scores, sorted."""
    shared = sorted(set(x) & set(y))
    return shared if targets is None else [t for t in shared if t in set(targets)]


def probability_of_improvement(
    x: Design, y: Design, targets: Sequence[str] | None = None
) -> dict[str, float]:
    """Per shared target, P(a replicate of X beats one of Y) (module docstring)."""
    return {
        t: float(pairwise_wins(replicate_means(x[t]), replicate_means(y[t])))
        for t in shared_targets(x, y, targets)
    }


def improvement_with_ci(
    x: Design,
    y: Design,
    targets: Sequence[str] | None = None,
    n_resamples: int = N_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
    level: float = CI_LEVEL,
) -> tuple[dict[str, tuple[float, float, float]], tuple[float, float, float]]:
    """(per target (P, CI low, CI high), the mean over those targets (P, low, high)).

    Both from the same resamples, so the aggregate's CI sees the targets' dependence through
    the shared replicates. No shared target: an empty dict and NaNs.
    """
    shared = shared_targets(x, y, targets)
    if not shared:
        return {}, (math.nan, math.nan, math.nan)
    rng = np.random.default_rng(seed)
    xs, ys = (
        bootstrap_means(x, shared, n_resamples, rng),
        bootstrap_means(y, shared, n_resamples, rng),
    )
    point = probability_of_improvement(x, y, shared)
    per_target, stats = {}, []
    for t in shared:
        resampled = pairwise_wins(xs[t], ys[t])
        stats.append(resampled)
        per_target[t] = (point[t], *percentile_interval(resampled, level))
    overall = float(np.mean([point[t] for t in shared]))
    return per_target, (overall, *percentile_interval(np.mean(stats, axis=0), level))


def iqm_with_ci(
    data: Design,
    targets: Sequence[str] | None = None,
    n_resamples: int = N_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
    level: float = CI_LEVEL,
) -> tuple[dict[str, tuple[float, float, float]], tuple[float, float, float]]:
    """(per target the IQM over replicate scores (value, CI low, high), the mean of those
    over the targets (value, low, high)).

    The trimming happens within each target, over its replicates, so the aggregate keeps every
    target with equal weight (an IQM over pooled (target, seed) scores trims whole targets
    when one target's scores all lie above the others': results/study's key).
    """
    chosen = sorted(data) if targets is None else [t for t in sorted(data) if t in set(targets)]
    if not chosen:
        return {}, (math.nan, math.nan, math.nan)
    rng = np.random.default_rng(seed)
    resampled = bootstrap_means(data, chosen, n_resamples, rng)
    per_target, stats = {}, []
    for t in chosen:
        draws = np.asarray(iqm(resampled[t]), float)
        stats.append(draws)
        per_target[t] = (float(iqm(replicate_means(data[t]))), *percentile_interval(draws, level))
    overall = float(np.mean([per_target[t][0] for t in chosen]))
    return per_target, (overall, *percentile_interval(np.mean(stats, axis=0), level))


def replicate_vectors(data: Design, targets: Sequence[str]) -> np.ndarray:
    """``(R, T)``: each replicate's score on each target (NaN where it has none)."""
    ids = sorted({r for t in targets for r in data.get(t, {})})
    table = np.full((len(ids), len(targets)), np.nan)
    for j, t in enumerate(targets):
        for i, r in enumerate(ids):
            if r in data.get(t, {}):
                table[i, j] = float(np.mean(data[t][r]))
    return table


def split_statistics(units: np.ndarray, in_x: np.ndarray) -> np.ndarray:
    """Mean over targets of P(X > Y) for each split: ``units`` ``(N, T)`` replicate scores,
    ``in_x`` ``(K, N)`` which units X holds in each of K splits."""
    member = in_x.astype(float)
    stats = []
    for t in range(units.shape[1]):
        v = units[:, t]
        valid = ~np.isnan(v)
        a, b = np.where(valid, v, 0.0)[:, None], np.where(valid, v, 0.0)[None, :]
        both = (valid[:, None] & valid[None, :]).astype(float)
        wins = ((a > b) + 0.5 * (a == b)) * both
        num = ((member @ wins) * (1 - member)).sum(axis=1)
        den = ((member @ both) * (1 - member)).sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            stats.append(num / den)
    with np.errstate(invalid="ignore"):
        return np.nanmean(np.array(stats), axis=0) if stats else np.full(len(in_x), np.nan)


def permutation_test(
    x: Design,
    y: Design,
    targets: Sequence[str] | None = None,
    n_permutations: int = N_PERMUTATIONS,
    seed: int = BOOTSTRAP_SEED,
    exact_limit: int = EXACT_PERMUTATION_LIMIT,
) -> tuple[float, float, float]:
    """(p of P(X > Y) this high, p of it this low, the smallest p the test can give).

    One-sided both ways from one null distribution: the replicates of X and Y, each with its
    scores on every shared target, re-split between the labels (sizes kept), the mean over
    targets of P recomputed. Every split is enumerated while there are at most
    ``exact_limit``; beyond that ``n_permutations`` random splits with the
    ``(1 + hits) / (1 + n)`` estimate.
    """
    shared = shared_targets(x, y, targets)
    if not shared:
        return math.nan, math.nan, math.nan
    xs, ys = replicate_vectors(x, shared), replicate_vectors(y, shared)
    units = np.concatenate([xs, ys])
    n, total = len(xs), len(xs) + len(ys)
    observed = split_statistics(units, (np.arange(total) < n)[None, :])[0]
    splits = math.comb(total, n)
    if splits <= exact_limit:
        in_x = np.zeros((splits, total), dtype=bool)
        for k, chosen in enumerate(itertools.combinations(range(total), n)):
            in_x[k, list(chosen)] = True
        stats = split_statistics(units, in_x)
        high = float(np.mean(stats >= observed - 1e-12))
        low = float(np.mean(stats <= observed + 1e-12))
        return high, low, 1.0 / splits
    rng = np.random.default_rng(seed)
    order = np.argsort(rng.random((n_permutations, total)), axis=1)
    in_x = np.zeros((n_permutations, total), dtype=bool)
    np.put_along_axis(in_x, order[:, :n], True, axis=1)
    stats = split_statistics(units, in_x)
    high = (1 + int(np.sum(stats >= observed - 1e-12))) / (1 + n_permutations)
    low = (1 + int(np.sum(stats <= observed + 1e-12))) / (1 + n_permutations)
    return high, low, 1.0 / (1 + n_permutations)


def holm(p_values: Sequence[float]) -> np.ndarray:
    """Holm's step-down adjustment: the i-th smallest of m p-values times (m - i + 1), made
    monotone and capped at 1. Controls the family-wise error rate at any dependence between
    the tests. NaN (a claim without data) stays NaN and does not count in m."""
    p = np.asarray(p_values, float)
    adjusted = np.full(p.shape, np.nan)
    finite = np.flatnonzero(~np.isnan(p))
    order = finite[np.argsort(p[finite], kind="stable")]
    m, running = len(order), 0.0
    for i, index in enumerate(order):
        running = max(running, min(1.0, (m - i) * p[index]))
        adjusted[index] = running
    return adjusted


__all__ = [
    "Design",
    "bootstrap_means",
    "design",
    "holm",
    "improvement_with_ci",
    "iqm_with_ci",
    "pairwise_wins",
    "permutation_test",
    "probability_of_improvement",
    "replicate_means",
]
