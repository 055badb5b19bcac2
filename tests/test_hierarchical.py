"""The replicate-level statistics against cases whose answer is known by hand or by exact
enumeration of the bootstrap's law."""

from __future__ import annotations

import itertools
import math
from collections import Counter

import numpy as np
import pytest

from infodist.runs.hierarchical import (
    bootstrap_means,
    holm,
    improvement_with_ci,
    iqm_with_ci,
    permutation_test,
    probability_of_improvement,
)


def one_target(*replicates: list[float], target: str = "t") -> dict:
    return {target: {r: np.array(seeds, float) for r, seeds in enumerate(replicates)}}


def exact_law(values: list[float]) -> Counter:
    """The plain bootstrap's law of the resampled mean: every index tuple equally likely."""
    n = len(values)
    law = Counter(
        round(float(np.mean([values[i] for i in picks])), 9)
        for picks in itertools.product(range(n), repeat=n)
    )
    return Counter({k: v / n**n for k, v in law.items()})


def assert_follows(draws: np.ndarray, law: Counter) -> None:
    """Each outcome's frequency within 4 binomial standard errors of its exact probability,
    and no outcome outside the law's support."""
    seen = Counter(round(float(v), 9) for v in draws)
    assert set(seen) <= set(law)
    n = len(draws)
    for outcome, p in law.items():
        assert abs(seen[outcome] / n - p) <= 4 * math.sqrt(p * (1 - p) / n) + 1e-9, outcome


def test_one_seed_per_replicate_is_a_plain_bootstrap_over_replicates():
    values = [0.1, 0.4, 0.5, 0.9]
    data = one_target(*[[v] for v in values])
    resampled = bootstrap_means(data, ["t"], 20_000, np.random.default_rng(1))["t"]
    assert_follows(resampled.mean(axis=1), exact_law(values))


def test_one_replicate_resamples_its_seeds():
    """One replicate of four seeds: its resampled score follows the seeds' bootstrap law."""
    values = [0.0, 0.2, 0.3, 1.0]
    resampled = bootstrap_means(one_target(values), ["t"], 20_000, np.random.default_rng(2))["t"]
    assert resampled.shape == (20_000, 1)
    assert_follows(resampled[:, 0], exact_law(values))


def test_both_levels_are_resampled():
    """Replicates drawn, then seeds within them: the two-level law, enumerated exactly."""
    data = one_target([0.0, 1.0], [2.0])
    law = Counter()
    for picks in itertools.product(range(2), repeat=2):  # which replicates
        cells = [data["t"][r] for r in picks]
        for seeds in itertools.product(*[itertools.product(c, repeat=c.size) for c in cells]):
            weight = 1 / 4 / math.prod(c.size**c.size for c in cells)
            law[round(float(np.mean([np.mean(s) for s in seeds])), 9)] += weight
    resampled = bootstrap_means(data, ["t"], 40_000, np.random.default_rng(3))["t"]
    assert_follows(resampled.mean(axis=1), law)


def test_replicates_are_drawn_jointly_across_targets():
    """A replicate is one source checkpoint for every target: the same draws on each."""
    cells = {r: np.array([float(r)]) for r in range(5)}
    resampled = bootstrap_means({"a": cells, "b": cells}, ["a", "b"], 500, np.random.default_rng(4))
    np.testing.assert_array_equal(resampled["a"], resampled["b"])


def test_a_method_better_in_every_replicate_has_p_1():
    better = one_target(*[[0.8 + 0.01 * r, 0.85] for r in range(5)])
    worse = one_target(*[[0.2 + 0.01 * r, 0.3, 0.25] for r in range(5)])
    per_target, overall = improvement_with_ci(better, worse, n_resamples=500)
    assert per_target["t"] == (1.0, 1.0, 1.0) and overall == (1.0, 1.0, 1.0)
    p, p_reverse, min_p = permutation_test(better, worse)
    assert p == pytest.approx(1 / math.comb(10, 5)) == min_p and p_reverse == 1.0


def test_probability_of_improvement_by_hand_on_replicate_means():
    # replicate means: X 0.5, 0.2; Y 0.3, 0.2 -> pairs 1, 1, 0, 0.5 -> 0.625
    x = one_target([0.4, 0.6], [0.2])
    y = one_target([0.3], [0.1, 0.3])
    assert probability_of_improvement(x, y) == {"t": pytest.approx(0.625)}


def test_the_permutation_unit_is_the_replicate_not_the_seed():
    """Ten seeds each cannot make one replicate v one replicate significant."""
    x = one_target(list(np.linspace(0.8, 0.9, 10)))
    y = one_target(list(np.linspace(0.1, 0.2, 10)))
    assert permutation_test(x, y) == (0.5, 1.0, 0.5)


def test_permutation_p_by_enumeration():
    # X replicates 3, 1; Y 2, 0: P = 0.75; of the 6 splits, P >= 0.75 in {3,1}, {3,2} (1.0)
    # and P <= 0.75 in all but {3,2}
    x, y = one_target([3.0], [1.0]), one_target([2.0], [0.0])
    assert permutation_test(x, y) == (pytest.approx(2 / 6), pytest.approx(5 / 6), 1 / 6)


def test_the_permutation_keeps_a_replicates_targets_together():
    """Two targets with the same order of replicates: splitting whole replicates, the two
    targets always agree, so the smallest p stays 1 / C(n + m, n), not its square."""
    cells_x = {r: np.array([10.0 + r]) for r in range(3)}
    cells_y = {r: np.array([float(r)]) for r in range(3)}
    p, _, min_p = permutation_test({"a": cells_x, "b": cells_x}, {"a": cells_y, "b": cells_y})
    assert p == min_p == pytest.approx(1 / math.comb(6, 3))


def test_random_permutations_beyond_the_exact_limit():
    x = one_target(*[[1.0 + r] for r in range(8)])
    y = one_target(*[[0.5 + r] for r in range(8)])
    p, p_reverse, min_p = permutation_test(x, y, n_permutations=2000, exact_limit=10)
    assert min_p == pytest.approx(1 / 2001)
    exact = permutation_test(x, y)
    assert abs(p - exact[0]) < 0.05 and abs(p_reverse - exact[1]) < 0.05


def test_holm_by_hand():
    adjusted = holm([0.01, 0.04, 0.03, 0.005, math.nan])
    np.testing.assert_allclose(adjusted[:4], [0.03, 0.06, 0.06, 0.02])
    assert math.isnan(adjusted[4])  # a claim without data: not counted in m
    assert holm([0.5, 0.6]).tolist() == [1.0, 1.0]
    assert holm([]).size == 0


def test_no_target_is_trimmed_away_from_the_aggregate():
    """Four targets of four replicates, every key score above every other target's
    (results/study's key): an IQM over the pooled 16 scores cuts key's four and the lowest
    target's four, so it ignores both; the mean of per-target IQMs keeps and moves with each."""
    levels = {"key": 0.7, "box": 0.5, "lava": 0.3, "n3_lava": 0.1}
    data = {t: {r: np.array([v + 0.01 * r]) for r in range(4)} for t, v in levels.items()}
    per_target, overall = iqm_with_ci(data, n_resamples=200)
    assert per_target["key"][0] == pytest.approx(0.715)  # its middle two replicates
    assert overall[0] == pytest.approx(np.mean([per_target[t][0] for t in levels]))
    assert overall[1] <= overall[0] <= overall[2]
    for target in ("key", "n3_lava"):  # the targets a pooled trim would drop
        moved = {**data, target: {r: v + 0.08 for r, v in data[target].items()}}
        assert iqm_with_ci(moved, n_resamples=200)[1][0] == pytest.approx(overall[0] + 0.02)


def test_the_improvement_aggregate_is_the_mean_over_targets():
    x = {
        "a": {0: np.array([1.0]), 1: np.array([2.0])},
        "b": {0: np.array([0.0]), 1: np.array([0.0])},
    }
    y = {
        "a": {0: np.array([0.0]), 1: np.array([0.0])},
        "b": {0: np.array([1.0]), 1: np.array([1.0])},
    }
    per_target, overall = improvement_with_ci(x, y, n_resamples=200)
    assert (per_target["a"][0], per_target["b"][0], overall[0]) == (1.0, 0.0, 0.5)
    # a target only one method ran does not enter
    y_only = {**y, "c": {0: np.array([5.0])}}
    assert improvement_with_ci(x, y_only, n_resamples=200)[1][0] == 0.5
