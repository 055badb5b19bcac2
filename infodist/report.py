"""Figures and tables of a finished experiment: ``python -m infodist.report DIR [--out OUTDIR]``.

``DIR`` is one run dir or a Hydra multirun dir (any depth). Runs are found by their
``summary.json``; source runs also through the ``source_run`` paths of transfer runs and
the curriculum's ``sources.json`` lists (they live in the shared stage cache).
``OUTDIR`` (default ``DIR/report``) receives:

* ``transfer.png`` (paper Fig. 4): greedy success vs transfer frames, a panel per target,
  mean line and min-max envelope over transfer seeds per method; ``transfer_ci.png`` the same
  with the mean's 95% percentile-bootstrap CI over seeds as the band;
* ``visitation.png`` (Fig. 5a): off-path visits of a room-1 square during source training;
* ``feature_rank.png`` (Fig. 5b): effective (and stable) rank of the value net's
  penultimate layer during source training;
* ``reward_quality.png``: how informative InfODist's learned reward is during source training
  (sign agreement, Spearman, argmax-optimal against exact distances, uniform and on the
  student's own path; ``infodist.analysis.reward_quality``);
* ``jsrl_guide.png``: JSRL's guide share of frames and of successes, and its horizon, during
  source training (the Explore baseline's roll-in);
* ``results.csv`` / ``results.md``: per (method, target) final success, AUC over the budget and
  frames to 0.9 (mean, min, max over runs), and the IQM over replicates with its
  hierarchical-bootstrap 95% CI; per method the mean over targets of those IQMs (``all``, and
  ``hard`` when the runs also hold easy targets), which no target can drop out of;
* ``improvement.csv`` (and tables in ``results.md``): P(X > Y) between replicates for every
  ordered pair of methods, per target and over the targets, on AUC, frames to greedy 0.9 and
  final success, with hierarchical-bootstrap CIs; ``improvement.png`` the AUC matrices, a heat
  map per target;
* in ``results.md``, how the transfers start: the policy's entropy at the first target update,
  its zero-shot greedy success and its training success over the first 50k target frames;
* ``verdicts.csv`` (and a section in ``results.md``): each of the paper's claims decided by
  the fixed rule of ``infodist.runs.verdicts`` (reproduced / reversed / no difference /
  undecided, Holm-corrected over the claims), with every comparison's effect, CI and p-values
  both ways behind it.

The unit of every statistic is the *replicate* (``curriculum.replicate``: one independent
selection of a method's best source seed, transferred with several seeds), resampled by a
hierarchical bootstrap and permuted by the tests (``infodist.runs.hierarchical``). This is the
behaviour for every input: runs written before replicates existed (results/study) are all
replicate 0, so each method there is one replicate and no comparison can be decided, which is
what one source checkpoint per method can show. Before any number, the runs are checked
(``infodist.runs.checks``): incomplete runs, duplicates and cells mixing configurations are
refused, every one named; a NaN evaluation is scored as a failure. ``DIR`` may also be the
compact export of ``python -m infodist.runs.export`` (results/study2/runs), from which the
same CSVs and figures come out byte for byte.

Only numpy, pandas, matplotlib (Agg) and PyYAML (a raw run's Hydra config): it runs anywhere
the results were copied to, and reads files only (no checkpoint is loaded, nothing of the
training code imported). Episode GIFs
of each (method, target)'s best transferred seed are a command of their own, ``python -m
infodist.visualize --best-of DIR``; ``results.md`` links the ones it finds in ``OUTDIR/gifs``.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from infodist.cli import Command, Option, description_of
from infodist.runs.checks import refuse_unscorable
from infodist.runs.figures import (
    JSRL_GUIDE,
    REWARD_QUALITY,
    VISITS,
    plot_improvement,
    plot_source_metric,
    plot_transfer,
)
from infodist.runs.files import (
    ERANK,
    SRANK,
    SUMMARY_NAME,
)
from infodist.runs.markdown import write_markdown
from infodist.runs.provenance import (
    VISITS_PER_STEP,
    annotate,
    note_rank_records,
    note_unconfigured,
)
from infodist.runs.read import (
    GIF_DIRNAME,
    REPORT_DIRNAME,
    NoRunsError,
    collect_runs,
    note,
    split_runs,
)
from infodist.runs.scores import (
    BOOTSTRAP_SEED,
    N_RESAMPLES,
)
from infodist.runs.tables import (
    improvement_table,
    results_table,
    source_stage_table,
    start_tables,
    transfer_scores,
)
from infodist.runs.verdicts import MARGIN, source_scores, verdict_table

OUTPUT_NAMES = (
    "transfer.png",
    "transfer_ci.png",
    "improvement.png",
    "visitation.png",
    "feature_rank.png",
    "reward_quality.png",
    "jsrl_guide.png",
    "results.csv",
    "improvement.csv",
    "verdicts.csv",
    "results.md",
)


def remove_stale(out: Path, written: Iterable[str]) -> None:
    """Drop outputs of an earlier report that this one did not rewrite."""
    for name in set(OUTPUT_NAMES) - set(written):
        (out / name).unlink(missing_ok=True)


def make_report(
    root: Path,
    out: Path,
    n_resamples: int = N_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
    margin: float = MARGIN,
) -> list[Path]:
    """Write every output the runs under ``root`` allow into ``out``; returns their paths."""
    runs = collect_runs(root)
    if not runs:
        raise NoRunsError(f"no runs ({SUMMARY_NAME}) found under {root}")
    transfer, sources = split_runs(annotate(runs, root))
    refuse_unscorable(transfer, sources)
    note_unconfigured([*transfer, *sources])
    note_rank_records(sources)
    out.mkdir(parents=True, exist_ok=True)
    written: list[str] = []
    table = improvement = None
    scores = transfer_scores(transfer)
    if transfer:
        plot_transfer(transfer, out / "transfer.png")
        plot_transfer(transfer, out / "transfer_ci.png", band="ci")
        table = results_table(scores, n_resamples, seed)
        table.to_csv(out / "results.csv", index=False, float_format="%.6g")
        written += ["transfer.png", "transfer_ci.png", "results.csv"]
        improvement = improvement_table(scores, n_resamples=n_resamples, seed=seed)
        if len(improvement):
            improvement.to_csv(out / "improvement.csv", index=False, float_format="%.6g")
            written.append("improvement.csv")
            if plot_improvement(improvement, out / "improvement.png"):
                written.append("improvement.png")
    else:
        note("no transfer runs: skipping transfer.png and results.csv")
    if not sources:
        note("no source runs: skipping visitation.png and feature_rank.png")
    else:
        figures = (
            (
                "visitation.png",
                [
                    (VISITS, "off-path visits per episode (running)"),
                    (VISITS_PER_STEP, "off-path visits per step (running)"),
                ],
                "Fig. 5a",
            ),
            ("feature_rank.png", [(ERANK, "effective rank"), (SRANK, "stable rank")], "Fig. 5b"),
            ("reward_quality.png", list(REWARD_QUALITY), "learned reward"),
            ("jsrl_guide.png", list(JSRL_GUIDE), "JSRL guide"),
        )
        for name, panels, title in figures:
            if plot_source_metric(sources, panels, out / name, title):
                written.append(name)
            else:
                columns = ", ".join(col for col, _ in panels)
                note(f"no source run logged {columns}: skipping {name}")
    verdicts = verdict_table(
        scores, source_scores(sources), n_resamples=n_resamples, seed=seed, margin=margin
    )
    verdicts.to_csv(out / "verdicts.csv", index=False, float_format="%.6g")
    written.append("verdicts.csv")
    write_markdown(
        out / "results.md",
        root,
        table,
        source_stage_table(transfer, sources),
        n_resamples,
        seed,
        improvement,
        verdicts,
        start_tables(transfer),
        sorted(p.name for p in (out / GIF_DIRNAME).glob("*.gif")),
    )
    written.append("results.md")
    remove_stale(out, written)
    return [out / name for name in OUTPUT_NAMES if name in written]


COMMAND = Command(
    "python -m infodist.report",
    description_of(__doc__),
    [
        Option(
            "dir",
            Path,
            help="a run dir or a Hydra multirun dir",
            required=True,
            positional=True,
            metavar="DIR",
        ),
        Option("out", Path, help="output dir", metavar="OUTDIR", default_text="DIR/report"),
        Option("resamples", int, N_RESAMPLES, "bootstrap resamples", minimum=1),
        Option("seed", int, BOOTSTRAP_SEED, "bootstrap RNG seed", minimum=0),
        Option(
            "margin",
            float,
            MARGIN,
            "equivalence margin on P(X > Y): 'no difference' when a claim's CIs lie within "
            "0.5 +- margin",
            minimum=0,
        ),
    ],
    epilog="Episode GIFs of the best policies: python -m infodist.visualize --best-of DIR "
    "(into DIR/report/gifs, which results.md links).",
)


def main(argv: Sequence[str] | None = None) -> int:
    def body(args: dict[str, Any]) -> str:
        root = args["dir"]
        out = args.get("out", root / REPORT_DIRNAME)
        written = make_report(root, out, args["resamples"], args["seed"], args["margin"])
        return "\n".join(f"wrote {path}" for path in written)

    return COMMAND.run(argv, body)


if __name__ == "__main__":
    sys.exit(main())
