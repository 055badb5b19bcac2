"""The claim-by-claim verdicts: the fixed rule on synthetic scores whose answer is known."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pandas as pd
import pytest

from infodist.runs import verdicts
from infodist.runs.hierarchical import holm
from infodist.runs.read import Run
from infodist.runs.verdicts import (
    AUC,
    EQUIVALENT,
    ERANK_FINAL,
    FRAMES,
    HOLDS,
    NO_DIFFERENCE,
    REPRODUCED,
    REVERSED,
    UNDECIDED,
    VISITS,
    Claim,
    ClaimTest,
    Comparison,
    compare,
    source_scores,
    verdict_table,
)

HARD = verdicts.HARD_TARGETS


def transfer_frame(
    levels: dict[str, float], replicates: int = 5, seeds: int = 3, spread: float = 0.02
) -> pd.DataFrame:
    """Per method a level: AUC = level + replicate noise + seed noise on every hard target;
    frames to 0.9 fall with the level (inf below 0.5: never reached)."""
    rng = np.random.default_rng(0)
    rows = []
    for method, level in levels.items():
        for replicate in range(replicates):
            offset = spread * rng.standard_normal()
            for target, seed in itertools.product(HARD, range(seeds)):
                value = level + offset + 0.2 * spread * rng.standard_normal()
                frames = np.inf if value < 0.5 else 1e6 * (1 - value)
                rows.append(
                    {
                        "method": method,
                        "target": target,
                        "replicate": replicate,
                        "seed": seed,
                        "auc": value,
                        "final_success": value,
                        "frames_to_threshold": frames,
                        "reach": 0.0 if np.isinf(frames) else 1 - frames / 1e6,
                    }
                )
    return pd.DataFrame(rows)


def test_a_clear_difference_holds_and_its_reverse_is_reversed():
    scores = transfer_frame({"infodist": 0.8, "sparse": 0.6})
    forward = compare(scores, "infodist", "sparse", AUC, HARD, n_resamples=300)
    assert forward.effect == 1.0 and forward.ci_low == 1.0
    # 5 v 5 replicates: the smallest p there is, whatever the 3 seeds each
    assert forward.p_value == forward.min_p == pytest.approx(1 / math.comb(10, 5))
    assert forward.p_value_reverse == 1.0
    assert (forward.n_targets, forward.n_replicates_better, forward.n_runs_better) == (4, 5, 60)
    assert forward.outcome() == HOLDS
    backward = compare(scores, "sparse", "infodist", AUC, HARD, n_resamples=300)
    assert backward.outcome() == REVERSED


def test_seeds_are_not_units():
    """One replicate each, however many seeds: 1 v 1, never a verdict (results/study's n)."""
    scores = transfer_frame({"infodist": 0.8, "sparse": 0.6}, replicates=1, seeds=6)
    one = compare(scores, "infodist", "sparse", AUC, HARD, n_resamples=300)
    assert one.effect == 1.0 and one.p_value == 0.5 and one.outcome() == UNDECIDED


def test_no_difference_needs_a_ci_inside_the_margin():
    """Two methods with the very same replicate scores: P = 0.5, and with enough replicates
    its CI lies inside 0.5 +- 0.1 (the SE of P at n v n is about sqrt((2n + 1) / 12 n^2))."""

    def tied(replicates: int) -> Comparison:
        a = transfer_frame({"a": 0.7}, replicates=replicates, seeds=1, spread=0.05)
        scores = pd.concat([a, a.assign(method="b")])
        return compare(scores, "a", "b", AUC, HARD[:1], n_resamples=300)

    many = tied(150)
    assert many.effect == 0.5 and many.ci_low >= 0.4 and many.ci_high <= 0.6
    assert many.outcome() == EQUIVALENT
    assert many.outcome(margin=0.01) == UNDECIDED
    assert tied(5).outcome() == UNDECIDED  # too few replicates to show equivalence


def test_a_win_and_a_loss_do_not_make_an_equivalence():
    """a far ahead on key, far behind on box: P averages to 0.5 with a tight CI, but the
    methods are not equivalent on either target."""
    scores = transfer_frame({"a": 0.7, "b": 0.7}, replicates=40, spread=0.02)
    ahead = (scores["method"] == "a") & (scores["target"] == "multiroom_key")
    behind = (scores["method"] == "a") & (scores["target"] == "multiroom_box")
    scores.loc[ahead, "auc"] += 0.5
    scores.loc[behind, "auc"] -= 0.5
    crossed = compare(scores, "a", "b", AUC, HARD[:2], n_resamples=300)
    assert crossed.effect == 0.5 and (crossed.ci_low, crossed.ci_high) == (0.5, 0.5)
    assert (crossed.targets_ci_low, crossed.targets_ci_high) == (0.0, 1.0)
    assert crossed.outcome() == UNDECIDED


def test_lower_is_better_metrics_are_flipped():
    rows = [
        {"method": m, "target": "M1", "replicate": s, "seed": s, VISITS.column: v}
        for m, base in (("infodist", 1.0), ("sparse", 3.0))
        for s, v in enumerate(base + 0.1 * np.arange(4))
    ]
    scores = pd.DataFrame(rows)
    fewer = compare(scores, "infodist", "sparse", VISITS, None, n_resamples=300)
    assert fewer.effect == 1.0
    assert fewer.p_value == pytest.approx(1 / math.comb(8, 4)) and fewer.outcome() == HOLDS
    assert compare(scores, "sparse", "infodist", VISITS, None).outcome() == REVERSED


def test_frames_leave_out_the_targets_nobody_reaches():
    scores = transfer_frame({"a": 0.8, "b": 0.6})
    never = scores["target"].isin(HARD[:2])
    scores.loc[never, "frames_to_threshold"] = np.inf
    scores.loc[never, "reach"] = 0.0
    on_frames = compare(scores, "a", "b", FRAMES, HARD, n_resamples=200)
    assert on_frames.n_targets == 2 and on_frames.effect == 1.0  # not (1 + 1 + 0.5 + 0.5) / 4


def test_missing_methods_are_undecided_not_an_error():
    scores = transfer_frame({"infodist": 0.8})
    missing = compare(scores, "infodist", "sparse", AUC, HARD)
    assert missing.n_targets == 0 and not missing.has_data and missing.outcome() == UNDECIDED


def comparison(effect: float, low: float, high: float, p: float, p_reverse: float) -> Comparison:
    return Comparison(
        "a", "b", AUC, 4, 5, 5, 15, 15, effect, low, high, p, p_reverse, 0.004, low, high
    )


CLAIM = Claim("a beats b and c", (("a", "b"), ("a", "c")), AUC, True, "Fig. 4")


def test_a_claims_p_values_combine_its_comparisons():
    good, weak = comparison(0.9, 0.7, 1.0, 0.01, 0.99), comparison(0.7, 0.55, 0.85, 0.03, 0.9)
    test = ClaimTest(CLAIM, (good, weak), ())
    assert test.p == 0.03  # intersection-union: every comparison must hold
    assert test.p_reverse == pytest.approx(1.0)  # 2 x 0.9, capped
    reversing = comparison(0.2, 0.05, 0.35, 0.99, 0.01)
    assert ClaimTest(CLAIM, (good, reversing), ()).p_reverse == pytest.approx(0.02)
    no_data = comparison(math.nan, math.nan, math.nan, math.nan, math.nan)
    assert math.isnan(ClaimTest(CLAIM, (good, no_data), ()).p)


def test_the_claim_verdict_rule():
    good, weak = comparison(0.9, 0.7, 1.0, 0.01, 0.99), comparison(0.6, 0.45, 0.75, 0.2, 0.8)
    test = ClaimTest(CLAIM, (good, good), ())
    assert test.verdict(0.02, 1.0, 0.05, 0.1) == REPRODUCED
    assert test.verdict(0.06, 1.0, 0.05, 0.1) == UNDECIDED  # the Holm-adjusted p decides
    assert ClaimTest(CLAIM, (good, weak), ()).verdict(0.04, 1.0, 0.05, 0.1) == UNDECIDED
    reversing = comparison(0.2, 0.05, 0.35, 0.99, 0.01)
    assert ClaimTest(CLAIM, (good, reversing), ()).verdict(1.0, 0.03, 0.05, 0.1) == REVERSED
    tied = comparison(0.5, 0.42, 0.58, 0.5, 0.5)
    assert ClaimTest(CLAIM, (tied, tied), ()).verdict(1.0, 1.0, 0.05, 0.1) == NO_DIFFERENCE
    assert ClaimTest(CLAIM, (tied, weak), ()).verdict(1.0, 1.0, 0.05, 0.1) == UNDECIDED
    # frames to 0.9 may veto a reproduction, never decide one
    slower = comparison(0.2, 0.05, 0.35, 0.99, 0.01)
    assert ClaimTest(CLAIM, (good, good), (slower,)).verdict(0.02, 1.0, 0.05, 0.1) == UNDECIDED


def source_run(method: str, seed: int, visits: float, erank: list[float], end: float) -> Run:
    metrics = pd.DataFrame(
        {
            "frames": [1000.0, 2000.0, 3000.0],
            "analysis/offpath_visits_per_step_running": [visits * 2, visits * 1.5, visits],
            "analysis/erank": erank,
        }
    )
    summary = {"method": method, "seed": seed, "stage": "source"}
    summary["feature_rank_end"] = {"frames": 3500, "erank": end, "measured": "end of stage"}
    return Run(path=None, summary=summary, metrics=metrics)


def test_source_scores_are_per_step_visits_and_the_end_of_stage_rank():
    row = source_scores([source_run("sparse", 3, 0.25, [20.0, 8.0, 15.0], 16.5)]).iloc[0]
    assert row[VISITS.column] == 0.25  # the running per-step rate at the stage's end
    assert (row["erank_final"], row["erank_min"]) == (16.5, 8.0)  # the end, not 15 (logged)
    assert (row["target"], row["replicate"]) == (verdicts.SOURCE_TASK, 3)  # a seed is a unit
    without = source_run("sparse", 0, 0.25, [20.0, 8.0, 15.0], 0.0)
    without.summary["feature_rank_end"] = None
    assert source_scores([without]).iloc[0]["erank_final"] == 15.0  # no record: last logged


def test_the_table_holm_corrects_over_the_claims():
    # InfODist far ahead of everyone; the rest tied: only claim 1 and the source claims can
    # be reproduced, and only through their Holm-adjusted p
    levels = {m: 0.6 for m in ("explore", "distill", "sparse", "capacity", "random")}
    scores = transfer_frame({"infodist": 0.9, "infodist_control": 0.6, **levels}, spread=0.05)
    sources = source_scores(
        [
            source_run(m, s, v + 0.01 * s, [r + s] * 3, r + s + 1)
            for m, v, r in (("infodist", 0.1, 25.0), ("sparse", 0.3, 15.0))
            for s in range(6)
        ]
    )
    table = verdict_table(scores, sources, n_resamples=300)
    assert list(table.columns) == list(verdicts.VERDICT_COLUMNS)
    claims = table.groupby("claim", sort=False).first()
    assert list(claims.index) == [c.text for c in verdicts.CLAIMS]
    np.testing.assert_allclose(claims["claim_p_holm"], holm(claims["claim_p"]), equal_nan=True)
    tested = claims["claim_p"].notna()
    assert tested.sum() == 8  # sparse_matched, infodist_paper, dense, sources of 3: no data
    first = verdicts.CLAIMS[0].text
    assert claims.loc[first, "verdict"] == REPRODUCED
    assert claims.loc[first, "claim_p"] == pytest.approx(1 / 252)
    assert claims.loc[first, "claim_p_holm"] > claims.loc[first, "claim_p"]
    assert claims.loc["Sparse > Capacity", "verdict"] in (UNDECIDED, NO_DIFFERENCE)
    visits = "Visitation falls with informative rewards (InfODist below Sparse)"
    assert claims.loc[visits, "verdict"] == REPRODUCED
    assert claims.loc[visits, "metric"] == VISITS.label
    dense = [c.text for c in verdicts.CLAIMS if ("sparse", "dense") in c.pairs][0]
    assert claims.loc[dense, "verdict"] == UNDECIDED  # no dense runs
    assert set(table["margin"]) == {verdicts.MARGIN} and set(table["alpha"]) == {0.05}
    # each row carries both one-sided p-values
    row = table[(table["claim"] == first) & (table["worse"] == "sparse")].iloc[0]
    assert (row["p_value"], row["p_value_reverse"]) == (pytest.approx(1 / 252), 1.0)


def test_every_added_comparison_is_claimed():
    pairs = {pair for claim in verdicts.CLAIMS if claim.transfer for pair in claim.pairs}
    for baseline in ("sparse_matched", "infodist_paper", "infodist_control"):
        assert ("infodist", baseline) in pairs
    assert ERANK_FINAL.label == "effective rank at the end of the stage"
