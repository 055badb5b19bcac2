"""Per-run data anyone can recompute the report from: ``python -m infodist.runs.export SRC DEST``.

Copies every finished run under ``SRC`` (transfer runs, found by their ``summary.json``, and the
source stages they list or loaded, wherever the stage cache keeps them) into ``DEST`` as compact
files, a few kB per run:

* ``DEST/<method>/<target>/r<replicate>/seed<seed>/``: a transfer run;
* ``DEST/<method>/source/seed<seed>/``: a source stage;

each holding

* ``summary.json``: the run's summary, plus what ``infodist.runs.provenance`` derives from its
  dir: ``replicate`` (0 for runs written before replicates existed), ``budget``, ``config``
  (the result-changing config, JSON) and its ``fingerprint``, ``start`` (how a transfer began:
  entropy, zero-shot and early training success, from the training rows not copied) and
  ``feature_rank_end`` (a source stage's effective rank at its end, from the final checkpoint's
  record, or the last logged value with ``measured`` saying at which frame), ``source_run``
  relative to the run's new dir, ``export_format``;
* ``evaluation.csv``: the rows and columns of ``metrics.csv`` the report reads, values as
  written (so the report reads the same numbers): a transfer's greedy evaluations (frames,
  success, return, length); a source stage's rows with an evaluation, an analysis
  (``analysis/...``), JSRL's guide (``jsrl/...``) or its episode counts (``train/episodes``,
  ``train/length``, from which off-path visits per step are computed).

``python -m infodist.report DEST`` then writes the same ``results.csv``, ``improvement.csv``,
``verdicts.csv`` and figures as on ``SRC``. Two runs that would land in one dir (a rerun in
another sweep dir, one cell in two configurations) are refused, both named: export each
configuration into a ``DEST`` of its own. Rerunning the export rewrites the same bytes.
"""

from __future__ import annotations

import csv
import io
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from infodist.cli import Command, Option, description_of
from infodist.errors import InfodistError
from infodist.runs.files import (
    EVAL_LENGTH,
    EVAL_RETURN,
    EVAL_SUCCESS,
    EVALUATION_NAME,
    METRICS_NAME,
    SUMMARY_NAME,
    TRAIN_EPISODES,
    TRAIN_LENGTH,
    atomic_write_text,
    read_metrics_rows,
)
from infodist.runs.provenance import EXPORT_FORMAT, annotate
from infodist.runs.read import NoRunsError, Run, collect_runs, split_runs

TRANSFER_COLUMNS = ("frames", EVAL_SUCCESS, EVAL_RETURN, EVAL_LENGTH)
#: A source stage's columns: these, and every column under ``SOURCE_PREFIXES``.
SOURCE_COLUMNS = ("frames", EVAL_SUCCESS, EVAL_RETURN, EVAL_LENGTH, TRAIN_EPISODES, TRAIN_LENGTH)
SOURCE_PREFIXES = ("analysis/", "jsrl/")


class ExportCollision(InfodistError):
    """Two runs would be exported into one dir."""


def destination(run: Run) -> Path:
    if run.stage == "transfer":
        return Path(run.method) / run.env / f"r{run.replicate}" / f"seed{run.seed}"
    return Path(run.method) / "source" / f"seed{run.seed}"


def kept_columns(run: Run, header: Sequence[str]) -> list[str]:
    if run.stage == "transfer":
        return [c for c in TRANSFER_COLUMNS if c in header]
    extra = [c for c in header if c.startswith(SOURCE_PREFIXES)]
    return [c for c in SOURCE_COLUMNS if c in header] + [
        c for c in extra if c not in SOURCE_COLUMNS
    ]


def evaluation_csv(run: Run) -> str:
    """``metrics.csv``'s rows with a measurement in a kept column, kept columns only, the
    text as logged."""
    path = run.path / METRICS_NAME
    rows = read_metrics_rows(run.path) if path.exists() else []
    header = list(rows[0]) if rows else []
    columns = kept_columns(run, header)
    # episode counts are kept beside a measurement, never for their own sake
    measured = [c for c in columns if c not in ("frames", TRAIN_EPISODES, TRAIN_LENGTH)]
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        if any(row.get(c, "") for c in measured):
            writer.writerow([row.get(c, "") for c in columns])
    return buffer.getvalue()


def compact_summary(run: Run, source_dirs: dict[Path, Path]) -> dict[str, Any]:
    """The annotated summary, its ``source_run`` relative to the run's new dir."""
    summary = {k: v for k, v in run.summary.items() if k != "run_dir"}
    if summary.get("source_run"):
        source = source_dirs.get((run.path / summary["source_run"]).resolve())
        summary["source_run"] = (
            None if source is None else os.path.relpath(source, destination(run)).replace("\\", "/")
        )
    summary["export_format"] = EXPORT_FORMAT
    return summary


def planned(runs: Sequence[Run]) -> dict[Path, Run]:
    """Each run's dir under DEST; :class:`ExportCollision` if two runs share one."""
    places: dict[Path, list[Run]] = {}
    for run in runs:
        places.setdefault(destination(run), []).append(run)
    clashes = {place: group for place, group in places.items() if len(group) > 1}
    if clashes:
        described = "; ".join(
            f"{place}: {', '.join(str(r.path) for r in group)}"
            for place, group in sorted(clashes.items())
        )
        raise ExportCollision(
            f"{len(clashes)} export dirs would each hold several runs (duplicates, or one cell "
            f"in several configurations): {described}; export each configuration from a dir "
            "of its own"
        )
    return {place: group[0] for place, group in places.items()}


def export(src: Path, dest: Path) -> tuple[int, int, int]:
    """Write the compact copy of ``src``'s runs into ``dest`` (module docstring); returns
    (transfer runs, source runs, bytes written)."""
    runs = collect_runs(src)
    transfer, sources = split_runs(annotate(runs, src))
    sources = [r for r in sources if r.stage == "source"]
    if not transfer and not sources:
        raise NoRunsError(f"no transfer or source runs ({SUMMARY_NAME}) found under {src}")
    places = planned([*transfer, *sources])
    source_dirs = {run.path: place for place, run in places.items() if run.stage == "source"}
    written = 0
    for place, run in sorted(places.items()):
        summary = json.dumps(compact_summary(run, source_dirs), indent=1) + "\n"
        table = evaluation_csv(run)
        atomic_write_text(dest / place / SUMMARY_NAME, summary)
        atomic_write_text(dest / place / EVALUATION_NAME, table)
        written += len(summary.encode()) + len(table.encode())
    return len(transfer), len(sources), written


COMMAND = Command(
    "python -m infodist.runs.export",
    description_of(__doc__),
    [
        Option("src", Path, help="runs to export (any depth)", required=True, positional=True),
        Option("dest", Path, help="where the compact copy goes", required=True, positional=True),
    ],
    epilog="Then: python -m infodist.report DEST --out OUTDIR",
)


def main(argv: Sequence[str] | None = None) -> int:
    def body(args: dict[str, Any]) -> str:
        n_transfer, n_sources, size = export(args["src"], args["dest"])
        return (
            f"exported {n_transfer} transfer runs and {n_sources} source stages to "
            f"{args['dest']} ({size / 1e6:.2f} MB)"
        )

    return COMMAND.run(argv, body)


if __name__ == "__main__":
    sys.exit(main())
