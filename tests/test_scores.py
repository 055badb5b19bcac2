"""The report's statistics against hand computations and the brute-force bootstrap law."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from infodist.runs.scores import (
    auc,
    auc_over_budget,
    iqm,
    permutation_p_value,
    probability_of_improvement,
    probability_of_improvement_ci,
    stratified_bootstrap_ci,
)


def test_iqm_by_hand():
    assert iqm([1, 2, 3, 4, 5, 6, 7, 8]) == pytest.approx(4.5)  # mean of 3, 4, 5, 6
    assert iqm([0.0, 0.0, 1.0, 100.0]) == pytest.approx(0.5)  # the outlier is cut
    assert iqm([8, 1, 5, 2, 7, 3]) == pytest.approx((2 + 3 + 5 + 7) / 4)  # cut 1 each
    assert iqm([0.2, 0.4, 0.9]) == pytest.approx(0.5)  # n < 4: plain mean
    rows = iqm(np.array([[1, 2, 3, 4], [0, 0, 1, 100]]))
    np.testing.assert_allclose(rows, [2.5, 0.5])


def test_auc_by_hand():
    assert auc([0, 10], [0.0, 1.0]) == pytest.approx(0.5)
    # unsorted, with a missing evaluation: points (0, 0), (10, 1), (30, 1)
    frames, success = [10, 30, 0, 20], [1.0, 1.0, 0.0, np.nan]
    assert auc(frames, success) == pytest.approx((5 + 20) / 30)
    assert auc([100], [0.3]) == pytest.approx(0.3)
    assert np.isnan(auc([], []))


def test_auc_over_budget_by_hand():
    """Mean success over [0, budget]: past the budget cut off, before the first evaluation
    held at its value, a NaN evaluation a failure."""
    assert auc_over_budget([0, 10], [0.0, 1.0], 10) == pytest.approx(0.5)
    # evaluated to 15 of a 10-frame budget: the curve is cut at 10 (success 0.8 there)
    assert auc_over_budget([0, 5, 15], [0.0, 0.6, 1.0], 10) == pytest.approx(
        (5 * 0.3 + 5 * 0.7) / 10
    )
    # first evaluated at 4: 0.5 held over [0, 4]; not divided by the evaluated span (6)
    assert auc_over_budget([4, 10], [0.5, 1.0], 10) == pytest.approx((4 * 0.5 + 6 * 0.75) / 10)
    assert auc_over_budget([0, 10], [np.nan, 1.0], 10) == pytest.approx(0.5)
    assert np.isnan(auc_over_budget([], [], 10)) and np.isnan(auc_over_budget([0], [1], 0))


def test_stratified_bootstrap_ci_contains_iqm_and_is_reproducible():
    scores = {"a": [0.1, 0.4, 0.5], "b": [0.6, 0.7, 0.95], "c": [0.2, 0.3]}
    pooled = [s for v in scores.values() for s in v]
    low, high = stratified_bootstrap_ci(scores, seed=3)
    assert low <= iqm(pooled) <= high
    assert low < high
    assert (low, high) == stratified_bootstrap_ci(scores, seed=3)
    assert (low, high) != stratified_bootstrap_ci(scores, seed=4)
    # one score per target: every resample is the same, the interval is that point
    assert stratified_bootstrap_ci({"a": [0.2], "b": [0.4]}) == pytest.approx((0.3, 0.3))


def exact_bootstrap(scores, statistic):
    """Every stratified resample of ``scores`` with its probability: the brute-force law."""
    strata = [np.asarray(v, float) for v in scores.values()]
    choices = [itertools.product(range(len(s)), repeat=len(s)) for s in strata]
    stats, weights = [], []
    for picks in itertools.product(*[list(c) for c in choices]):
        sample = np.concatenate([s[list(p)] for s, p in zip(strata, picks, strict=True)])
        stats.append(float(statistic(sample)))
        weights.append(np.prod([len(s) ** -len(s) for s in strata]))
    return np.array(stats), np.array(weights)


@pytest.mark.parametrize("level", [0.95, 0.8])
def test_bootstrap_ci_matches_the_brute_force_quantiles(level):
    """The interval's ends are the (1 -+ level) / 2 quantiles of the exact stratified bootstrap
    law of the IQM (not of the mean, not at another level)."""
    scores = {"a": [0.0, 0.1, 0.7, 0.75], "b": [0.2, 0.9, 1.0]}
    stats, weights = exact_bootstrap(scores, iqm)
    low, high = stratified_bootstrap_ci(scores, n_resamples=200_000, level=level)
    tail = (1 - level) / 2
    below_low, upto_low = weights[stats < low - 1e-9].sum(), weights[stats <= low + 1e-9].sum()
    below_high, upto_high = weights[stats < high - 1e-9].sum(), weights[stats <= high + 1e-9].sum()
    slack = 0.004  # Monte Carlo error of 200k resamples at these tails
    assert below_low - slack <= tail <= upto_low + slack, (low, below_low, upto_low)
    assert below_high - slack <= 1 - tail <= upto_high + slack, (high, below_high, upto_high)
    mean_stats, _ = exact_bootstrap(scores, np.mean)
    assert not np.allclose(np.sort(mean_stats), np.sort(stats)), "IQM and mean must differ here"
    mean_low, mean_high = stratified_bootstrap_ci(
        scores, statistic=lambda x: x.mean(-1), n_resamples=200_000, level=level
    )
    assert (mean_low, mean_high) != pytest.approx((low, high), abs=1e-3)
    if level == 0.95:  # the report's default is this interval: 95%, of the IQM
        assert stratified_bootstrap_ci(scores, n_resamples=200_000) == (low, high)


def test_probability_of_improvement_by_hand():
    # target a: x beats y in 3 of 4 pairs; target b: one tie of one pair -> 0.5.
    x = {"a": [2.0, 4.0], "b": [1.0], "only_x": [9.0]}
    y = {"a": [1.0, 3.0], "b": [1.0]}
    assert probability_of_improvement(x, y) == pytest.approx((3 / 4 + 0.5) / 2)
    assert probability_of_improvement(y, x) == pytest.approx((1 / 4 + 0.5) / 2)
    assert math.isnan(probability_of_improvement({"a": [1.0]}, {"b": [1.0]}))


def test_probability_of_improvement_ci_brackets_it_and_is_reproducible():
    rng = np.random.default_rng(3)
    x = {t: rng.normal(0.6, 0.1, 5) for t in "abc"}
    y = {t: rng.normal(0.5, 0.1, 5) for t in "abc"}
    p = probability_of_improvement(x, y)
    low, high = probability_of_improvement_ci(x, y, n_resamples=500, seed=1)
    assert 0.0 <= low <= p <= high <= 1.0 and high - low > 0.05
    assert probability_of_improvement_ci(x, y, n_resamples=500, seed=1) == (low, high)
    # one run each and no spread: every resample is the same, so the CI is a point
    assert probability_of_improvement_ci({"a": [1.0]}, {"a": [0.0]}, n_resamples=50) == (1.0, 1.0)


def test_permutation_p_value_enumerates_small_splits_exactly():
    # 3 vs 3, complete separation: 1 split of C(6, 3) = 20 is as extreme (p = 1/20).
    assert permutation_p_value({"a": [3, 4, 5]}, {"a": [0, 1, 2]}) == pytest.approx(1 / 20)
    assert permutation_p_value({"a": [0, 1, 2]}, {"a": [3, 4, 5]}) == pytest.approx(1.0)
    # two targets: only the joint extreme split of 20 x 20 reaches the observed mean
    two = permutation_p_value({"a": [3, 4, 5], "b": [3, 4, 5]}, {"a": [0, 1, 2], "b": [0, 1, 2]})
    assert two == pytest.approx(1 / 400)
    # ties everywhere: every split gives P = 0.5, so p = 1
    assert permutation_p_value({"a": [1, 1]}, {"a": [1, 1]}) == pytest.approx(1.0)
    # one of x's three runs below all of y's (P = 6/9): against a brute-force count
    x, y = [5.0, 4.0, 0.5], [3.0, 2.0, 1.0]
    pooled = x + y
    observed = probability_of_improvement({"a": x}, {"a": y})
    splits = list(itertools.combinations(range(6), 3))
    hits = sum(
        probability_of_improvement(
            {"a": [pooled[i] for i in pick]}, {"a": [pooled[i] for i in range(6) if i not in pick]}
        )
        >= observed
        for pick in splits
    )
    assert permutation_p_value({"a": x}, {"a": y}) == pytest.approx(hits / len(splits))


def test_permutation_p_value_sampled_when_splits_are_many():
    rng = np.random.default_rng(0)
    x = {t: rng.normal(1.5, 1.0, 5) for t in "abcd"}
    y = {t: rng.normal(0.0, 1.0, 5) for t in "abcd"}
    # 252^4 splits: sampled, reproducible, small for a clear difference, never 0
    p = permutation_p_value(x, y, n_permutations=2000, seed=1)
    assert p == permutation_p_value(x, y, n_permutations=2000, seed=1)
    assert 0 < p < 0.01
    assert permutation_p_value(y, x, n_permutations=2000, seed=1) > 0.99
    same = {t: rng.normal(0.0, 1.0, 5) for t in "abcd"}
    assert 0.05 < permutation_p_value(same, y, n_permutations=2000, seed=1) < 0.95
