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
* with ``--gifs N``, ``gifs/<method>-<target>.gif``: N greedy episodes of the best transferred
  seed of each (method, target) (``infodist.visualize``);
* ``results.csv`` / ``results.md``: final success and normalised AUC per (method, target),
  and per method the IQM over all (target, seed) scores with a stratified-bootstrap 95% CI;
* ``improvement.csv`` (and a table in ``results.md``): the probability that InfODist beats
  each baseline (rliable's P(X > Y)) on AUC, frames to greedy 0.9 and final success, with
  stratified-bootstrap CIs;
* in ``results.md``, an IQM aggregate over the hard targets when the runs also hold easy
  ones, and how the transfers start: the policy's entropy at the first target update, its
  zero-shot greedy success and its training success over the first 50k target frames;
* ``verdicts.csv`` (and a section in ``results.md``): each of the paper's claims decided by
  the fixed rule of ``infodist.runs.verdicts`` (reproduced / not reproduced / undecided),
  with every comparison's P(X > Y), CI and permutation p-value behind it.

Only numpy, pandas and matplotlib (Agg): it runs anywhere the results were copied to.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path

from infodist.runs.figures import (
    JSRL_GUIDE,
    REWARD_QUALITY,
    VISITS,
    plot_source_metric,
    plot_transfer,
)
from infodist.runs.files import (
    CHECKPOINT_NAME,
    ERANK,
    SRANK,
    SUMMARY_NAME,
)
from infodist.runs.markdown import write_markdown
from infodist.runs.read import REPORT_DIRNAME, NoRunsError, Run, collect_runs, note, split_runs
from infodist.runs.scores import (
    BOOTSTRAP_SEED,
    N_RESAMPLES,
)
from infodist.runs.tables import (
    final_success,
    improvement_table,
    results_table,
    source_stage_table,
    start_tables,
    transfer_scores,
)
from infodist.runs.verdicts import source_scores, verdict_table

OUTPUT_NAMES = (
    "transfer.png",
    "transfer_ci.png",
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
    root: Path, out: Path, n_resamples: int = N_RESAMPLES, seed: int = BOOTSTRAP_SEED
) -> list[Path]:
    """Write every output the runs under ``root`` allow into ``out``; returns their paths."""
    runs = collect_runs(root)
    if not runs:
        raise NoRunsError(f"no runs ({SUMMARY_NAME}) found under {root}")
    transfer, sources = split_runs(runs)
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
    else:
        note("no transfer runs: skipping transfer.png and results.csv")
    if not sources:
        note("no source runs: skipping visitation.png and feature_rank.png")
    else:
        figures = (
            ("visitation.png", [(VISITS, "off-path visits (running)")], "Fig. 5a"),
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
    verdicts = verdict_table(scores, source_scores(sources), n_resamples=n_resamples, seed=seed)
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
    )
    written.append("results.md")
    remove_stale(out, written)
    return [out / name for name in OUTPUT_NAMES if name in written]


GIF_DIRNAME = "gifs"


def episode_gifs(runs: Sequence[Run], out: Path, episodes: int) -> list[Path]:
    """One GIF per (method, target): the best transfer seed's policy (highest final success,
    then fewest frames to the threshold) on the target's evaluation layouts of seed 0."""
    from infodist.visualize import write_gif

    def rank(run: Run) -> tuple[float, float]:
        frames = run.summary.get("frames_to_threshold")
        return final_success(run), -(math.inf if frames is None else frames)

    transfer, _ = split_runs(runs)
    best: dict[tuple[str, str], Run] = {}
    for run in transfer:
        key = (run.method, run.env)
        if key not in best or rank(run) > rank(best[key]):
            best[key] = run
    written = []
    for (method, env), run in sorted(best.items()):
        checkpoint = run.path / CHECKPOINT_NAME
        if not checkpoint.exists():
            note(f"{method} on {env}: seed {run.seed} has no checkpoint.pt, skipping its GIF")
            continue
        path = out / f"{method}-{env}.gif"
        write_gif(str(checkpoint), path, env, episodes, seed=0)
        written.append(path)
    return written


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m infodist.report", description=__doc__.split("\n")[0]
    )
    parser.add_argument("dir", type=Path, help="a run dir or a Hydra multirun dir")
    parser.add_argument("--out", type=Path, default=None, help="output dir (default DIR/report)")
    parser.add_argument("--resamples", type=int, default=N_RESAMPLES, help="bootstrap resamples")
    parser.add_argument("--seed", type=int, default=BOOTSTRAP_SEED, help="bootstrap RNG seed")
    parser.add_argument(
        "--gifs",
        type=int,
        default=0,
        metavar="EPISODES",
        help="also write gifs/<method>-<target>.gif: EPISODES greedy episodes of each "
        "(method, target)'s best transferred seed (default 0: none)",
    )
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    root = args.dir.expanduser()
    out = args.out if args.out is not None else root / REPORT_DIRNAME
    try:
        written = make_report(root, out, args.resamples, args.seed)
        if args.gifs:
            written += episode_gifs(collect_runs(root), out / GIF_DIRNAME, args.gifs)
    except NoRunsError as err:
        print(f"infodist.report: {err}", file=sys.stderr)
        return 2
    for path in written:
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
