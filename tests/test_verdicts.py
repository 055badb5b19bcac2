"""The claim-by-claim verdicts: the fixed rule on synthetic scores whose answer is known."""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
import pytest

from infodist.runs import verdicts
from infodist.runs.read import Run
from infodist.runs.verdicts import (
    AUC,
    CONTRADICTED,
    ERANK_FINAL,
    HOLDS,
    NOT_REPRODUCED,
    REPRODUCED,
    UNDECIDED,
    VISITS_MEAN,
    claim_verdict,
    compare,
    source_scores,
    transfer_outcome,
    verdict_table,
)

HARD = verdicts.HARD_TARGETS


def transfer_frame(levels: dict[str, float], seeds: int = 5, spread: float = 0.02) -> pd.DataFrame:
    """Per method a level: AUC = level + seed noise on every hard target; frames to 0.9
    fall with the level (inf below 0.5: never reached)."""
    rng = np.random.default_rng(0)
    rows = []
    for (method, level), target, seed in itertools.product(levels.items(), HARD, range(seeds)):
        value = level + spread * rng.standard_normal()
        rows.append(
            {
                "method": method,
                "target": target,
                "seed": seed,
                "auc": value,
                "final_success": value,
                "frames_to_threshold": np.inf if value < 0.5 else 1e6 * (1 - value),
            }
        )
    return pd.DataFrame(rows)


def test_a_clear_difference_holds_and_its_reverse_is_contradicted():
    scores = transfer_frame({"infodist": 0.8, "sparse": 0.6})
    forward = compare(scores, "infodist", "sparse", AUC, HARD, n_resamples=300)
    assert forward.p == 1.0 and forward.ci_low == 1.0 and forward.p_value < 0.01
    assert (forward.n_targets, forward.n_better, forward.n_worse) == (4, 20, 20)
    assert forward.outcome == HOLDS
    assert compare(scores, "sparse", "infodist", AUC, HARD, n_resamples=300).outcome == CONTRADICTED


def test_no_difference_is_undecided():
    scores = transfer_frame({"infodist": 0.7, "sparse": 0.7}, spread=0.05)
    assert compare(scores, "infodist", "sparse", AUC, HARD, n_resamples=300).outcome == UNDECIDED


def test_lower_is_better_metrics_are_flipped():
    rows = [
        {"method": m, "target": "M1", "seed": s, VISITS_MEAN.column: v}
        for m, base in (("infodist", 1.0), ("sparse", 3.0))
        for s, v in enumerate(base + np.array([0.0, 0.1, 0.2]))
    ]
    scores = pd.DataFrame(rows)
    fewer = compare(scores, "infodist", "sparse", VISITS_MEAN, None, n_resamples=300)
    assert fewer.p == 1.0
    # 3 vs 3 on one task: the smallest p there is, 1 / C(6, 3), is exactly ALPHA
    assert fewer.p_value == pytest.approx(0.05) and fewer.outcome == HOLDS
    assert compare(scores, "sparse", "infodist", VISITS_MEAN, None).outcome == CONTRADICTED


def test_a_tight_ci_of_few_seeds_is_not_enough():
    # 2 vs 2 complete separation: the bootstrap CI collapses to [1, 1], but p = 1/6
    rows = [
        {"method": m, "target": "M1", "seed": s, ERANK_FINAL.column: base + s}
        for m, base in (("infodist", 20.0), ("sparse", 10.0))
        for s in range(2)
    ]
    two = compare(pd.DataFrame(rows), "infodist", "sparse", ERANK_FINAL, None, n_resamples=300)
    assert (two.ci_low, two.ci_high) == (1.0, 1.0)
    assert two.p_value == pytest.approx(1 / 6)
    assert two.outcome == UNDECIDED


def test_missing_methods_are_undecided_not_an_error():
    scores = transfer_frame({"infodist": 0.8})
    missing = compare(scores, "infodist", "sparse", AUC, HARD)
    assert missing.n_targets == 0 and missing.outcome == UNDECIDED


def test_frames_to_threshold_can_veto_but_not_decide():
    good, bad, flat = (
        compare(transfer_frame(levels), "a", "b", AUC, HARD, n_resamples=200)
        for levels in ({"a": 0.8, "b": 0.6}, {"a": 0.6, "b": 0.8}, {"a": 0.7, "b": 0.7})
    )
    assert (good.outcome, bad.outcome) == (HOLDS, CONTRADICTED)
    assert transfer_outcome(good, flat) == HOLDS
    assert transfer_outcome(good, bad) == UNDECIDED  # AUC holds, frames contradict: veto
    assert transfer_outcome(flat, good) == UNDECIDED  # frames alone never decide
    assert transfer_outcome(bad, flat) == CONTRADICTED
    assert transfer_outcome(bad, good) == UNDECIDED


def test_claim_verdict_rule():
    assert claim_verdict([HOLDS, HOLDS]) == REPRODUCED
    assert claim_verdict([HOLDS, UNDECIDED]) == UNDECIDED
    assert claim_verdict([HOLDS, CONTRADICTED]) == NOT_REPRODUCED
    assert claim_verdict([UNDECIDED, CONTRADICTED]) == NOT_REPRODUCED
    assert claim_verdict([]) == UNDECIDED


def source_run(method: str, seed: int, visits: list[float], erank: list[float]) -> Run:
    metrics = pd.DataFrame(
        {
            "frames": [1000.0, 2000.0, 3000.0],
            "analysis/offpath_visits_running": visits,
            "analysis/erank": erank,
        }
    )
    return Run(
        path=None, summary={"method": method, "seed": seed, "stage": "source"}, metrics=metrics
    )


def test_source_scores_are_the_stage_mean_and_the_rank_extremes():
    row = source_scores([source_run("sparse", 0, [1.0, 3.0, 5.0], [20.0, 8.0, 15.0])]).iloc[0]
    assert row[VISITS_MEAN.column] == pytest.approx(3.0)  # trapezoid mean over the stage
    assert (row["erank_final"], row["erank_min"]) == (15.0, 8.0)
    assert row["target"] == verdicts.SOURCE_TASK


def test_the_table_decides_each_claim_from_its_own_comparisons():
    # InfODist far ahead of everyone; the rest tied: only claim 1 can be reproduced
    levels = {m: 0.6 for m in ("explore", "distill", "sparse", "capacity", "random")}
    scores = transfer_frame({"infodist": 0.9, "infodist_control": 0.6, **levels}, spread=0.05)
    sources = source_scores(
        [
            source_run(m, s, [v + 0.1 * s] * 3, [r + s] * 3)
            for m, v, r in (("infodist", 1.0, 25.0), ("sparse", 3.0, 15.0))
            for s in range(3)
        ]
    )
    table = verdict_table(scores, sources, n_resamples=300)
    verdict = table.groupby("claim", sort=False)["verdict"].first()
    assert list(verdict.index) == [c.text for c in verdicts.CLAIMS]
    first = verdicts.CLAIMS[0].text
    assert verdict[first] == REPRODUCED
    assert (table[table["claim"] == first]["outcome"] == HOLDS).sum() >= 5  # AUC rows
    assert verdict["Sparse > Capacity"] == UNDECIDED
    visits = "Visitation falls with informative rewards (InfODist below Sparse)"
    assert verdict[visits] == REPRODUCED
    dense = [c.text for c in verdicts.CLAIMS if ("sparse", "dense") in c.pairs][0]
    assert verdict[dense] == UNDECIDED  # no dense runs
