"""Power of study2's replicate-level test, simulated from results/study's per-cell spreads.

    python -m scripts.study2_power [--sims 400] [--out results/study2/power.md]

results/study committed no per-run data, only each (method, target) cell's mean, min and max
AUC over its 6 transfer seeds, and it had one source per method, so its spread is transfer-seed
noise around one checkpoint; the spread *between* independent source selections (replicates)
was never observed. The model, per method m, target t, replicate r, transfer seed s:

    auc = clip(mu[m, t] + sigma_b[t] * z[m, r] + sigma_w[m, t] * e[m, t, r, s], 0, 1)

with mu the cell mean, sigma_w = (max - min) / d2(6) (d2(6) = 2.534: the expected range of 6
normal draws in standard deviations), sigma_b = rho * the two methods' mean sigma_w, and z one
draw per replicate shared by all four hard targets (a good source is good everywhere: the
least favourable case for power). rho is the unknown: the grid runs it over 0 (no source
effect) to 2 (a source effect twice the seed noise). The statistic is the plan's (and
``infodist.runs.hierarchical``'s): per target, P(a replicate of X beats one of Y) on replicate
scores (the mean over the replicate's seeds), averaged over the hard targets; its p-values are
the exact replicate-level permutation test's (every split of the 2R replicates, each with all
its targets, into two labels), one-sided each way. A claim of one comparison is decided in a
direction at Holm's first step when that direction's p <= alpha / K, at the last when p <=
alpha; the plan's extra condition (the comparison's bootstrap CI on the same side of 0.5) is
not simulated, so these are upper bounds. The grid holds the design (scripts/study2_design.py:
R = 8 replicates x 3 transfer seeds) and its cost fallback (R = 8 x 2); the halved-gap rows
show R = 5 x 3 (the issue's floor), the design and the fallback.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import math
from functools import cache
from pathlib import Path

import numpy as np

from scripts.study2_design import HARD_SEEDS
from scripts.study2_design import REPLICATES as DESIGN_REPLICATES

STUDY = Path("results/study/results.csv")
HARD = ("multiroom_key", "multiroom_box", "multiroom_lava", "multiroom_n3_lava")
D2_6 = 2.534
ALPHA = 0.05
#: Claims in PLAN.md's Holm family (7 transfer, 7 source).
N_CLAIMS = 14
#: (better, worse) pairs the plan must size for, and the controls of its other claims.
COMPARISONS = (
    ("infodist", "explore"),
    ("infodist", "sparse"),
    ("infodist", "infodist_control"),
    ("explore", "sparse"),
    ("distill", "sparse"),
)
REPLICATES = (5, 6, 8)
SEEDS = (2, 3)
RHOS = (0.0, 0.5, 1.0, 2.0)
#: (R, seeds) of the halved-gap rows: the issue's floor, the design, its cost fallback.
HALVED = ((5, 3), (DESIGN_REPLICATES, HARD_SEEDS), (DESIGN_REPLICATES, 2))
assert DESIGN_REPLICATES in REPLICATES and HARD_SEEDS in SEEDS, "the grid must hold the design"


def read_cells(path: Path = STUDY) -> dict[tuple[str, str], tuple[float, float]]:
    """(method, target) -> (mean AUC, sigma_w) of results/study's hard-target cells."""
    cells = {}
    with open(path, newline="") as handle:
        for row in csv.DictReader(handle):
            if row["target"] in HARD:
                spread = (float(row["auc_max"]) - float(row["auc_min"])) / D2_6
                cells[row["method"], row["target"]] = (float(row["auc_mean"]), spread)
    return cells


def midranks(values: np.ndarray) -> np.ndarray:
    """Ranks 1..n along the last axis, ties given their mean rank (as Mann-Whitney's U)."""
    order = np.argsort(values, axis=-1, kind="stable")
    ranks = np.empty_like(values)
    flat_v = np.take_along_axis(values, order, axis=-1)
    n = values.shape[-1]
    base = np.broadcast_to(np.arange(1, n + 1, dtype=float), values.shape).copy()
    # Average the ranks within each run of equal sorted values.
    for idx in np.ndindex(values.shape[:-1]):
        v, r = flat_v[idx], base[idx]
        _, start, counts = np.unique(v, return_index=True, return_counts=True)
        if counts.max() > 1:
            for s, c in zip(start, counts, strict=True):
                if c > 1:
                    r[s : s + c] = r[s : s + c].mean()
        np.put_along_axis(ranks[idx], order[idx], r, axis=-1)
    return ranks


@cache
def splits(replicates: int) -> np.ndarray:
    """Every choice of R of the 2R replicates as "method X": [C(2R, R), R] indices."""
    return np.array(list(itertools.combinations(range(2 * replicates), replicates)))


def permutation_p(scores: np.ndarray, replicates: int) -> tuple[float, float]:
    """One-sided p-values (X > Y, X < Y) of mean-over-targets P(X > Y) on replicate scores.

    ``scores``: [targets, 2R, S], the first R replicates X's. On replicate means, P_t for a
    split is linear in which replicates are X (Mann-Whitney's rank-sum form), so the statistic
    of every split is a sum of R per-replicate weights."""
    means = scores.mean(axis=2)  # [targets, 2R]
    weights = (midranks(means) / replicates**2).mean(axis=0)  # [2R]
    stats = weights[splits(replicates)].sum(axis=1)
    observed = weights[:replicates].sum()
    eps = 1e-12
    return float(np.mean(stats >= observed - eps)), float(np.mean(stats <= observed + eps))


def p_of_improvement(scores: np.ndarray, replicates: int) -> float:
    """Mean over targets of P(a replicate of X beats one of Y) (ties count 1/2)."""
    means = scores.mean(axis=2)
    x, y = means[:, :replicates], means[:, replicates:]
    diff = x[:, :, None] - y[:, None, :]
    return float(((diff > 0) + 0.5 * (diff == 0)).mean())


def simulate(
    cells: dict,
    better: str,
    worse: str,
    replicates: int,
    seeds: int,
    rho: float,
    sims: int,
    rng: np.random.Generator,
    shrink: float = 1.0,
) -> dict[str, float]:
    """Share of simulated studies deciding X > Y, X < Y at each Holm step, and the mean P."""
    mu = np.array([[cells[m, t][0] for t in HARD] for m in (better, worse)])
    sw = np.array([[cells[m, t][1] for t in HARD] for m in (better, worse)])
    centre = mu.mean(axis=0)
    mu = centre + shrink * (mu - centre)  # shrink < 1: the observed gap partly one source's luck
    sb = rho * sw.mean(axis=0)
    strict, lenient = ALPHA / N_CLAIMS, ALPHA
    counts = dict.fromkeys(("win_strict", "win", "loss_strict", "loss"), 0)
    p_total = 0.0
    for _ in range(sims):
        z = rng.standard_normal((2, replicates))
        noise = rng.standard_normal((2, len(HARD), replicates, seeds))
        draws = (
            mu[:, :, None, None]
            + sb[None, :, None, None] * z[:, None, :, None]
            + sw[..., None, None] * noise
        )
        draws = np.clip(draws, 0.0, 1.0)
        scores = np.concatenate([draws[0], draws[1]], axis=1)  # [targets, 2R, S]
        up, down = permutation_p(scores, replicates)
        counts["win_strict"] += up <= strict
        counts["win"] += up <= lenient
        counts["loss_strict"] += down <= strict
        counts["loss"] += down <= lenient
        p_total += p_of_improvement(scores, replicates)
    return {k: v / sims for k, v in counts.items()} | {"mean_p": p_total / sims}


def smallest_p(replicates: int) -> float:
    """The exact test's floor (one-sided): only the observed split as extreme."""
    return 1 / math.comb(2 * replicates, replicates)


def table(sims: int, seed: int = 0) -> list[str]:
    cells = read_cells()
    rng = np.random.default_rng(seed)
    lines = [
        f"Simulated studies per row: {sims}; Holm family of {N_CLAIMS} claims: first step "
        f"p <= {ALPHA / N_CLAIMS:.4f}, last step p <= {ALPHA}. Smallest p of the "
        "exact replicate-level test (one-sided): "
        + ", ".join(f"R={r}: {smallest_p(r):.5f}" for r in REPLICATES)
        + ".",
        "",
        "| comparison | R | seeds | rho | mean P(X>Y) | decided X>Y, first / last Holm step "
        "| decided X<Y, first / last |",
        "|---|---:|---:|---:|---:|---|---|",
    ]
    for better, worse in COMPARISONS:
        for replicates, seeds, rho in itertools.product(REPLICATES, SEEDS, RHOS):
            out = simulate(cells, better, worse, replicates, seeds, rho, sims, rng)
            lines.append(
                f"| {better} vs {worse} | {replicates} | {seeds} | {rho:g} | {out['mean_p']:.3f} "
                f"| {out['win_strict']:.2f} / {out['win']:.2f} "
                f"| {out['loss_strict']:.2f} / {out['loss']:.2f} |"
            )
    lines += ["", "Observed gaps halved (the other half read as the one source's luck):", ""]
    lines += lines[2:4]
    for better, worse in COMPARISONS[:2]:
        for (replicates, seeds), rho in itertools.product(HALVED, (0.5, 1.0)):
            out = simulate(cells, better, worse, replicates, seeds, rho, sims, rng, shrink=0.5)
            lines.append(
                f"| {better} vs {worse} | {replicates} | {seeds} | {rho:g} | {out['mean_p']:.3f} "
                f"| {out['win_strict']:.2f} / {out['win']:.2f} "
                f"| {out['loss_strict']:.2f} / {out['loss']:.2f} |"
            )
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sims", type=int, default=400)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    text = "\n".join(table(args.sims)) + "\n"
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
    print(text, end="")


if __name__ == "__main__":
    main()
