"""study2's design as data: methods, targets, replicates, seeds and the ordered steps of runs.

One module holds it so that the driver (``scripts/study2.py``), the cost estimate
(``scripts/study2_cost.py``) and results/study2/PLAN.md cannot disagree: PLAN.md quotes these
numbers, the driver runs exactly ``steps()``, the estimate counts exactly the same runs.

A *step* is one ``python -m infodist.train`` multirun (a sitting stops only between steps):
a replicate's source stages, or one (replicate, target)'s transfers of every method, or a
replicate's robustness runs. Steps are replicate-major (every method's replicate 0 first, its
robustness runs last), so a study stopped early is still a complete, smaller study of the
first replicates, and a replicate's steps all find its sources in the stage cache unless a
sitting ended inside the replicate (the next, on a fresh machine, retrains them once).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

#: Transfer methods (issue 29, item 3); random has no source stage.
METHODS = (
    "sparse",
    "sparse_matched",
    "infodist",
    "infodist_paper",
    "infodist_control",
    "explore",
    "distill",
    "capacity",
    "random",
)
#: Source stages only: the dense-noise feature-rank claim (Fig. 5b) needs them, no transfer.
SOURCE_ONLY = ("dense",)
#: Order of a replicate's source jobs (2 at a time): InfODist first trains the replicate's
#: three teachers, so explore and the InfODist variants, which need the same teachers, start
#: after it and never wait on a teacher's lock; sparse_matched, the longest, beside it.
SOURCE_ORDER = (
    "infodist",
    "sparse_matched",
    "explore",
    "infodist_paper",
    "infodist_control",
    "sparse",
    "distill",
    "capacity",
    "dense",
)
HARD_TARGETS = ("multiroom_key", "multiroom_box", "multiroom_lava", "multiroom_n3_lava")
EASY_TARGETS = ("multiroom_n3", "multiroom_ball")
#: Independent best-of-3 source selections per method (source seeds 3r .. 3r + 2).
REPLICATES = 8
#: Source seeds per replicate (``curriculum.source_seeds``) and the stride of every seed
#: block: replicate r's source seeds and its transfer seeds are both 3r .. 3r + 2.
SEED_BLOCK = 3
#: Transfer seeds per replicate: hard targets (the issue's >= 3; 2 is the cost fallback,
#: PLAN.md section 8), easy targets.
HARD_SEEDS = 3
EASY_SEEDS = 1
#: Source-stage budgets (conf/curriculum/study.yaml's source_frames; a method's own
#: source_frames: conf/method/sparse_matched.yaml).
SOURCE_BUDGET = 200_000
SOURCE_FRAMES = {"sparse_matched": 425_984}
#: The robustness check (PLAN.md): the transfer's entropy coefficient at a second value for
#: sparse and infodist on lava (the first value, 0.01, is the main study's own runs).
ROBUSTNESS_METHODS = ("sparse", "infodist")
ROBUSTNESS_TARGET = "multiroom_lava"
ROBUSTNESS_ENTROPY = 0.001
#: The source env and the seeds the pilot uses (replicate 99: seeds 297-299, disjoint from
#: every study seed, so no pilot run is a study run or a study source).
PILOT_REPLICATE = 99


@dataclass(frozen=True)
class Run:
    """One training run the study needs: a transfer, or (target None) a source selection."""

    method: str
    target: str | None
    replicate: int
    seed: int
    entropy_coef: float | None = None  # set on robustness runs only


@dataclass(frozen=True)
class Step:
    """One multirun: its kind (sources | transfers | robustness), replicate, target, runs."""

    kind: str
    replicate: int
    target: str | None
    runs: tuple[Run, ...] = field(default_factory=tuple)

    @property
    def name(self) -> str:
        where = f"/{self.target}" if self.target else ""
        return f"r{self.replicate} {self.kind}{where}"


def source_seeds(replicate: int) -> list[int]:
    """Replicate r's source seeds (infodist.stages.curriculum.source_seeds): 3r .. 3r + 2."""
    return [SEED_BLOCK * replicate + s for s in range(SEED_BLOCK)]


def transfer_seeds(replicate: int, target: str, hard_seeds: int = HARD_SEEDS) -> list[int]:
    """Replicate r's transfer seeds on a target: 3r .. 3r + n - 1 (hard: 3r, 3r + 1, 3r + 2;
    easy: 3r), distinct across replicates: each replicate is an independent draw of layouts
    and action noise too, not only of its source. The stride stays 3 at the 2-seed fallback,
    whose seeds (3r, 3r + 1) are then the design's first two."""
    n = hard_seeds if target in HARD_TARGETS else EASY_SEEDS
    assert n <= SEED_BLOCK, "a replicate's seeds must not reach the next replicate's"
    return [SEED_BLOCK * replicate + s for s in range(n)]


def source_budget(method: str) -> int:
    """Frames ``method``'s source stage is given (each seed trains whole batches past it)."""
    return SOURCE_FRAMES.get(method, SOURCE_BUDGET)


def source_step(replicate: int, methods: Iterable[str]) -> Step:
    """Replicate r's source jobs of ``methods``, in SOURCE_ORDER. A source step's runs stand
    for its jobs (method, replicate), each training the replicate's 3 source seeds; the
    run's seed is the job's own (3r), which the source stage does not use."""
    chosen = set(methods)
    runs = tuple(
        Run(m, None, replicate, SEED_BLOCK * replicate) for m in SOURCE_ORDER if m in chosen
    )
    return Step("sources", replicate, None, runs)


def steps(replicates: int = REPLICATES, hard_seeds: int = HARD_SEEDS) -> list[Step]:
    """Every step of the study, in the order the driver runs them."""
    out: list[Step] = []
    for r in range(replicates):
        out.append(source_step(r, SOURCE_ORDER))
        for target in (*HARD_TARGETS, *EASY_TARGETS):
            seeds = transfer_seeds(r, target, hard_seeds)
            runs = tuple(Run(m, target, r, s) for m in METHODS for s in seeds)
            out.append(Step("transfers", r, target, runs))
        # The robustness runs close the replicate's block, while its sources are in this
        # machine's cache; last of all, a fresh machine would retrain every replicate's
        # sparse and infodist sources for them (~0.35 h each, batched).
        seeds = transfer_seeds(r, ROBUSTNESS_TARGET, hard_seeds)
        runs = tuple(
            Run(m, ROBUSTNESS_TARGET, r, s, ROBUSTNESS_ENTROPY)
            for m in ROBUSTNESS_METHODS
            for s in seeds
        )
        out.append(Step("robustness", r, ROBUSTNESS_TARGET, runs))
    return out


def population_size(n_runs: int, workers: int = 2, largest: int = 9) -> int:
    """The launcher's population size that splits a step's runs evenly over the workers
    (18 runs on 2 workers: 9 and 9; 27: 7, 7, 7, 6, not 8, 8, 8, 3). The bench measured
    populations of 8; 9 is as large."""
    rounds = -(-n_runs // (workers * largest))
    return max(1, -(-n_runs // (workers * rounds)))
