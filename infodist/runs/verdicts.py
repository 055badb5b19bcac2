"""The paper's claims, each decided from the runs by one stated rule, the replicate the unit.

A claim is a set of pairwise comparisons "X beats Y on metric M" (Fig. 4's ordering of the
methods on the targets; Fig. 5's visitation and feature rank of the source stages). Each
comparison gets its effect size, the probability of improvement P(X > Y) between replicates
(``infodist.runs.hierarchical``: per target, then the mean over the targets, so no target is
dropped), its hierarchical-bootstrap 95% CI, and two one-sided replicate-level permutation
p-values: ``p_value`` for X > Y and ``p_value_reverse`` for Y > X. Transfer comparisons are
decided on AUC over the budget over the hard targets, and checked on frames to 0.9 (as
``reach``, on the targets where either method's runs reached 0.9 at all). Source-stage
comparisons take each source seed as its own unit (each trained independently).

A claim's p-values combine its k comparisons:

* ``claim_p`` = the largest ``p_value``: the claim says *every* comparison holds, so it is an
  intersection-union test (Berger 1982), valid at level alpha without a within-claim correction;
* ``claim_p_reverse`` = min(1, k x the smallest ``p_value_reverse``): the claim is reversed when
  *any* comparison is, a union of k tests, Bonferroni-corrected within the claim.

The family is the claims (those with data on every comparison; one without is undecided and
not counted): Holm's step-down adjustment over ``claim_p``, and separately over
``claim_p_reverse`` (``claim_p_holm``, ``claim_p_reverse_holm``), each at ``ALPHA``. Verdicts:

* **reproduced**: ``claim_p_holm`` <= alpha, every comparison's CI above 0.5, and no transfer
  comparison vetoed by frames to 0.9 (its reverse p <= alpha with its CI below 0.5);
* **reversed**: ``claim_p_reverse_holm`` <= alpha and the comparison behind it has its CI
  below 0.5;
* **no difference**: every comparison's CI inside 0.5 +- ``margin``, over the targets and on
  each of them (``targets_ci_low``, ``targets_ci_high``: a win on one target and a loss on
  another average to 0.5 without being equivalent); the margin is an equivalence margin on P,
  recorded in the table; not a significance test, so not corrected;
* **undecided**: anything else, including a claim without data.

Each row also says what one comparison shows alone (``outcome``: holds / reversed /
equivalent / undecided, by the same rule at the comparison's unadjusted p-values) and the
smallest p its permutation test can give (``min_p``: 1 / C(n + m, n) for n v m replicates). The
rule is fixed before the numbers are read, and every number behind a verdict is in the table,
so a reader can apply another.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from infodist.runs.files import ERANK
from infodist.runs.hierarchical import design, holm, improvement_with_ci, permutation_test
from infodist.runs.provenance import VISITS_PER_STEP
from infodist.runs.read import Run
from infodist.runs.scores import BOOTSTRAP_SEED, N_RESAMPLES
from infodist.runs.tables import HARD_TARGETS, curve, informative_targets

ALPHA = 0.05
#: Equivalence margin on P(X > Y): within 0.5 +- this, a difference too small to matter.
MARGIN = 0.1
SOURCE_TASK = "M1"

HOLDS, REVERSED, EQUIVALENT, UNDECIDED = "holds", "reversed", "equivalent", "undecided"
REPRODUCED, NO_DIFFERENCE = "reproduced", "no difference"


@dataclass(frozen=True)
class Metric:
    """A per-run score the comparisons read: its column and whether higher is better."""

    column: str
    higher_is_better: bool
    label: str


AUC = Metric("auc", True, "transfer AUC over the budget")
FRAMES = Metric("reach", True, "frames to 0.9 (budget share left after reaching it)")
VISITS = Metric("offpath_visits_per_step", False, "off-path visits per step, whole stage")
ERANK_FINAL = Metric("erank_final", True, "effective rank at the end of the stage")
ERANK_MIN = Metric("erank_min", True, "lowest effective rank during the stage")


@dataclass(frozen=True)
class Claim:
    """One of the paper's claims: all of ``pairs`` (better, worse) must hold on ``metric``."""

    text: str
    pairs: tuple[tuple[str, str], ...]
    metric: Metric
    #: Transfer claims: decided on AUC, checked on frames to 0.9. Source claims: one metric.
    transfer: bool
    where: str


CLAIMS = (
    Claim(
        "InfODist best on the hard targets",
        tuple(("infodist", b) for b in ("explore", "distill", "sparse", "capacity", "random")),
        AUC,
        True,
        "Fig. 4",
    ),
    Claim(
        "Explore next (beats Distill, Sparse, Capacity)",
        (("explore", "distill"), ("explore", "sparse"), ("explore", "capacity")),
        AUC,
        True,
        "Fig. 4",
    ),
    Claim(
        "Distill next (beats Sparse, Capacity)",
        (("distill", "sparse"), ("distill", "capacity")),
        AUC,
        True,
        "Fig. 4",
    ),
    Claim("Sparse > Capacity", (("sparse", "capacity"),), AUC, True, "Fig. 4"),
    Claim(
        "(added) InfODist's learned reward beats the constant-f control",
        (("infodist", "infodist_control"),),
        AUC,
        True,
        "Fig. 4",
    ),
    Claim(
        "(added) InfODist beats Sparse given as many source-stage env frames "
        "(sparse_matched: its teacher's frames included)",
        (("infodist", "sparse_matched"),),
        AUC,
        True,
        "Fig. 4",
    ),
    Claim(
        "(added) this repository's InfODist beats the paper's setting (infodist_paper)",
        (("infodist", "infodist_paper"),),
        AUC,
        True,
        "Fig. 4",
    ),
    Claim(
        "Visitation falls with informative rewards (InfODist below Sparse)",
        (("infodist", "sparse"),),
        VISITS,
        False,
        "Fig. 5a",
    ),
    Claim(
        "(added) the learned reward, not the shaping's form, lowers visitation (InfODist "
        "below the constant-f control)",
        (("infodist", "infodist_control"),),
        VISITS,
        False,
        "Fig. 5a",
    ),
    Claim(
        "InfODist keeps a higher feature rank than Sparse after training",
        (("infodist", "sparse"),),
        ERANK_FINAL,
        False,
        "Fig. 5b",
    ),
    Claim(
        "InfODist's reward limits the early rank drop (its lowest rank above Sparse's)",
        (("infodist", "sparse"),),
        ERANK_MIN,
        False,
        "Fig. 5b",
    ),
    Claim(
        "Capacity avoids rank collapse (its lowest rank above Sparse's)",
        (("capacity", "sparse"),),
        ERANK_MIN,
        False,
        "Fig. 5b",
    ),
    Claim(
        "(added) the rank gain is the learned reward's (InfODist's final rank above the "
        "constant-f control's)",
        (("infodist", "infodist_control"),),
        ERANK_FINAL,
        False,
        "Fig. 5b",
    ),
    Claim(
        "A dense noise reward does not raise the rank (Sparse's final rank above Dense's)",
        (("sparse", "dense"),),
        ERANK_FINAL,
        False,
        "Fig. 5b",
    ),
)


def end_rank(run: Run) -> float:
    """The effective rank at the end of the stage (``feature_rank_end``, the final
    checkpoint's record where there is one), else the last logged value."""
    record = run.summary.get("feature_rank_end") or {}
    if record.get("erank") is not None:
        return float(record["erank"])
    _, erank = curve(run.metrics, ERANK)
    return float(erank[-1]) if erank.size else math.nan


def source_scores(sources: Iterable[Run]) -> pd.DataFrame:
    """One row per source run: off-path visits per step over its whole stage, its effective
    rank at the end of the stage and its lowest (NaN where not logged). Each source seed is
    its own unit (``replicate`` = its seed) on the one task ``M1``."""
    rows = []
    for run in sources:
        _, per_step = curve(run.metrics, VISITS_PER_STEP)
        _, erank = curve(run.metrics, ERANK)
        final = end_rank(run)
        lowest = np.concatenate([erank, [final]]) if not math.isnan(final) else erank
        rows.append(
            {
                "method": run.method,
                "target": SOURCE_TASK,
                "replicate": run.seed,
                "seed": run.seed,
                VISITS.column: float(per_step[-1]) if per_step.size else math.nan,
                ERANK_FINAL.column: final,
                ERANK_MIN.column: float(lowest.min()) if lowest.size else math.nan,
            }
        )
    columns = ["method", "target", "replicate", "seed", VISITS.column, ERANK_FINAL.column]
    return pd.DataFrame(rows, columns=[*columns, ERANK_MIN.column])


@dataclass(frozen=True)
class Comparison:
    better: str
    worse: str
    metric: Metric
    n_targets: int
    n_replicates_better: int
    n_replicates_worse: int
    n_runs_better: int
    n_runs_worse: int
    effect: float
    ci_low: float
    ci_high: float
    p_value: float
    p_value_reverse: float
    min_p: float
    #: The widest the per-target CIs reach: the lowest lower end, the highest upper end.
    targets_ci_low: float
    targets_ci_high: float

    @property
    def has_data(self) -> bool:
        return self.n_targets > 0 and not math.isnan(self.effect)

    def holds(self, alpha: float = ALPHA) -> bool:
        return self.has_data and self.ci_low > 0.5 and self.p_value <= alpha

    def reversed(self, alpha: float = ALPHA) -> bool:
        return self.has_data and self.ci_high < 0.5 and self.p_value_reverse <= alpha

    def equivalent(self, margin: float = MARGIN) -> bool:
        """The CI of the effect inside 0.5 +- ``margin``, over the targets and on each: a mean
        P of 0.5 from a win on one target and a loss on another is no equivalence."""
        low, high = min(self.ci_low, self.targets_ci_low), max(self.ci_high, self.targets_ci_high)
        return self.has_data and 0.5 - margin <= low and high <= 0.5 + margin

    def outcome(self, alpha: float = ALPHA, margin: float = MARGIN) -> str:
        """What this comparison shows alone, at its unadjusted p-values."""
        if self.holds(alpha):
            return HOLDS
        if self.reversed(alpha):
            return REVERSED
        return EQUIVALENT if self.equivalent(margin) else UNDECIDED


def compare(
    scores: pd.DataFrame,
    better: str,
    worse: str,
    metric: Metric,
    targets: Sequence[str] | None = None,
    n_resamples: int = N_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> Comparison:
    """P(``better`` > ``worse``) on ``metric`` over ``targets`` (all shared ones if None),
    replicates the unit; frames to 0.9 only where either method reached 0.9."""
    if metric is FRAMES:
        informative = informative_targets(scores, (better, worse), "frames_to_threshold")
        targets = [t for t in (targets or informative) if t in informative]
    sign = 1.0 if metric.higher_is_better else -1.0
    x, y = (design(scores, m, metric.column, targets, sign) for m in (better, worse))
    shared = sorted(set(x) & set(y))
    per_target, (effect, low, high) = improvement_with_ci(x, y, shared, n_resamples, seed)
    lows, highs = [v[1] for v in per_target.values()], [v[2] for v in per_target.values()]
    p_value, p_reverse, min_p = permutation_test(x, y, shared, seed=seed)
    return Comparison(
        better=better,
        worse=worse,
        metric=metric,
        n_targets=len(shared),
        n_replicates_better=len({r for t in shared for r in x[t]}),
        n_replicates_worse=len({r for t in shared for r in y[t]}),
        n_runs_better=sum(v.size for t in shared for v in x[t].values()),
        n_runs_worse=sum(v.size for t in shared for v in y[t].values()),
        effect=effect,
        ci_low=low,
        ci_high=high,
        p_value=p_value,
        p_value_reverse=p_reverse,
        min_p=min_p,
        targets_ci_low=min(lows, default=math.nan),
        targets_ci_high=max(highs, default=math.nan),
    )


@dataclass(frozen=True)
class ClaimTest:
    """A claim's comparisons on its deciding metric, the frames checks, its p-values."""

    claim: Claim
    deciding: tuple[Comparison, ...]
    checks: tuple[Comparison, ...]

    @property
    def p(self) -> float:
        """Intersection-union: the largest comparison p (NaN if one has no data)."""
        if not self.deciding or not all(c.has_data for c in self.deciding):
            return math.nan
        return max(c.p_value for c in self.deciding)

    @property
    def p_reverse(self) -> float:
        """Union of k reversals: Bonferroni over the comparisons with data."""
        tested = [c.p_value_reverse for c in self.deciding if c.has_data]
        if not tested or math.isnan(self.p):
            return math.nan
        return min(1.0, len(self.deciding) * min(tested))

    def verdict(self, p_holm: float, p_reverse_holm: float, alpha: float, margin: float) -> str:
        """The module docstring's rule."""
        if math.isnan(self.p):
            return UNDECIDED
        vetoed = any(c.reversed(alpha) for c in self.checks)
        if p_holm <= alpha and all(c.ci_low > 0.5 for c in self.deciding) and not vetoed:
            return REPRODUCED
        behind = min(self.deciding, key=lambda c: c.p_value_reverse)
        if p_reverse_holm <= alpha and behind.ci_high < 0.5:
            return REVERSED
        if all(c.equivalent(margin) for c in self.deciding):
            return NO_DIFFERENCE
        return UNDECIDED


def run_claim(
    claim: Claim,
    transfer: pd.DataFrame,
    sources: pd.DataFrame,
    targets: Sequence[str],
    n_resamples: int,
    seed: int,
) -> ClaimTest:
    deciding, checks = [], []
    for better, worse in claim.pairs:
        if claim.transfer:
            deciding.append(compare(transfer, better, worse, AUC, targets, n_resamples, seed))
            checks.append(compare(transfer, better, worse, FRAMES, targets, n_resamples, seed))
        else:
            deciding.append(compare(sources, better, worse, claim.metric, None, n_resamples, seed))
    return ClaimTest(claim, tuple(deciding), tuple(checks))


VERDICT_COLUMNS = (
    "claim",
    "verdict",
    "where",
    "better",
    "worse",
    "metric",
    "tasks",
    "n_replicates_better",
    "n_replicates_worse",
    "n_runs_better",
    "n_runs_worse",
    "effect",
    "ci_low",
    "ci_high",
    "p_value",
    "p_value_reverse",
    "targets_ci_low",
    "targets_ci_high",
    "min_p",
    "outcome",
    "claim_p",
    "claim_p_holm",
    "claim_p_reverse",
    "claim_p_reverse_holm",
    "alpha",
    "margin",
)


def verdict_table(
    transfer: pd.DataFrame,
    sources: pd.DataFrame,
    targets: Sequence[str] = HARD_TARGETS,
    n_resamples: int = N_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
    alpha: float = ALPHA,
    margin: float = MARGIN,
) -> pd.DataFrame:
    """One row per (claim, comparison, metric) with the claim's verdict and p-values repeated
    on each. ``transfer``: ``tables.transfer_scores``; ``sources``: ``source_scores``.
    Transfer comparisons are over ``targets`` (the hard ones by default)."""
    tests = [run_claim(c, transfer, sources, targets, n_resamples, seed) for c in CLAIMS]
    p_holm = holm([t.p for t in tests])
    p_reverse_holm = holm([t.p_reverse for t in tests])
    rows = []
    for test, adjusted, adjusted_reverse in zip(tests, p_holm, p_reverse_holm, strict=True):
        verdict = test.verdict(adjusted, adjusted_reverse, alpha, margin)
        paired = zip(test.deciding, test.checks or [None] * len(test.deciding), strict=True)
        for deciding, check in paired:
            for comparison in (deciding, check):
                if comparison is None:
                    continue
                rows.append(
                    {
                        "claim": test.claim.text,
                        "verdict": verdict,
                        "where": test.claim.where,
                        "better": comparison.better,
                        "worse": comparison.worse,
                        "metric": comparison.metric.label,
                        "tasks": comparison.n_targets,
                        "n_replicates_better": comparison.n_replicates_better,
                        "n_replicates_worse": comparison.n_replicates_worse,
                        "n_runs_better": comparison.n_runs_better,
                        "n_runs_worse": comparison.n_runs_worse,
                        "effect": comparison.effect,
                        "ci_low": comparison.ci_low,
                        "ci_high": comparison.ci_high,
                        "p_value": comparison.p_value,
                        "p_value_reverse": comparison.p_value_reverse,
                        "targets_ci_low": comparison.targets_ci_low,
                        "targets_ci_high": comparison.targets_ci_high,
                        "min_p": comparison.min_p,
                        "outcome": comparison.outcome(alpha, margin),
                        "claim_p": test.p,
                        "claim_p_holm": adjusted,
                        "claim_p_reverse": test.p_reverse,
                        "claim_p_reverse_holm": adjusted_reverse,
                        "alpha": alpha,
                        "margin": margin,
                    }
                )
    return pd.DataFrame(rows, columns=list(VERDICT_COLUMNS))
