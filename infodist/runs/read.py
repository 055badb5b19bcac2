"""Reading finished runs: a run dir's summary and metrics, found at any depth.

A run dir is a training run's own (``metrics.csv``, one row per update) or one exported by
``python -m infodist.runs.export`` (``evaluation.csv``, the rows and columns the report reads);
both read as a :class:`Run`.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from infodist.errors import InfodistError
from infodist.runs.files import (
    EVAL_SUCCESS,
    EVALUATION_NAME,
    METRICS_NAME,
    SOURCE_ENV,
    SOURCES_NAME,
    SUMMARY_NAME,
    read_sources,
    read_summary,
)

#: Sub-directory a report writes into (never read back as runs).
REPORT_DIRNAME = "report"
#: Sub-directory of a report dir holding the best policies' episode GIFs
#: (``python -m infodist.visualize best_of=DIR``), one per (method, target): ``gif_name``.
GIF_DIRNAME = "gifs"
SOURCE_STAGES = ("source", "single")


class NoRunsError(InfodistError):
    """DIR holds no readable run (no ``summary.json``)."""


#: How many missing source runs a report's note names.
MISSING_SHOWN = 3


def note(message: str) -> None:
    print(f"[report] {message}")


@dataclass(frozen=True)
class Run:
    """One run dir: its ``summary.json`` and its ``metrics.csv`` (empty frame if missing)."""

    path: Path
    summary: dict
    metrics: pd.DataFrame

    @property
    def method(self) -> str:
        return str(self.summary.get("method", "unknown"))

    @property
    def env(self) -> str:
        return str(self.summary.get("env", "unknown"))

    @property
    def seed(self) -> int | str:
        return self.summary.get("seed", "?")

    @property
    def stage(self) -> str:
        # Summaries written before stages existed are plain one-stage runs.
        return str(self.summary.get("stage", "single"))

    @property
    def replicate(self) -> int:
        """The source selection a transfer ran from (``curriculum.replicate``); runs written
        before replicates existed (results/study) are all replicate 0."""
        value = self.summary.get("replicate")
        return 0 if value is None else int(value)


def gif_name(method: str, env: str) -> str:
    return f"{method}-{env}.gif"


def find_files(root: Path, name: str) -> list[Path]:
    """Every file ``name`` under ``root``, skipping earlier reports' ``report/`` dirs."""
    found = []
    for path in sorted(root.glob(f"**/{name}")):
        if REPORT_DIRNAME not in path.relative_to(root).parts[:-1]:
            found.append(path)
    return found


def find_summaries(root: Path) -> list[Path]:
    return find_files(root, SUMMARY_NAME)


def read_metrics(path: Path) -> pd.DataFrame:
    """``metrics.csv`` as numbers (empty cells, e.g. rows without an evaluation, are NaN).

    An evaluation that was logged but is not a number (``nan``) is scored as a failure,
    success 0, never dropped: a run that broke down must count against its method.
    """
    if not path.exists():
        note(f"no {METRICS_NAME} in {path.parent}")
        return pd.DataFrame()
    try:
        text = pd.read_csv(path, dtype=str, keep_default_na=False)
    except (pd.errors.EmptyDataError, pd.errors.ParserError) as err:
        note(f"unreadable {path}: {err}")
        return pd.DataFrame()
    frame = text.apply(pd.to_numeric, errors="coerce")
    if EVAL_SUCCESS in frame:
        failed = (text[EVAL_SUCCESS].str.strip() != "") & frame[EVAL_SUCCESS].isna()
        if failed.any():
            note(f"{int(failed.sum())} evaluations in {path} are not numbers: scored as success 0")
            frame.loc[failed, EVAL_SUCCESS] = 0.0
    return frame


def load_run(run_dir: Path) -> Run | None:
    """The run in ``run_dir``, or ``None`` (with a note) if its summary is missing or broken."""
    try:
        summary = read_summary(run_dir)
    except (OSError, json.JSONDecodeError) as err:
        note(f"skipping {run_dir}: cannot read {SUMMARY_NAME} ({err})")
        return None
    if not isinstance(summary, dict):
        note(f"skipping {run_dir}: {SUMMARY_NAME} is not an object")
        return None
    metrics = run_dir / METRICS_NAME
    if not metrics.exists() and (run_dir / EVALUATION_NAME).exists():
        metrics = run_dir / EVALUATION_NAME
    return Run(run_dir.resolve(), summary, read_metrics(metrics))


def load_runs(dirs: Iterable[Path]) -> list[Run]:
    """The readable runs among ``dirs``, once per resolved path; the missing ones in one note
    (an export of transfers alone names every transfer's source, none of them there)."""
    runs: dict[Path, Run] = {}
    missing: set[Path] = set()
    for run_dir in dirs:
        resolved = run_dir.resolve()
        if resolved in runs:
            continue
        if not (run_dir / SUMMARY_NAME).exists():
            missing.add(resolved)
            continue
        run = load_run(run_dir)
        if run is not None:
            runs[run.path] = run
    if missing:
        shown = ", ".join(str(d) for d in sorted(missing)[:MISSING_SHOWN])
        more = f" and {len(missing) - MISSING_SHOWN} more" if len(missing) > MISSING_SHOWN else ""
        note(f"{len(missing)} source runs not found (cache moved or deleted?): {shown}{more}")
    return list(runs.values())


def linked_source_dirs(transfer: Iterable[Run]) -> list[Path]:
    """The source runs whose weights transfer runs loaded (``source_run``; null for random).
    An exported run names its source relative to its own dir."""
    return sorted(
        {r.path / r.summary["source_run"] for r in transfer if r.summary.get("source_run")}
    )


def listed_source_dirs(root: Path) -> list[Path]:
    """Every source seed named in the curriculum's ``sources.json`` files under ``root``.

    ``source_run`` names only the best seed; these lists (``{"all": [{"run_dir": ...}]}``,
    optional) give Figure 5 the other seeds too, and cover ``stage=source`` jobs, which
    write no ``summary.json`` of their own.
    """
    dirs = set()
    for path in find_files(root, SOURCES_NAME):
        try:
            listed = read_sources(path.parent).get("all", [])
            dirs |= {Path(entry["run_dir"]) for entry in listed if entry.get("run_dir")}
        except (OSError, json.JSONDecodeError, AttributeError, TypeError) as err:
            note(f"ignoring unreadable {path} ({err})")
    return sorted(dirs)


def collect_runs(root: Path) -> list[Run]:
    """Runs under ``root`` plus the source runs they point to (outside it, in the cache)."""
    if not root.is_dir():
        return []
    found = load_runs(path.parent for path in find_summaries(root))
    transfer = [r for r in found if r.stage == "transfer"]
    linked = load_runs([*linked_source_dirs(transfer), *listed_source_dirs(root)])
    seen = {r.path for r in found}
    return found + [r for r in linked if r.path not in seen]


def split_runs(runs: Sequence[Run]) -> tuple[list[Run], list[Run]]:
    """(transfer runs, source-stage runs).

    Single runs count as source runs only on a source env (M1), as in Figure 5.
    """
    transfer = [r for r in runs if r.stage == "transfer"]
    source_envs = {SOURCE_ENV} | {
        str(r.summary["source_env"]) for r in transfer if r.summary.get("source_env")
    }
    sources = []
    for run in runs:
        if run.stage == "source" or (run.stage == "single" and run.env in source_envs):
            sources.append(run)
        elif run.stage != "transfer":
            note(f"ignoring {run.stage} run on {run.env}: {run.path}")
    return transfer, sources
